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
ones the scripted controller tracks. (With `vehicle={"model": "kinematic_bicycle"}` the robots
run the kinematic bicycle instead; see *Arguments*.)

## Action modes (`action_mode`)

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
velocity (the formation error); the K nearest obstacles within sensing range, sorted by
clearance (each obstacle as the geometry seam `carformation_env.obstacles` gives it: the nearest
point of its boundary relative to the own centre, its velocity relative to the own, the
clearance c (signed distance to the boundary, < 0 inside), mask; padded); the K nearest robots
(relative position, velocity, body radius, mask; padded); the formation mode (one-hot); in
residual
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
`vehicle={"model": "kinematic_bicycle"}` swaps the paper's rigid-body car (`"dynamic_car"`,
the default) for the kinematic bicycle of highway-env and VMAS, a cheap ablation with the same
state, command [tau1 N, tau2 rad/s] (tau1 / M is its acceleration), actuators and scripted
controller (its own eq (10)); both backends run it (``docs/model.md`` section 10).
Unknown keys raise `ValueError` naming the key. Checked at construction: every formation builder
runs; a fixed obstacle overlapping a robot's body at its (unperturbed) start is a `ValueError`
naming both; `dt > duration` is an error, `dt` above 5 actuator-lag time constants a warning;
`render_mode="human"` without a display raises `render.NoDisplayError`. `reset(seed=...)` takes
None or an int >= 0 (numpy integers too; booleans, floats and negatives raise); complex or
boolean actions raise `TypeError` naming the agent; `action_space`/`observation_space` of an
unknown agent raise `UnknownAgentError` (a KeyError and ValueError) listing the possible ones.
`env.observation_layout`: the entries as a read-only mapping name -> slice.

## Backends (`backend`)

