"""The environment step of B environments x N robots, by the numpy reference or in one
compiled call (``EnvSpec.backend``).

One step (:func:`step`), in order:

1. the agents' actions clipped to [-1, 1] (and flagged), turned into the command before the
   actuators by the action mode (:func:`actions_to_command`; residual mode on the base of
   :func:`residual_base`);
2. the actuator history pushed (``history_length`` > 0, :func:`push_history`);
3. the world step and the scripted command at the new state (``world.step_and_command``);
4. the reward terms (:func:`step_reward_terms`);
5. the residual base at the new state (:func:`residual_base`);
6. the observations (``envs.observations.observe``, :func:`observe_world`);
7. every per-robot :data:`INFO_KEYS` array (:func:`info_arrays`; the per-environment entries
   :data:`ENV_INFO_KEYS` are the clipped counts, the world's mode and time, which each env
   turns into its own container: :func:`env_info_arrays` for ``BatchedCore``).

``backend="numpy"`` runs those functions one after the other (the readable reference);
``backend="compiled"`` runs all of it in one numba call
(:func:`carformation_env.compiled.entry.env_step`) writing into arrays allocated per step, with the
same results to the tolerance of ``tests/tolerance.py`` (``tests/envs/test_pipeline.py``). The
sensor noise is drawn in Python from the environments' generators in the numpy order either way.
Resets (:func:`reset`) are numpy for both backends.

The ParallelEnv (a single ``(N, ...)`` world) and ``BatchedCore`` (a ``(B, N, ...)`` world)
call the same two functions and only turn the arrays into their API's containers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from carformation_env import compiled, obstacles, world
from carformation_env.envs import rewards
from carformation_env.envs.actions import ACTIONS, actions_to_command, residual_base
from carformation_env.envs.config import EnvConfig
from carformation_env.envs.observations import observe
from carformation_env.envs.spec import EnvSpec

__all__ = ["INFO_KEYS", "ENV_INFO_KEYS", "ROBOT_INFO_KEYS", "StepState", "StepOutput", "reset",
           "step", "workspace", "merge_saturation", "step_reward_terms", "info_arrays",
           "env_info_arrays", "push_history", "observe_world", "clip_actions"]

INFO_KEYS: tuple[str, ...] = (
    "formation_error", "nearest_robot_distance", "nearest_obstacle_clearance", "collision",
    "body_overlap", "too_close", "obstacle_collision", "base_command", "applied_command",
    "saturated", "residual_saturated", "lagged", "steering_limited", "action_clipped",
    "obs_clipped", "formation_mode", "time",
    *(f"reward_{t}" for t in rewards.REWARD_TERMS))
"""The per-agent info keys of ``step()``, in order (the ParallelEnv's manual, *Info*)."""
ENV_INFO_KEYS: tuple[str, ...] = ("obs_clipped", "formation_mode", "time")
"""The keys of :data:`INFO_KEYS` whose value is one per environment (the same for its agents)."""
ROBOT_INFO_KEYS: tuple[str, ...] = tuple(k for k in INFO_KEYS if k not in ENV_INFO_KEYS)
"""The others, one value per robot: :func:`info_arrays`' keys, in order."""


class StepState(NamedTuple):
    """What one step carries to the next (single ``(N, ...)`` or batched ``(B, N, ...)``)."""

    world: world.WorldState
    ctl: world.ControlInfo
    """The scripted controller's report at ``world``."""
    base: np.ndarray
    """``(..., N, 2)`` the scripted command at ``world``."""
    base_used: np.ndarray
    """``(..., N, 2)`` the residual's base (:func:`residual_base`)."""
    pre_sat: np.ndarray | None
    """``(..., N)`` eq (13) scaled the scripted command (saturated and lagcomp bases), else
    None."""
    history: np.ndarray | None
    """``(..., N, H, 4)`` the ``history`` entry's buffer (``history_length`` H > 0), else None."""


class StepOutput(NamedTuple):
    """One step's results over all robots (the envs pick the agents' rows)."""

    obs: np.ndarray
    """``(..., N, D)`` float32."""
    n_clipped: np.ndarray | int
    """Clipped observation entries per environment."""
    reward: np.ndarray
    """``(..., N)`` the sum of the reward terms."""
    infos: dict
    """Every :data:`ROBOT_INFO_KEYS` entry, ``(..., N)`` or ``(..., N, 2)`` (the
    per-environment ones are ``n_clipped`` and the new world's ``mode`` and ``t``)."""
    collision: np.ndarray
    """``(..., N)`` bool (termination with ``terminate_on_collision``)."""


# ------------------------------------------------------------------------- the step's parts
def merge_saturation(sinfo: world.StepInfo, saturated: np.ndarray | None) -> world.StepInfo:
    """``sinfo`` with ``saturated`` (from :func:`residual_base`) or-ed into its flag."""
    if saturated is None:
        return sinfo
    return sinfo._replace(saturated=sinfo.saturated | saturated)


def step_reward_terms(cfg: EnvConfig, sinfo: world.StepInfo, rows, clipped_a, base_used,
                      limits) -> tuple[rewards.RewardTerms, np.ndarray]:
    """Every robot's reward terms ``(..., N)`` of one step (see *Rewards*) and the residual-caused
    saturation flags ``(..., N)``; ``sinfo`` as the world returned it (its ``saturated`` the
    chain's own eq (13) flag, before :func:`merge_saturation`). In torque and acceleration
    modes the whole command is the agent's, so every saturation counts as its doing."""
    if ACTIONS[cfg.action_mode].residual:
        res_sat = rewards.residual_saturated(sinfo.saturated, base_used, limits)
    else:
        res_sat = sinfo.saturated
    terms = rewards.reward_terms(cfg.rewards, sinfo.formation_error, sinfo.collision,
                                 sinfo.body_overlap, rows, clipped_a, res_sat)
    return terms, res_sat


def info_arrays(sinfo: world.StepInfo, base_cmd, action_clipped, res_sat, terms
                ) -> dict[str, np.ndarray]:
    """Every :data:`ROBOT_INFO_KEYS` entry as an array over all robots, ``(..., N)`` or
    ``(..., N, 2)`` (``sinfo`` after :func:`merge_saturation`; ``terms`` the reward terms in
    ``rewards.REWARD_TERMS`` order). The ParallelEnv and ``BatchedCore`` pick the agents' rows
    of the same arrays."""
    out = {
        "formation_error": sinfo.formation_error,
        "nearest_robot_distance": sinfo.nearest_robot_distance,
        "nearest_obstacle_clearance": sinfo.nearest_obstacle_clearance,
        "collision": sinfo.collision,
        "body_overlap": sinfo.body_overlap,
        "too_close": sinfo.too_close,
        "obstacle_collision": sinfo.obstacle_collision,
        "base_command": base_cmd,
        "applied_command": sinfo.applied,
        "saturated": sinfo.saturated,
        "residual_saturated": res_sat,
        "lagged": sinfo.lagged,
        "steering_limited": sinfo.steering_limited,
        "action_clipped": action_clipped,
    }
    for name, v in zip(_REWARD_INFO_KEYS, terms, strict=True):
        out[name] = v
    return out


_REWARD_INFO_KEYS = tuple(f"reward_{t}" for t in rewards.REWARD_TERMS)


def env_info_arrays(n_clipped, mode, t, shape) -> dict[str, np.ndarray]:
    """The :data:`ENV_INFO_KEYS` entries as arrays of ``shape`` ``(..., A)``: the clipped
    counts, the mode index and the time of each environment, broadcast to its agents."""
    out = {}
    for k, v in zip(ENV_INFO_KEYS, (n_clipped, mode, t), strict=True):
        v = np.asarray(v)
        out[k] = np.empty(shape, v.dtype)
        out[k][...] = v[..., None]
    return out


def push_history(history: np.ndarray | None, W: world.WorldState, limits) -> np.ndarray | None:
    """The ``history`` entry's buffer ``(..., N, H, 4)`` after a step from ``W``: the lag input
    and applied input over the step before (divided by the limits) in front, the oldest out."""
    if history is None:
        return None
    new = np.empty_like(history)
    new[..., 1:, :] = history[..., :-1, :]
    new[..., 0, :2] = W.lag.previous_input / limits
    new[..., 0, 2:] = W.applied / limits
    return new


def observe_world(spec: EnvSpec, W: world.WorldState, ctl: world.ControlInfo, base_used,
                  pairs=None, history=None):
    """Every robot's observation ``(..., N, D)`` float32 and the clipped-entry count.

    ``base_used`` is :func:`residual_base`'s command (observed in residual mode, divided by the
    limits); ``history`` the buffer of :func:`push_history` (with ``history_length`` > 0).
    With sensor noise the ``pred_*`` entries are the controller's noisy measurement of the
    predecessor (``ctl.measured_predecessor``); otherwise they come from the exact state.
    ``pairs``: ``StepInfo.neighbors`` if they cover the robot sensing range."""
    cfg, layout, limits = spec.config, spec.layout, spec.limits
    base_norm = base_used / limits if layout.base_command else None
    # Without noise the measurement is the exact predecessor state (the same gathers the
    # observation would make), so it is passed either way.
    meas = ctl.measured_predecessor
    surface = obstacles.surface_of(W, W.robots[..., :2]) if layout.n_obstacles else None
    return observe(
        layout, W.robots, W.applied / limits, ctl.predecessor, ctl.slot, ctl.desired_vel,
        surface, W.mode, body_radius=spec.body_radius,
        wheelbase=cfg.scenario.vehicle.wheelbase, obstacle_range=cfg.obstacle_sensing_range,
        robot_range=cfg.robot_sensing_range, base_command_norm=base_norm, pairs=pairs,
        velocity=ctl.velocity, measured_predecessor=meas,
        lag_input_norm=W.lag.previous_input / limits, acceleration=ctl.acceleration,
        plant=spec.plant, history=history)


def clip_actions(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(clip(a, -1, 1), clipped)``: actions ``(..., A, 2)`` and the flags ``(..., A)``."""
    clipped_a = np.minimum(np.maximum(a, -1.0), 1.0)  # np.clip(a, -1, 1), unwrapped
    changed = clipped_a != a
    return clipped_a, changed[..., 0] | changed[..., 1]


# ------------------------------------------------------------------------- reset and step
def reset(spec: EnvSpec, W: world.WorldState, rng) -> tuple[StepState, np.ndarray, object]:
    """The :class:`StepState` at a reset world ``W`` (single or batched; ``rng`` its generator,
    a sequence of them for a batch), its observations ``(..., N, D)`` and clipped counts."""
    cfg = spec.config
    base, ctl = world.scripted_command(W, spec.scenario, rng=rng, constants=spec.constants)
    base_used, pre_sat = residual_base(base, W.applied, cfg, spec.limits)
    H = cfg.history_length
    history = np.zeros(base.shape[:-1] + (H, 4)) if H else None
    obs, n_clipped = observe_world(spec, W, ctl, base_used, history=history)
    return StepState(W, ctl, base, base_used, pre_sat, history), obs, n_clipped


def workspace(spec: EnvSpec):
    """A fresh ``compiled.pipeline.Workspace`` for an environment of the compiled backend (what
    its steps carry from one to the next; see :func:`step`), None for the numpy backend."""
    return compiled.entry.Workspace() if spec.pipeline is not None else None


def step(spec: EnvSpec, state: StepState, actions: np.ndarray, rows, rng, workspace=None
         ) -> tuple[StepState, StepOutput]:
    """One step of every environment from ``state``: ``actions`` ``(..., A, 2)`` finite floats
    (unclipped) of the agents at robot ``rows`` (an index array or slice into N), ``rng`` as in
    :func:`reset`. Returns the next state and the :class:`StepOutput`.

    ``workspace``: the environment's ``compiled.entry.Workspace`` (compiled backend; the
    numpy one ignores it): stepping on from the state the last step returned then copies the
    kernel's inputs from that step's arrays instead of packing them (the same results bit for
    bit)."""
    if spec.pipeline is not None:
        return compiled_step(spec, state, actions, rows, rng, workspace)
    return numpy_step(spec, state, actions, rows, rng)


def compiled_step(spec: EnvSpec, state: StepState, actions: np.ndarray, rows, rng,
                  workspace=None) -> tuple[StepState, StepOutput]:
    """:func:`step` in one kernel call (``compiled.entry.env_step``)."""
    cp, entry = compiled.pipeline, compiled.entry
    if workspace is None:
        act_idx = entry.action_index(spec.n_robots, rows)
    else:
        act_idx = workspace.action_index(spec.n_robots, rows)
    W, sinfo, base, ctl, base_used, pre_sat, history, obs, n_clipped, pf, pb = entry.env_step(
        spec.pipeline, state, actions, act_idx, rng, workspace)
    terms = [pf[..., c] for c in range(len(_REWARD_INFO_KEYS))]  # (columns PF_*: the terms)
    infos = info_arrays(sinfo, state.base, pb[..., cp.PB_ACTION_CLIPPED], pb[..., cp.PB_RES_SAT],
                        terms)
    out = StepOutput(obs, n_clipped, pf[..., cp.PF_TOTAL], infos, sinfo.collision)
    return StepState(W, ctl, base, base_used, pre_sat, history), out


def numpy_step(spec: EnvSpec, state: StepState, actions: np.ndarray, rows, rng
               ) -> tuple[StepState, StepOutput]:
    """:func:`step` by the numpy reference, part by part (the module docstring's order)."""
    cfg, limits = spec.config, spec.limits
    W = state.world
    clipped_a, action_clipped = clip_actions(actions)
    command = actions_to_command(state.base, state.base_used, W.robots, rows, clipped_a, cfg,
                                 limits, spec.residual_scale, spec.scenario.assumed_vehicle,
                                 spec.u_min)
    history = push_history(state.history, W, limits)
    W2, sinfo, base, ctl = world.step_and_command(W, command, spec.scenario, state.ctl, rng=rng,
                                                  constants=spec.constants)
    terms, res_sat = step_reward_terms(cfg, sinfo, rows, clipped_a, state.base_used, limits)
    sinfo = merge_saturation(sinfo, state.pre_sat)
    base_used, pre_sat = residual_base(base, W2.applied, cfg, limits)
    pairs = sinfo.neighbors
    if pairs is not None and cfg.robot_sensing_range > world.pair_radius(spec.scenario):
        pairs = None  # the world's pairs do not cover the observations' sensing range
    obs, n_clipped = observe_world(spec, W2, ctl, base_used, pairs, history)
    clipped_by_row = np.zeros(sinfo.collision.shape, dtype=bool)
    clipped_by_row[..., rows] = action_clipped
    infos = info_arrays(sinfo, state.base, clipped_by_row, res_sat, terms)
    out = StepOutput(obs, n_clipped, terms.total, infos, sinfo.collision)
    return StepState(W2, ctl, base, base_used, pre_sat, history), out


def warm_up(parallel: bool = True) -> None:
    """Compile (or load from the cache) the compiled env step's kernels: ``compiled.warm_up``'s
    world-step drivers, then one env step of a small config with the serial driver and, if
    ``parallel``, with both threaded ones (``compiled.core``'s thresholds lowered for the
    call)."""
    from carformation_env import batched
    from carformation_env.envs.spec import make_spec

    compiled.warm_up(parallel)
    spec = make_spec(n_robots=3, backend="compiled")
    sc = spec.scenario
    thresholds = compiled.core.PARALLEL_FROM, compiled.core.BATCH_PARALLEL_FROM
    try:
        for lowered, B in ((False, None), (True, None), (True, 2))[:3 if parallel else 1]:
            compiled.core.PARALLEL_FROM = 1 if lowered else thresholds[0]
            compiled.core.BATCH_PARALLEL_FROM = 1 if lowered else thresholds[1]
            rngs = [np.random.default_rng(b) for b in range(B or 1)]
            W = world.reset(sc, rngs[0]) if B is None else batched.reset(sc, rngs)
            rng = rngs[0] if B is None else rngs
            state, _, _ = reset(spec, W, rng)
            step(spec, state, np.zeros(((B,) if B else ()) + (spec.n_agents, 2)), spec.rows,
                 rng)
    finally:
        compiled.core.PARALLEL_FROM, compiled.core.BATCH_PARALLEL_FROM = thresholds
