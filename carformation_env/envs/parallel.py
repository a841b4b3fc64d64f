"""# CarFormation: car-like robots in formation (PettingZoo parallel API)

| Import            | `carformation_env.parallel_env(**config)`; AEC: `carformation_env.env()` |
|-------------------|--------------------------------------------------------------------------|
| Agents            | followers `robot_1` ... `robot_{N-1}` (N = `n_robots`, default 7); the   |
|                   | leader `robot_0` too if `leader_is_agent=True`                           |
| Action space      | `Box(-1, 1, (2,), float32)` per agent (see *Action modes*)               |
| Observation space | `Box(low, high, (D,), float32)`, local, body frame (see *Observations*)  |
| State space       | `Box(-100, 100, (S,), float32)`, global, for centralized critics         |
| Parallel API      | yes (AEC by PettingZoo's conversion: `carformation_env.env`)             |
| Render modes      | `"rgb_array"` (uint8 H x W x 3), `"human"` (a pygame window)             |

Every robot, agent or not, runs the full rigid-body dynamics of the paper's front-steer,
front-drive car (``carformation_env.dynamics``), integrated by RK4 at dt = 0.05 s, behind the
actuator chain (saturation eq (13), first-order lag eq (15), steering limit; see
``docs/model.md``), in the potential field of the other robots and the obstacles (eq (21),
corrected). Formation switching (arrowhead / double line / convoy) follows the summed obstacle
repulsion as in the paper's section 7, and the slots (desired positions) of the formation are the
ones the scripted controller tracks.

## Action modes (`action_mode`)

One table, `carformation_env.envs.actions.ACTIONS`, holds every mode: its command from the
action, its inverse (a command as the mode's action), whether the base command is observed.

* `"residual"` (default): the scripted paper controller's command plus a residual,
  `tau = tau_scripted + a * residual_scale` (default (0.5 N, 0.5 rad/s)); the sum then passes
  the actuator chain (so it is saturated after the sum). With `residual_base="saturated"` the
  residual is added to the scripted command after eq (13) instead,
  `tau = sat(tau_scripted) + a * residual_scale`, then the chain (saturating the sum again):
  where the paper's controller fails, its command is many times the limits and a residual on
  the raw command has almost no authority (U / rho keeps the direction of the sum). With
  `residual_base="lagcomp"` the base is the saturated scripted command plus the lead
  compensation of the actuator lag, `sat(tau_s) + clip(k (sat(tau_s) - tau_applied), -limits,
  limits)` with k = `lagcomp_gain` (default 3; `baselines.policies`' `lagcomp:K`). A zero
  action reproduces the scripted run bit for bit on the "raw" and "saturated" bases, and the
  lead-compensated run on "lagcomp"; the leader, unless it is an agent, always gets the
  scripted command.
* `"torque"`: `tau = a * (tau1max, tau2max)`, then the actuator chain.
* `"acceleration"`: `a * acceleration_scale` [m/s^2] is the V of eq (8)/(11), turned into
  torques by the feedback linearization of eq (10) (closed form, spec section 3), with the
  vehicle parameters the controller assumes (`controller_vehicle`, default the true ones).

Actions outside [-1, 1] are clipped and reported (`info["action_clipped"]`); a NaN or infinite
action, a wrong shape, a missing or an unknown agent key raises `ValueError`.

## Observations

Per agent, in its body frame (see ``carformation_env.envs.observations`` for the table of
entries, their units and bounds): own speed, yaw rate, steering angle and last applied command;
the predecessor's relative position, velocity and heading; the own slot's relative position and
velocity (the formation error); the K nearest obstacles and K nearest robots within sensing range
(relative position, velocity, radius, mask; padded); the formation mode (one-hot); in residual
mode, the command the residual is added to (`base_command`, divided by the limits; see
`residual_base`); the actuator state a residual needs (`lag_input`, the lag's input over the
last step, beside `last_command`, its output) and the own measured acceleration; optionally the
lag's pole exp(-dt/tau_f) (`observe_plant=True`) and the actuator state of the H steps before
(`history_length=H`); `env.observation_layout` maps each entry's name to its slice. Values
are clipped into the Box and the number of clipped entries is reported in
`info["obs_clipped"]`; an observation never contains NaN.

## Rewards

Per agent i and step, the sum of five terms (`carformation_env.envs.rewards`; each one is in
`info` as `reward_<term>`):

| term | value | default weight |
|---|---|---|
| `formation` | `-w * min(e_i, formation_cap)`, e_i the distance to the slot [m] | 1 /m, cap 5 m |
| `collision` | `-w` on a step in any collision (overlap, distance < R_R, clearance < R_o) | 6 |
| `overlap` | `-w` on a step with body overlap (on top of `collision`) | 6 |
| `effort` | `-w * |a_i|^2`, a_i the normalised action | 0 |
| `residual_saturation` | `-w` when eq (13) scaled the command, not the base alone | 0 |

`rewards={"formation": 1.0, "formation_cap": 5.0, "collision": 6.0, "overlap": 6.0, "effort": 0.0,
"residual_saturation": 0.0}`. The formation term is linear and bounded, so a broken formation (e of
5-17 m) does not outweigh every nominal step, and a collision step costs more than the worst
formation step. The saturation of the scripted command itself costs nothing (no action can avoid
it); `info["residual_saturated"]` flags what the residual caused. Per agent-step under the scripted
controller the formation term is about -0.08 on the paper run and -0.33 to -1.46 in the suite's
harder scenarios (lag, mismatch, noise, placements), collisions and overlaps add 0 to -0.43
(`docs/training.md`, *The reward*, has the table from `python -m baselines.reward_ranking`); episode
returns rank fixed policies (scripted, lead compensation with k = 1 ... 5, a low-pass residual) as
the evaluation's mean RMS error does, in 89 of 90 resolvable pairs
(`tests/envs/test_reward_ranking.py`).

## Episode end

Truncation at `max_episode_steps` (default: the scenario's duration / dt, 70 s -> 1400 steps);
then every agent is removed. Collisions are penalised and reported, agents stay alive, unless
`terminate_on_collision=True`, which terminates (and removes) an agent in collision.

## Info (per agent)

`formation_error` [m], `nearest_robot_distance` [m], `nearest_obstacle_clearance` [m],
`collision`, `body_overlap`, `too_close`, `obstacle_collision` (bool), `base_command` and
`applied_command` [(N, rad/s)], `saturated`, `residual_saturated`, `lagged`, `steering_limited`,
`action_clipped` (bool), `obs_clipped` (int), `formation_mode` (str), `time` [s], and the reward
terms `reward_formation`, `reward_collision`, `reward_overlap`, `reward_effort`,
`reward_residual_saturation`: those of `step()` (`INFO_KEYS`). The infos of
`reset()` hold only `formation_mode` and `obs_clipped`.

## Arguments

`parallel_env(render_mode=None, config=None, **kwargs)`: `config` an `EnvConfig`, a mapping or a
YAML/JSON path; keyword arguments name `EnvConfig` fields (`action_mode`, `residual_scale`,
`residual_base`, `lagcomp_gain`, `observe_plant`, `history_length`, `acceleration_scale`,
`leader_is_agent`, `rewards`, `terminate_on_collision`,
`max_episode_steps`, `n_obstacles_observed`, `n_robots_observed`, `obstacle_sensing_range`,
`robot_sensing_range`) or `Scenario` fields (`n_robots`, obstacles, leader path, preset, ...).
Unknown keys raise `ValueError` naming the key. Checked at construction: every formation builder
runs; a fixed obstacle overlapping a robot's body at its (unperturbed) start is a `ValueError`
naming both; `dt > duration` is an error, `dt` above 5 actuator-lag time constants a warning;
`render_mode="human"` without a display raises `render.NoDisplayError`. `reset(seed=...)` takes
None or an int >= 0 (numpy integers too; booleans, floats and negatives raise); complex or
boolean actions raise `TypeError` naming the agent; `action_space`/`observation_space` of an
unknown agent raise `UnknownAgentError` (a KeyError and ValueError) listing the possible ones.
`env.observation_layout`: the entries as a read-only mapping name -> slice.

## Backends (`backend`)

`backend="compiled"` (the default) steps the world with
`carformation_env.compiled.step_and_command`, the physics and the scripted controller as numba
kernels; `backend="numpy"` with `world.step_and_command`, the readable reference. The compiled
step (equal to the numpy core to about 1e-12
relative, `tests/compiled`; its first call in a fresh install compiles, about a minute, then the
machine code is cached on disk). Observations, rewards and infos are computed the same way for
both. `parallel_env(backend=...)`, `gymnasium.make("CarFormation-v0", backend=...)`,
`BatchedCore(B, backend=...)` and the vector envs on it accept it; another value raises
`ValueError`.

## Version history

* v0: initial release.
* v0, addition (issue 5's suite): the scenario fields `controller_vehicle` (model mismatch: the
  scripted controller, the `"acceleration"` mode's linearization and the field's 1/M use these
  parameters, the dynamics the true `vehicle`) and `sensor_noise` (Gaussian noise on what each
  follower measures of its predecessor, drawn from the env's generator made in
  `reset(seed=...)`). With noise, the observation's `pred_position`, `pred_velocity` and
  `pred_heading` are the same noisy measurement the controller uses (and `slot_*` follow from
  it); everything else in the observation, the rewards and the infos is exact. Defaults
  (None) leave every run bit-identical to before.
* v0, addition (issue 5): `residual_base` ("raw", the default and the behaviour before, or
  "saturated"; see *Action modes*).
* v0, change (issue 16): the reward (bounded linear formation term, collision and overlap
  terms, no penalty for the scripted command's saturation; the old `saturation` weight is gone,
  `residual_saturation` charges only what the residual causes); the observation's `lag_input`
  and `acceleration` entries (observations are 4 entries longer) and the optional `plant` and
  `history`; `residual_base="lagcomp"` and `lagcomp_gain`; the reward terms and
  `residual_saturated` in `info`.
* v0, issue 13: the construction and argument checks of *Arguments* (an obstacle on a start,
  `dt > duration`, bad seeds and complex actions were accepted before); `observation_layout`;
  headless `"human"` rendering raises instead of drawing into an invisible window.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from carformation_env import compiled, world
from carformation_env.envs import checks, rewards
from carformation_env.envs.actions import ACTIONS, actions_to_command, residual_base
from carformation_env.envs.config import EnvConfig
from carformation_env.envs.observations import make_layout, observe
from carformation_env.presets import get_preset

__all__ = ["CarFormationParallelEnv", "parallel_env", "make_config", "residual_base",
           "actions_to_command", "merge_saturation", "step_reward_terms", "lag_pole",
           "push_history", "observe_world", "INFO_KEYS"]

_TRAIL = 200
_STATE_BOUND = 100.0

INFO_KEYS: tuple[str, ...] = (
    "formation_error", "nearest_robot_distance", "nearest_obstacle_clearance", "collision",
    "body_overlap", "too_close", "obstacle_collision", "base_command", "applied_command",
    "saturated", "residual_saturated", "lagged", "steering_limited", "action_clipped",
    "obs_clipped", "formation_mode", "time",
    *(f"reward_{t}" for t in rewards.REWARD_TERMS))
"""The per-agent info keys of ``step()``, in order (see *Info*)."""


def _obstacle_array(W: world.WorldState) -> np.ndarray:
    """``(K, 3)`` [x, y, radius] of the obstacles at the state's time."""
    return np.concatenate((W.obstacle_positions, W.obstacle_radii[:, None]), axis=1)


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