`backend="compiled"` (the default) runs the whole step in one numba call
(`carformation_env.compiled.pipeline`): the action mode, the actuators and the world step, the
scripted controller at the new state, the reward terms, the residual base, the observations
and every info array. `backend="numpy"` runs the same parts one numpy function after the other
(`carformation_env.envs.pipeline`, the readable reference). The two agree to 1e-9 relative per
step from the same state (`tests/envs/test_pipeline.py`; not bit for bit: other summation
orders, libm sin/cos); each is bit-identical with itself for the same seed and actions. The
sensor noise is drawn from the env's generator in the same order by both. The first compiled
call in a fresh install compiles the kernels (a few minutes), then the machine code is cached
on disk (`compiled.warm_up()` pays it up front; `docs/performance.md` has the times).
A compiled step that continues from the state the previous one returned copies the kernel's
inputs from that step's arrays instead of packing the `world_state` NamedTuples
(`compiled.entry.Workspace`; the same results bit for bit); a state replaced by hand is packed.
Every array a step returns (observations, the infos' commands, `world_state`, `control_info`)
is its own: no later step writes into it (`tests/compiled/test_entry.py`).
`parallel_env(backend=...)`, `gymnasium.make("CarFormation-v0", backend=...)`,
`gymnasium.make_vec(..., backend=...)`, `BatchedCore(B, backend=...)`, the SB3 VecEnvs (as an
env keyword argument) and the trainer's config (`env_backend`) accept it; another value raises
`ValueError`. `env.env_spec` holds the env's constants (agents, layout, limits, spaces, the
backend's tables), shared with `BatchedCore`.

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
* v0, change (issue 12): obstacle kinds behind one geometry seam (`carformation_env.obstacles`):
  circles and oriented rectangles (walls; `ObstacleSpec(shape="rectangle", size=(length,
  width), angle=...)`, the shipped `walls` scenario). An obstacle row of the observation is now
  the nearest boundary point, the relative velocity, the clearance and the mask (before: the
  centre, the relative velocity, the radius and the mask; session 5's policy was trained on
  those, the committed one was retrained on the new rows), and `state()` has 8 columns per
  obstacle (before 5: the kind, second shape parameter and orientation added). Circles'
  field, reports and runs are unchanged to rounding.
* v0, issue 13: the construction and argument checks of *Arguments* (an obstacle on a start,
  `dt > duration`, bad seeds and complex actions were accepted before); `observation_layout`;
  headless `"human"` rendering raises instead of drawing into an invisible window.
"""

from __future__ import annotations

import copy
import itertools
import operator
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from carformation_env import compiled, world
from carformation_env.envs import checks, pipeline
from carformation_env.envs.pipeline import INFO_KEYS
from carformation_env.envs.spec import STATE_BOUND, EnvSpec, build_spec, make_config

__all__ = ["CarFormationParallelEnv", "parallel_env", "make_config", "INFO_KEYS"]

_TRAIL = 200
_ENV_INFO_AT = INFO_KEYS.index(pipeline.ENV_INFO_KEYS[0])
assert INFO_KEYS[_ENV_INFO_AT:_ENV_INFO_AT + len(pipeline.ENV_INFO_KEYS)] == \
    pipeline.ENV_INFO_KEYS  # (the per-environment keys are contiguous in INFO_KEYS)
_DTYPE = operator.attrgetter("dtype")
_REAL_DTYPES = frozenset(np.dtype(c) for c in np.typecodes["AllFloat"] + np.typecodes["AllInteger"]
                         if np.dtype(c).kind in "fiu")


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
        compiled.check_backend(backend)
        spec = build_spec(make_config(config, **kwargs), backend)
        self.env_spec: EnvSpec = spec
        """The env's constants (agents, layout, limits, spaces, backend tables)."""
        self.backend = spec.backend
        self.config = spec.config
        self.scenario = spec.scenario
        self.n_robots = spec.n_robots
        self.possible_agents = list(spec.agent_names)
        self.agent_name_mapping = {a: int(i) for a, i in zip(self.possible_agents,
                                                             spec.agent_rows, strict=True)}
        self.agents: list[str] = []
        # one Box per agent, built once (the same object on every call)
        self._observation_spaces = {
            a: spaces.Box(spec.layout.low, spec.layout.high, dtype=np.float32)
            for a in self.possible_agents}
        self._action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
                               for a in self.possible_agents}
        self.state_space = spec.state_space
        self._rng: np.random.Generator | None = None
        self._state: pipeline.StepState | None = None
        self._workspace = pipeline.workspace(spec)
        self._steps = 0
        self._trail: np.ndarray | None = None
        self._collided: np.ndarray | None = None
        self._renderer: Any = None
        self._rows_of: list[str] | None = None
        self._live_rows: np.ndarray | slice = np.zeros(0, dtype=np.int64)
        self._live_rows_list: list[int] = []
        self._live_set: frozenset[str] = frozenset()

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
        return self.env_spec.observation_layout

    @property
    def np_random(self) -> np.random.Generator:
        """The env's one random generator (made in ``reset(seed=...)``)."""
        if self._rng is None:
            self._rng = np.random.default_rng()
        return self._rng

    @np_random.setter
    def np_random(self, generator: np.random.Generator) -> None:
        """Use ``generator`` from the next ``reset(seed=None)`` on (as Gymnasium's
        ``Env.np_random``; the single-agent wrapper hands its own generator in)."""
        if not isinstance(generator, np.random.Generator):
            raise ValueError(f"np_random must be a numpy.random.Generator, got "
                             f"{type(generator).__name__}")
        self._rng = generator

    # ---------------------------------------------------------------- reset / step
    def reset(self, seed: int | None = None, options: dict | None = None):
        seed = checks.validate_seed(seed)
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        spec = self.env_spec
        W = world.reset(self.scenario, self._rng, spec.constants)
        self._state, obs, n_clipped = pipeline.reset(spec, W, self._rng)
        self._steps = 0
        self._collided = np.zeros(self.n_robots, dtype=bool)
        self.agents = list(self.possible_agents)
        if self.render_mode is not None:
            self._trail = W.robots[None, :, :2].copy()
        mode = spec.mode_names[W.mode]
        infos = {a: {"formation_mode": mode, "obs_clipped": n_clipped} for a in self.agents}
        return self._split(obs), infos

    def _check_actions(self, actions: Any) -> tuple[np.ndarray | slice, np.ndarray]:
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict mapping agent names to arrays of shape (2,), "
                f"got {type(actions).__name__}"
            )
        live = self.agents
        if self._rows_of is not live or len(self._live_rows_list) != len(live):
            self._rows_of = live
            self._live_rows_list = [self.agent_name_mapping[a] for a in live]
            self._live_set = frozenset(live)
            # every agent live: their rows as the spec's slice (views, no fancy-index copies)
            self._live_rows = self.env_spec.rows if live == self.possible_agents else \
                np.asarray(self._live_rows_list, dtype=np.int64)
        if actions.keys() != self._live_set:
            keys = set(actions)
            missing = sorted(set(live) - keys)
            unknown = sorted(keys - set(live))
            raise ValueError(
                f"actions must have exactly one entry per live agent; missing: {missing}, "
                f"unknown or not live: {unknown}; live agents: {self.agents}"
            )
        values = list(map(actions.__getitem__, live))
        try:  # real arrays need no per-agent check
            real = set(map(_DTYPE, values)) <= _REAL_DTYPES
        except AttributeError:  # (lists, scalars)
            real = False
        if not real:
            checks.check_action_dtypes(live, values)
        try:
            a = np.asarray(values, dtype=np.float64)
        except (ValueError, TypeError):
            a = None
        if a is None or a.shape != (len(live), 2):
            shapes = {k: np.shape(actions[k]) for k in live}
            bad = {k: v for k, v in shapes.items() if v != (2,)}
            raise ValueError(
                f"each action must be a float array of shape (2,); wrong for {bad or shapes}"
            )
        if not np.isfinite(a).all():
            bad = [k for k in live if not np.isfinite(np.asarray(actions[k])).all()]
            raise ValueError(f"actions must be finite (no NaN or inf); non-finite for {bad}")
        return self._live_rows, a

    def step(self, actions: dict[str, Any]):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over (no live agents): call reset()")
        rows, a = self._check_actions(actions)
        cfg = self.config
        # the whole step (actions, world, rewards, observations, infos) by the backend
        self._state, out = pipeline.step(self.env_spec, self._state, a, rows, self._rng,
                                         self._workspace)
        W = self._state.world
        self._steps += 1
        self._collided = out.collision
        if self._trail is not None:
            self._trail = np.concatenate((self._trail[-(_TRAIL - 1):], W.robots[None, :, :2]))
        truncate = self._steps >= cfg.episode_steps
        live = self.agents
        info_d = dict(zip(live, self._agent_infos(out, rows, W), strict=True))
        obs_d = dict(zip(live, out.obs[rows], strict=True))
        rew_d = dict(zip(live, out.reward[rows].tolist(), strict=True))
        if cfg.terminate_on_collision:
            term_l = out.collision[rows].tolist()
        else:
            term_l = [False] * len(live)
        term_d = dict(zip(live, term_l, strict=True))
        trunc_d = dict.fromkeys(live, bool(truncate))
        if truncate:
            self.agents = []
        elif any(term_l):
            self.agents = [a for a, te in zip(live, term_l, strict=True) if not te]
        if self.render_mode == "human":
            self.render()
        return obs_d, rew_d, term_d, trunc_d, info_d

    def _agent_infos(self, out: pipeline.StepOutput, rows, W: world.WorldState) -> list[dict]:
        """The live agents' info dicts (``rows``: their robot rows, in ``self.agents`` order),
        keys in :data:`INFO_KEYS` order: Python floats and bools from one ``tolist`` per key,
        the ``(2,)`` commands as rows of the step's arrays, the per-environment entries
        (``pipeline.ENV_INFO_KEYS``) once."""
        every = isinstance(rows, slice)  # (a slice: slice the Python list, not the array)
        columns: list = [list(v[rows]) if v.ndim == 2 else
                         v.tolist()[rows] if every else v[rows].tolist()
                         for v in map(out.infos.__getitem__, pipeline.ROBOT_INFO_KEYS)]
        columns[_ENV_INFO_AT:_ENV_INFO_AT] = map(itertools.repeat, (
            int(out.n_clipped), self.env_spec.mode_names[int(W.mode)], float(W.t)))
        return [dict(zip(INFO_KEYS, v, strict=True)) for v in zip(*columns, strict=False)]

    # ---------------------------------------------------------------- observations / state
    def _split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[self.agent_name_mapping[a]] for a in self.agents}

    @property
    def _world(self) -> world.WorldState | None:
        """The world of the step state (settable: tests and tools move robots)."""
        return None if self._state is None else self._state.world

    @_world.setter
    def _world(self, W: world.WorldState) -> None:
        self._state = self._state._replace(world=W)

    @property
    def _ctl(self) -> world.ControlInfo | None:
        return None if self._state is None else self._state.ctl

    @property
    def _base(self) -> np.ndarray | None:
        return None if self._state is None else self._state.base

    @property
    def started(self) -> bool:
        """True once ``reset()`` has run (the env has a state to step from)."""
        return self._state is not None

    @property
    def world_state(self) -> world.WorldState:
        """The current :class:`~carformation_env.world.WorldState` (read it, do not modify it):
        every robot's reduced state, the leader included, obstacles and the formation mode; for
        scripted policies, evaluation and plots."""
        if self._state is None:
            raise RuntimeError("call reset() before reading world_state")
        return self._state.world

    @property
    def base_command(self) -> np.ndarray:
        """The scripted controller's command ``(N, 2)`` [N, rad/s] at the current state, before
        the actuators: what a zero residual applies (a copy)."""
        if self._state is None:
            raise RuntimeError("call reset() before reading base_command")
        return np.array(self._state.base)

    @property
    def control_info(self) -> world.ControlInfo:
        """The scripted controller's :class:`~carformation_env.world.ControlInfo` at the current
        state (slots, desired accelerations, the V of eq 8, ...); read it, do not modify it."""
        if self._state is None:
            raise RuntimeError("call reset() before reading control_info")
        return self._state.ctl

    def state(self) -> np.ndarray:
        """Global state, float32 in the state_space Box: per robot [x, y] relative to the
        leader, cos/sin theta, phi, u, applied tau1/tau1max (7); per obstacle its centre
        relative to the leader, first shape parameter (a circle's radius), velocity, kind code
        (``obstacles.KINDS``), second shape parameter and orientation (8, ``OBSTACLE_STATE``:
        the geometry of ``WorldState``); the formation mode one-hot; t / duration."""
        if self._state is None:
            raise RuntimeError("call reset() before state()")
        W = self._state.world
        r = W.robots
        origin = r[0, :2]
        rob = np.concatenate(
            (r[:, :2] - origin, np.cos(r[:, 2:3]), np.sin(r[:, 2:3]), r[:, 3:5],
             W.applied[:, :1] / self.env_spec.limits[0]), axis=1)
        obs_part = np.concatenate(
            (W.obstacle_positions - origin, W.obstacle_shape[:, :1], W.obstacle_velocities,
             W.obstacle_kind[:, None], W.obstacle_shape[:, 1:], W.obstacle_angle[:, None]),
            axis=1)
        onehot = np.zeros(len(self.env_spec.mode_names))
        onehot[int(W.mode)] = 1.0
        s = np.concatenate((rob.ravel(), obs_part.ravel(), onehot,
                            [float(W.t) / self.scenario.duration]))
        return np.clip(np.nan_to_num(s), -STATE_BOUND, STATE_BOUND).astype(np.float32)

    # ---------------------------------------------------------------- rendering
    def _frame(self):
        from carformation_env.render import world_frame

        return world_frame(self._world, self._ctl.slot, self.scenario.vehicle,
                           self.env_spec.mode_names,
                           trails=None if self._trail is None else np.swapaxes(self._trail, 0, 1),
                           collided=self._collided)

    def render(self):
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn(
                "render() called without a render_mode; set render_mode='rgb_array' or 'human'"
            )
            return None
        if self._state is None:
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
