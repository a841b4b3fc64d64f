"""The compiled core: the world step of B environments x N robots in one numba call.

::

    from carformation_env import compiled, world
    prep = compiled.prepare(scenario)          # the scenario's constants as plain arrays, once
    state = world.reset(scenario, rng)         # (or batched.reset: a (B, ...) state)
    base, ctl = world.scripted_command(state, scenario, rng=rng)
    state, sinfo, base, ctl = compiled.step_and_command(state, command, prep, ctl, rng=rng)

:func:`step_and_command` does what ``world.step_and_command`` does (the numpy reference, which
stays the readable definition): the actuator chain (eq 13, the lag of eq 14-15, the steering
limit of erratum 16), RK4 (or Euler) of the reduced model, obstacle motion, formation switching
and slot blending, and the scripted command at the new state (tracking eq 8-10, the corrected
field of eq 21), with the ``StepInfo`` and ``ControlInfo`` reports; it takes and returns the same
``WorldState``/``StepInfo``/``ControlInfo`` NamedTuples. :mod:`.pipeline` runs the whole
environment step around it in the same call (``compiled.entry.env_step``, what the
environments' default ``backend="compiled"`` calls through ``envs.pipeline.step``): the action
modes (residual, torque, acceleration), the actuator history, the reward terms, the residual
base, the observations (nearest obstacles and robots, dense or from the kernel's cell lists)
and the info arrays, into arrays allocated once per call. The sensor noise of
``scenario.sensor_noise`` is drawn in Python from the environment's generator, in the numpy
core's order, and passed to the kernel.

Layout: :mod:`.equations` holds the per-robot equations as scalar functions (floats in, tuples
of floats out; no allocation, no Python objects, so ``numba.cuda.jit(device=True)`` could compile
them), :mod:`.kernel` the loops over environments and robots that call them (``prange`` over
environments for a batch, over robot chunks for one large environment; cell lists for large
formations), :mod:`.core` the packing of the scenario (:func:`prepare`) and of the state, and
:mod:`.pipeline` the environment step's parts (``actions_and_history``,
``rewards_and_base``, ``observation``) and its drivers.
The results equal the numpy core's to about 1e-12 relative, not bit for bit (other summation
orders, libm instead of numpy's vector sin/cos; ``tests/compiled``).

**Warm-up.** The first call in a fresh environment compiles the kernels: the serial driver
(for small calls) in one to two minutes on the development machine, each threaded one (for
batches of B x N >= ``BATCH_PARALLEL_FROM`` robots and one environment of N >= ``PARALLEL_FROM``;
``core.driver`` chooses) in seconds to half a minute more, since the threaded drivers call the
serial one's compiled per-environment and per-robot-range functions (on int64 arguments, never
a literal: ``tests/compiled/test_core.py``).
The machine code is cached on disk (``cache=True``, in ``__pycache__`` next to the sources or
in ``NUMBA_CACHE_DIR``), so later processes load it in about a second. Call :func:`warm_up` to
pay that cost up front. ``NUMBA_DISABLE_JIT=1`` runs everything as plain Python (slow; for
debugging and coverage).

**Editing the kernels: clear the cache.** numba checks a cached driver against the timestamp
of the file that defines it only, not of the files whose functions it inlined: after an edit
of ``kernel.py`` or ``equations.py`` alone, the cached drivers of ``pipeline.py`` still run the
old code. Delete ``NUMBA_CACHE_DIR`` (or the ``__pycache__`` directories of this package) after
such an edit; an installed release replaces every file at once and is not affected.
"""

from __future__ import annotations

from carformation_env.compiled import entry, pipeline
from carformation_env.compiled.core import (
    BATCH_PARALLEL_FROM,
    CHUNK,
    PARALLEL_FROM,
    CompiledScenario,
    prepare,
    step_and_command,
)

__all__ = ["CompiledScenario", "prepare", "step_and_command", "warm_up", "PARALLEL_FROM",
           "BATCH_PARALLEL_FROM",
           "CHUNK", "BACKENDS", "DEFAULT_BACKEND", "check_backend", "prepare_backend",
           "step_world", "pipeline", "entry"]

BACKENDS = ("numpy", "compiled")
"""The world-step backends of the environments (``backend=`` of ``parallel_env``,
``gymnasium.make("CarFormation-v0")``, ``BatchedCore`` and the vector envs built on it)."""
DEFAULT_BACKEND = "compiled"
"""The environments' default backend (every equivalence test of ``tests/compiled`` and
``tests/envs/test_backend.py`` passes for every feature of the world)."""


def check_backend(backend) -> str:
    """``backend`` if it is one of :data:`BACKENDS`; else ``ValueError`` naming it."""
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    return backend


def prepare_backend(backend, scenario) -> CompiledScenario | None:
    """What :func:`step_world` needs for ``backend``: :func:`prepare` of ``scenario`` for
    ``"compiled"``, None for ``"numpy"`` (raises ``ValueError`` for another value)."""
    return prepare(scenario) if check_backend(backend) == "compiled" else None


def step_world(state, command, scenario, prep: CompiledScenario | None, control_info=None,
               rng=None, constants=None):
    """``world.step_and_command`` (``prep`` None; with the numpy core's ``constants``, see
    ``world.prepare``) or the compiled :func:`step_and_command`: ``(new_state, sinfo, base,
    cinfo)``."""
    if prep is None:
        from carformation_env import world

        return world.step_and_command(state, command, scenario, control_info, rng=rng,
                                      constants=constants)
    return step_and_command(state, command, prep, control_info, rng=rng)


def warm_up(parallel: bool = True) -> None:
    """Compile (or load from the cache) the kernels by stepping a small scenario once with the
    serial driver and, if ``parallel``, with both threaded ones."""
    import numpy as np

    from carformation_env import batched, world
    from carformation_env.compiled import core
    from carformation_env.scenario import Scenario

    sc = Scenario(n_robots=3)
    prep = prepare(sc)
    st = world.reset(sc, np.random.default_rng(0))
    step_and_command(st, np.zeros((3, 2)), prep)
    if parallel:
        thresholds = core.PARALLEL_FROM, core.BATCH_PARALLEL_FROM
        core.PARALLEL_FROM = core.BATCH_PARALLEL_FROM = 1  # every call on threads
        try:
            step_and_command(st, np.zeros((3, 2)), prep)
            bs = batched.reset(sc, [np.random.default_rng(i) for i in range(2)])
            step_and_command(bs, np.zeros((2, 3, 2)), prep)
        finally:
            core.PARALLEL_FROM, core.BATCH_PARALLEL_FROM = thresholds