def info_arrays(sinfo: world.StepInfo, base_cmd, action_clipped, res_sat,
                terms: rewards.RewardTerms, n_clipped, mode, t) -> dict[str, np.ndarray]:
    """Every :data:`INFO_KEYS` entry as an array over all robots, ``(..., N)`` or ``(..., N, 2)``
    (``sinfo`` after :func:`merge_saturation`; ``n_clipped``, ``mode`` and ``t`` per
    environment, broadcast to its robots; ``formation_mode`` the mode index). The ParallelEnv
    and ``BatchedCore`` pick the agents' rows of the same arrays."""
    shape = sinfo.formation_error.shape
    per_env = {k: np.broadcast_to(np.asarray(v)[..., None], shape)
               for k, v in (("obs_clipped", n_clipped), ("formation_mode", mode), ("time", t))}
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
        **per_env,
    }
    for name, v in zip(rewards.REWARD_TERMS, terms, strict=True):
        out[f"reward_{name}"] = v
    return out


def lag_pole(sc) -> float:
    """a = exp(-dt / tau_f) of the scenario's actuator lag (0 without lag): the ``plant``
    observation entry."""
    act = sc.actuator
    if act.lag_mode == "none" or act.lag_time_constant == 0.0:
        return 0.0
    return math.exp(-sc.dt / act.lag_time_constant)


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


