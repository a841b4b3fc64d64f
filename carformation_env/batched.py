"""B environments of one scenario as one batched :class:`~carformation_env.world.WorldState`.

The simulation functions of :mod:`carformation_env.world` are batch-general: given a state whose
arrays carry a leading batch axis (``robots (B, N, 5)``, ``mode (B,)``, ...) they step all B
environments in one call, with the same physics, actuator and control functions as one
environment (no second copy of any equation). This module adds only what a batch needs beyond
that: stacking single states, reading one environment back, and resetting chosen environments
(each from its own ``np.random.Generator``; never the global RNG)::

    rngs = [np.random.default_rng(s) for s in seeds]
    state = batched.reset(scenario, rngs)                   # B environments
    command, cinfo = world.scripted_command(state, scenario)  # (B, N, 2)
    state, sinfo = world.step(state, command, scenario, cinfo)
    state = batched.reset_envs(state, scenario, rngs, [3, 17])  # only envs 3 and 17 restart

Environment b of the batch equals a single environment run with the same generator, to the
tolerances of ``tests/tolerance.py`` (``tests/test_batched.py``). Resets loop over the
environments being reset (each draws from its own generator, e.g. random obstacles by rejection
sampling); stepping never loops.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from carformation_env import actuators, world
from carformation_env.scenario import Scenario
from carformation_env.world import WorldState

__all__ = ["stack", "unstack", "set_envs", "reset", "reset_envs", "take"]

# dtypes of the per-environment scalars when stacked
_SCALARS = {"t": np.float64, "step_count": np.int64, "mode": np.intp, "mode_time": np.float64,
            "blend_elapsed": np.float64, "switch_signal": np.float64}


def stack(states: Sequence[WorldState]) -> WorldState:
    """One batched state from single states of the same scenario (``(B, ...)`` arrays)."""
    if not states:
        raise ValueError("stack needs at least one state")
    out = {}
    for name in WorldState._fields:
        vals = [getattr(s, name) for s in states]
        if name == "lag":
            out[name] = actuators.LagState(np.stack([v.output for v in vals]),
                                           np.stack([v.previous_input for v in vals]))
        elif name in _SCALARS:
            out[name] = np.asarray(vals, dtype=_SCALARS[name])
        else:
            out[name] = np.stack(vals)
    return WorldState(**out)


def unstack(state: WorldState, b: int) -> WorldState:
    """Environment ``b`` of a batched state, as a single state (Python scalars, copied arrays)."""
    out = {}
    for name in WorldState._fields:
        v = getattr(state, name)
        if name == "lag":
            out[name] = actuators.LagState(v.output[b].copy(), v.previous_input[b].copy())
        elif name in _SCALARS:
            out[name] = int(v[b]) if name in ("step_count", "mode") else float(v[b])
        else:
            out[name] = v[b].copy()
    return WorldState(**out)


def take(state: WorldState, indices) -> WorldState:
    """The sub-batch of environments ``indices`` (copies)."""
    idx = np.asarray(indices, dtype=np.intp)
    out = {}
    for name in WorldState._fields:
        v = getattr(state, name)
        out[name] = (actuators.LagState(v.output[idx], v.previous_input[idx]) if name == "lag"
                     else v[idx])
    return WorldState(**out)


def set_envs(state: WorldState, indices, sub: WorldState) -> WorldState:
    """A copy of ``state`` whose environments ``indices`` are replaced by the batch ``sub``."""
    idx = np.asarray(indices, dtype=np.intp)
    out = {}
    for name in WorldState._fields:
        v = getattr(state, name)
        s = getattr(sub, name)
        if name == "lag":
            o, p = v.output.copy(), v.previous_input.copy()
            o[idx] = s.output
            p[idx] = s.previous_input
            out[name] = actuators.LagState(o, p)
        else:
            a = np.array(v, copy=True)
            a[idx] = s
            out[name] = a
    return WorldState(**out)


def reset(scenario: Scenario, rngs: Sequence[np.random.Generator]) -> WorldState:
    """B environments at t = 0, environment b drawn from ``rngs[b]`` (as :func:`world.reset`)."""
    return stack([world.reset(scenario, r) for r in rngs])


def reset_envs(state: WorldState, scenario: Scenario, rngs: Sequence[np.random.Generator],
               indices) -> WorldState:
    """``state`` with environments ``indices`` reset, environment b from ``rngs[b]``."""
    idx = np.asarray(indices, dtype=np.intp)
    if idx.size == 0:
        return state
    return set_envs(state, idx, stack([world.reset(scenario, rngs[int(b)]) for b in idx]))
