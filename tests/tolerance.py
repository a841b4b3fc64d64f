"""Tolerances between *different* code paths of the numpy core: a batch against its single
environments, dense (N, N) tables against cell-list neighbour pairs. Numpy may round them
differently (sums over other axes or in another order, scalars against arrays), so they are
compared to these tolerances; runs within one code path (same seed twice, a zero residual
against the scripted run) are compared bit for bit instead.
"""

from __future__ import annotations

import numpy as np

STEP_RTOL = 1e-9
"""Relative tolerance of one step (or one call) from the same state."""
STEP_ATOL = 1e-12
"""Absolute tolerance of one step near zero."""
RUN_RTOL = 1e-6
"""Relative tolerance of a closed-loop run over a short horizon (at most 140 steps of 0.05 s),
where a first difference in rounding may grow."""
RUN_ATOL = 1e-6
"""Absolute tolerance of such a run (also covers a float32 observation's last bit)."""


def assert_close(a, b, rtol: float = STEP_RTOL, atol: float = STEP_ATOL, name: str = ""):
    """Floats equal to the tolerances (inf where the other is the same inf); integers,
    booleans and None exactly; tuples (NamedTuples) field by field."""
    if a is None or b is None:
        assert a is None and b is None, name
        return
    if isinstance(a, tuple) and not isinstance(a, np.ndarray):
        assert isinstance(b, tuple) and len(a) == len(b), name
        fields = getattr(a, "_fields", range(len(a)))
        for f, x, y in zip(fields, a, b, strict=True):
            assert_close(x, y, rtol, atol, f"{name}.{f}" if name else str(f))
        return
    x, y = np.asarray(a), np.asarray(b)
    assert x.shape == y.shape, (name, x.shape, y.shape)
    if x.dtype.kind == "f" or y.dtype.kind == "f":
        np.testing.assert_allclose(x, y, rtol=rtol, atol=atol, err_msg=name)
    else:
        assert np.array_equal(x, y), name