def observe_world(layout, W: world.WorldState, ctl: world.ControlInfo, base_used, limits,
                  cfg: EnvConfig, body_radius: float, pairs=None, history=None):
    """Every robot's observation ``(..., N, D)`` float32 and the clipped-entry count.

    ``base_used`` is :func:`residual_base`'s command (observed in residual mode, divided by the
    limits); ``history`` the buffer of :func:`push_history` (with ``history_length`` > 0).
    With sensor noise the ``pred_*`` entries are the controller's noisy measurement of the
    predecessor (``ctl.measured_predecessor``); otherwise they come from the exact state."""
    base_norm = base_used / limits if layout.base_command else None
    # Without noise the measurement is the exact predecessor state (the same gathers the
    # observation would make), so it is passed either way.
    meas = ctl.measured_predecessor
    obstacles = np.concatenate((W.obstacle_positions, W.obstacle_radii[..., None]), axis=-1)
    return observe(
        layout, W.robots, W.applied / limits, ctl.predecessor, ctl.slot, ctl.desired_vel,
        obstacles, W.obstacle_velocities, W.mode, body_radius=body_radius,
        wheelbase=cfg.scenario.vehicle.wheelbase, obstacle_range=cfg.obstacle_sensing_range,
        robot_range=cfg.robot_sensing_range, base_command_norm=base_norm, pairs=pairs,
        velocity=ctl.velocity, measured_predecessor=meas,
        lag_input_norm=W.lag.previous_input / limits, acceleration=ctl.acceleration,
        plant=lag_pole(cfg.scenario), history=history)


def make_config(config: Any = None, **kwargs: Any) -> EnvConfig:
    """An :class:`EnvConfig` from an EnvConfig, mapping or file path, updated by ``kwargs``."""
    if config is None:
        return EnvConfig.from_kwargs(**kwargs)
    if isinstance(config, EnvConfig):
        if not kwargs:
            return config
        return EnvConfig.from_dict({**config.to_dict(), **kwargs})
    if isinstance(config, (str, bytes)) or hasattr(config, "__fspath__"):
        from carformation_env.envs.config import load_mapping

        return EnvConfig.from_dict({**load_mapping(config), **kwargs})
    if not isinstance(config, Mapping):
        raise ValueError(
            f"config must be None, an EnvConfig, a mapping or a file path (or a shipped "
            f"scenario's name), got {type(config).__name__}"
        )
    return EnvConfig.from_dict({**dict(config), **kwargs})


class CarFormationParallelEnv(ParallelEnv):
    """PettingZoo ParallelEnv of the car formation; the module docstring is its manual."""

    metadata = {
        "name": "carformation_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(self, render_mode: str | None = None, config: Any = None,
                 backend: str = compiled.DEFAULT_BACKEND, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        if render_mode == "human":
            from carformation_env.render import check_display

            check_display()
        self.render_mode = render_mode
        self.backend = compiled.check_backend(backend)
        self.config = make_config(config, **kwargs)
        cfg = self.config
        checks.check_config(cfg)
        sc = cfg.scenario
        self.scenario = sc
        self._constants = world.prepare(sc)  # the scenario's constant tables, built once
        # the world step's backend: None for numpy, else the scenario's compiled tables
        self._prep = compiled.prepare_backend(backend, sc)
        self.n_robots = sc.n_robots
        first = 0 if cfg.leader_is_agent else 1
        self._agent_rows = np.arange(first, sc.n_robots)
        self.possible_agents = [f"robot_{i}" for i in self._agent_rows]
        self.agent_name_mapping = {a: int(i) for a, i in zip(self.possible_agents,
                                                             self._agent_rows, strict=True)}
        self.agents: list[str] = []
        self._mode_names = tuple(world.mode_names(sc))
        self._layout = make_layout(cfg.n_obstacles_observed, cfg.n_robots_observed,
                                   len(self._mode_names), ACTIONS[cfg.action_mode].base_observed,
                                   plant=cfg.observe_plant, history=cfg.history_length)
        self._limits = np.asarray(sc.actuator.limits, dtype=np.float64)
        self._residual_scale = np.asarray(cfg.residual_scale, dtype=np.float64)
        v = sc.vehicle
        self._u_min = get_preset(sc.preset).controller.u_min
        self._body_radius = 0.5 * float(np.hypot(v.length, v.width))
        self._observation_spaces = {
            a: spaces.Box(self._layout.low, self._layout.high, dtype=np.float32)
            for a in self.possible_agents
        }
        self._action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents
        }
        self._n_obstacles = len(sc.obstacles) + (
            sc.random_obstacles.count if sc.random_obstacles is not None else 0)
        state_dim = sc.n_robots * 7 + self._n_obstacles * 5 + len(self._mode_names) + 1
        self.state_space = spaces.Box(-_STATE_BOUND, _STATE_BOUND, shape=(state_dim,),
                                      dtype=np.float32)
        self._rng: np.random.Generator | None = None
        self._world: world.WorldState | None = None
        self._base: np.ndarray | None = None
        self._base_used: np.ndarray | None = None
        self._pre_sat: np.ndarray | None = None
        self._history: np.ndarray | None = None
        self._ctl: Any = None
        self._steps = 0
        self._trail: np.ndarray | None = None
        self._collided: np.ndarray | None = None
        self._renderer: Any = None
        self._rows_of: list[str] | None = None
        self._live_rows = np.zeros(0, dtype=np.int64)

    # ---------------------------------------------------------------- spaces
    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation Box (built once; the same object on every call)."""
        try:
            return self._observation_spaces[agent]
        except KeyError:
            raise checks.unknown_agent(agent, self.possible_agents) from None

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action Box (built once; the same object on every call)."""
        try:
            return self._action_spaces[agent]
        except KeyError:
            raise checks.unknown_agent(agent, self.possible_agents) from None

    @property
    def observation_layout(self) -> Mapping[str, slice]:
        """The observation's entries as named slices, read-only: ``obs[layout["speed"]]``
        (names and widths from ``envs/observations.py``'s layout, in order)."""
        return MappingProxyType(self._layout.slices())

    @property
    def np_random(self) -> np.random.Generator:
        """The env's one random generator (made in ``reset(seed=...)``)."""
        if self._rng is None:
            self._rng = np.random.default_rng()
        return self._rng

    # ---------------------------------------------------------------- reset / step
    def reset(self, seed: int | None = None, options: dict | None = None):
        seed = checks.validate_seed(seed)
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        self._world = world.reset(self.scenario, self._rng, self._constants)
        self._steps = 0
        self._collided = np.zeros(self.n_robots, dtype=bool)
        self.agents = list(self.possible_agents)
        self._base, self._ctl = world.scripted_command(self._world, self.scenario,
                                                       rng=self._rng, constants=self._constants)
        self._base_used, self._pre_sat = residual_base(self._base, self._world.applied,
                                                       self.config, self._limits)
        H = self.config.history_length
        self._history = np.zeros((self.n_robots, H, 4)) if H else None
        if self.render_mode is not None:
            self._trail = np.repeat(self._world.robots[None, :, :2], 1, axis=0)
        obs, n_clipped = self._observe()
        infos = {a: {"formation_mode": self._mode_names[self._world.mode],
                     "obs_clipped": n_clipped} for a in self.agents}
        return self._split(obs), infos

    def _check_actions(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict mapping agent names to arrays of shape (2,), "
                f"got {type(actions).__name__}"
            )
        keys = set(actions)
        live = set(self.agents)
        if keys != live:
            missing = sorted(live - keys)
            unknown = sorted(keys - live)
            raise ValueError(
                f"actions must have exactly one entry per live agent; missing: {missing}, "
                f"unknown or not live: {unknown}; live agents: {self.agents}"
            )
        if self._rows_of is not self.agents or self._live_rows.size != len(self.agents):
            self._rows_of = self.agents
            self._live_rows = np.fromiter((self.agent_name_mapping[a] for a in self.agents),
                                          dtype=np.int64, count=len(self.agents))
        rows = self._live_rows
        checks.check_action_dtypes(self.agents, [actions[k] for k in self.agents])
        try:
            a = np.asarray([actions[k] for k in self.agents], dtype=np.float64)
        except (ValueError, TypeError):
            a = None
        if a is None or a.shape != (len(self.agents), 2):
            shapes = {k: np.shape(actions[k]) for k in self.agents}
            bad = {k: v for k, v in shapes.items() if v != (2,)}
            raise ValueError(
                f"each action must be a float array of shape (2,); wrong for {bad or shapes}"
            )
        if not np.isfinite(a).all():
            bad = [k for k in self.agents if not np.isfinite(np.asarray(actions[k])).all()]
            raise ValueError(f"actions must be finite (no NaN or inf); non-finite for {bad}")
        return rows, a

    def step(self, actions: dict[str, Any]):
        if self._world is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over (no live agents): call reset()")
        rows, a = self._check_actions(actions)
        clipped_a = np.minimum(np.maximum(a, -1.0), 1.0)  # np.clip(a, -1, 1), unwrapped
        action_clipped = np.any(clipped_a != a, axis=1)
        cfg = self.config
        base_cmd, base_used, pre_sat = self._base, self._base_used, self._pre_sat
        command = actions_to_command(base_cmd, base_used, self._world.robots, rows, clipped_a,
                                     cfg, self._limits, self._residual_scale,
                                     self.scenario.assumed_vehicle, self._u_min)
        self._history = push_history(self._history, self._world, self._limits)
        # world.step, then world.scripted_command at the new state, by the numpy core or the
        # compiled one (``backend``).
        self._world, sinfo, self._base, self._ctl = compiled.step_world(
            self._world, command, self.scenario, self._prep, self._ctl, rng=self._rng,
            constants=self._constants)
        terms, res_sat = step_reward_terms(cfg, sinfo, rows, clipped_a, base_used,
                                           self._limits)
        sinfo = merge_saturation(sinfo, pre_sat)
        self._base_used, self._pre_sat = residual_base(self._base, self._world.applied, cfg,
                                                       self._limits)
        self._steps += 1
        self._collided = sinfo.collision
        if self._trail is not None:
            self._trail = np.concatenate((self._trail[-(_TRAIL - 1):],
                                          self._world.robots[None, :, :2]))
        obs, n_clipped = self._observe(sinfo.neighbors)

        reward_all = terms.total
        truncate = self._steps >= cfg.episode_steps
        terminated_rows = sinfo.collision if cfg.terminate_on_collision else np.zeros(
            self.n_robots, dtype=bool)
        live = self.agents
        clipped_by_row = np.zeros(self.n_robots, dtype=bool)
        clipped_by_row[rows] = action_clipped
        arrays = info_arrays(sinfo, base_cmd, clipped_by_row, res_sat, terms, n_clipped,
                             self._world.mode, self._world.t)
        # Per-agent dicts from whole-array conversions (tolist, one fancy index per key);
        # ``rows`` are the live agents' robot rows, in ``self.agents`` order.
        cols = {k: (v[rows] if v.ndim == 2 else v[rows].tolist()) for k, v in arrays.items()}
        cols["formation_mode"] = [self._mode_names[m] for m in cols["formation_mode"]]
        info_d = {agent: {k: cols[k][j] for k in INFO_KEYS} for j, agent in enumerate(live)}
        obs_d = dict(zip(live, obs[rows], strict=True))
        rew_d = dict(zip(live, reward_all[rows].tolist(), strict=True))
        term_l = terminated_rows[rows].tolist()
        term_d = dict(zip(live, term_l, strict=True))
        trunc_d = dict.fromkeys(live, bool(truncate))
        if truncate:
            self.agents = []
        elif any(term_l):
            self.agents = [a for a, te in zip(live, term_l, strict=True) if not te]
        if self.render_mode == "human":
            self.render()
        return obs_d, rew_d, term_d, trunc_d, info_d

    # ---------------------------------------------------------------- observations / state
    def _observe(self, pairs=None) -> tuple[np.ndarray, int]:
        return observe_world(self._layout, self._world, self._ctl, self._base_used,
                             self._limits, self.config, self._body_radius, self._pairs_ok(pairs),
                             history=self._history)

    def _pairs_ok(self, pairs):
        """The world's neighbour pairs, if they cover the observations' robot sensing range."""
        if pairs is None or self.config.robot_sensing_range > world.pair_radius(self.scenario):
            return None
        return pairs

    def _split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[self.agent_name_mapping[a]] for a in self.agents}

    @property
    def world_state(self) -> world.WorldState:
        """The current :class:`~carformation_env.world.WorldState` (read it, do not modify it):
        every robot's reduced state, the leader included, obstacles and the formation mode; for
        scripted policies, evaluation and plots."""
        if self._world is None:
            raise RuntimeError("call reset() before reading world_state")
        return self._world

    @property
    def base_command(self) -> np.ndarray:
        """The scripted controller's command ``(N, 2)`` [N, rad/s] at the current state, before
        the actuators: what a zero residual applies (a copy)."""
        if self._base is None:
            raise RuntimeError("call reset() before reading base_command")
        return self._base.copy()

    @property
    def control_info(self) -> world.ControlInfo:
        """The scripted controller's :class:`~carformation_env.world.ControlInfo` at the current
        state (slots, desired accelerations, the V of eq 8, ...); read it, do not modify it."""
        if self._ctl is None:
            raise RuntimeError("call reset() before reading control_info")
        return self._ctl

    def state(self) -> np.ndarray:
        """Global state: every robot's [x, y] relative to the leader, cos/sin theta, phi, u,
        applied tau1/tau1max... see the manual; float32 in the state_space Box."""
        if self._world is None:
            raise RuntimeError("call reset() before state()")
        W = self._world
        r = W.robots
        origin = r[0, :2]
        rob = np.concatenate(
            (r[:, :2] - origin, np.cos(r[:, 2:3]), np.sin(r[:, 2:3]), r[:, 3:5],
             W.applied[:, :1] / self._limits[0]), axis=1)
        obst = _obstacle_array(W)
        obs_part = np.concatenate((obst[:, :2] - origin, obst[:, 2:3], W.obstacle_velocities),
                                  axis=1)
        onehot = np.zeros(len(self._mode_names))
        onehot[int(W.mode)] = 1.0
        s = np.concatenate((rob.ravel(), obs_part.ravel(), onehot,
                            [float(W.t) / self.scenario.duration]))
        return np.clip(np.nan_to_num(s), -_STATE_BOUND, _STATE_BOUND).astype(np.float32)

    # ---------------------------------------------------------------- rendering
    def _frame(self):
        from carformation_env.render import world_frame

        return world_frame(self._world, self._ctl.slot, self.scenario.vehicle, self._mode_names,
                           trails=None if self._trail is None else np.swapaxes(self._trail, 0, 1),
                           collided=self._collided)

    def render(self):
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn(
                "render() called without a render_mode; set render_mode='rgb_array' or 'human'"
            )
            return None
        if self._world is None:
            raise RuntimeError("call reset() before render()")
        from carformation_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer()
        if self.render_mode == "rgb_array":
            return self._renderer.render_rgb(self._frame())
        self._renderer.render_human(self._frame(), fps=self.metadata["render_fps"])
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ---------------------------------------------------------------- pickling
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None  # pygame surfaces do not pickle; re-made on demand
        return state

    def __deepcopy__(self, memo):
        new = self.__class__.__new__(self.__class__)
        memo[id(self)] = new
        for k, v in self.__dict__.items():
            setattr(new, k, None if k == "_renderer" else copy.deepcopy(v, memo))
        return new


def parallel_env(render_mode: str | None = None, config: Any = None, **kwargs: Any
                 ) -> CarFormationParallelEnv:
    """The PettingZoo ParallelEnv; see the module docstring for the manual (``backend=``:
    *Backends*)."""
    return CarFormationParallelEnv(render_mode=render_mode, config=config, **kwargs)
