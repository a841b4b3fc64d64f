"""# Batched environments: B CarFormation environments stepped in one call

| Class                  | What                                                              |
|------------------------|-------------------------------------------------------------------|
| `BatchedCore`          | B PettingZoo-equivalent environments on ``(B, A, ...)`` arrays    |
| `CarFormationVectorEnv`| Gymnasium 1.x ``VectorEnv`` of ``CarFormation-v0``:               |
|                        | ``gymnasium.make_vec("CarFormation-v0", num_envs=B,``             |
|                        | ``vectorization_mode="vector_entry_point")``                      |

The stable-baselines3 ``VecEnv`` on :class:`BatchedCore` (parameter sharing, one slot per agent
per environment) is ``training.vec_env.BatchedVecEnv``: the library itself does not import SB3.

Both run the batch-general world (:mod:`carformation_env.world`,
:mod:`carformation_env.batched`): dynamics, actuators, controller, potential field, switching,
observations and rewards of all B environments in one call of the same functions the
PettingZoo ParallelEnv uses; no Python loop over environments or robots on the step path
(only the environments being reset are visited, each drawing from its own
``np.random.Generator``). Environment b equals a ``CarFormationParallelEnv`` with the same
config, seed and actions to the closed-loop tolerance of ``tests/tolerance.py`` (a different
code path: batch axes change numpy's rounding): states, observations, rewards and infos
(``tests/test_batched.py``); the same batch and seeds give the same run bit for bit.

## BatchedCore

``core.reset(seeds=None, indices=None)`` resets all (or the listed) environments: a given seed
makes a new generator (``np.random.default_rng(seed)``), ``None`` continues the environment's
generator (a fresh one the first time), as ``ParallelEnv.reset``. ``core.step(actions)`` takes
``(B, A, 2)`` normalised actions (agents in ``possible_agents`` order) and returns
``(obs (B, A, D) float32, rewards (B, A) float64, terminated (B, A) bool, truncated (B,) bool,
infos)``; ``infos`` maps each per-agent info key of the ParallelEnv to a ``(B, A[, 2])`` array
(``formation_mode`` is the mode index, ``mode_names`` its names). Unlike the ParallelEnv, all
agents keep acting until the caller resets the environment: both wrappers below end an
environment's episode for all its agents when any agent terminates (as the single-agent
Gymnasium view and the SB3 adapter of ``training/vec_env.py`` do).

## CarFormationVectorEnv (Gymnasium)

Sub-environment k is ``gymnasium.make("CarFormation-v0", **config)``: observation
``(A * D,)``, action ``(2 A,)``, reward the mean of the agents' rewards, terminated when any
agent terminates, truncated at the step limit (``max_episode_steps``, by default the
scenario's duration / dt: 1400 steps for the paper run). ``metadata["autoreset_mode"]`` is
``AutoresetMode.NEXT_STEP`` (Gymnasium's default; the step after an episode ends resets that
environment, returns its first observation, reward 0 and no termination) or ``SAME_STEP``
(``autoreset_mode=...``: the finished environment is reset in the same step, its last
observation and info in ``info["final_obs"]``/``info["final_info"]`` with the mask
``info["_final_obs"]``). ``reset(seed=s)`` seeds environment k with ``s + k``
(or a list of seeds); ``options={"reset_mask": mask}`` resets only the masked environments.
Infos are dicts of ``(B,)`` arrays: ``formation_error`` (mean over agents), ``collisions``,
``saturated`` (counts), ``formation_mode`` (index into ``mode_names``), ``time``, and
``agents``: the per-agent arrays ``(B, A[, 2])``. ``reset()`` returns per-env infos:
``formation_mode`` and ``obs_clipped`` ``(B,)`` (per agent ``(B, A)`` under ``agents``) with
Gymnasium's masks ``_formation_mode``, ``_obs_clipped``, ``_agents`` (the environments reset).
``render_mode="rgb_array"``: ``render()`` returns a tuple of B uint8 H x W x 3 frames, each the
single env's picture without trails. ``observation_layout``: the per-agent named slices.

## Version history

* v0: initial release.
* v0, issue 13: ``reset()`` infos (were ``{}``), ``render_mode="rgb_array"``,
  ``observation_layout``; seeds checked as in the single env.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from carformation_env import batched, world
from carformation_env.envs import checks, pipeline
from carformation_env.envs.pipeline import INFO_KEYS
from carformation_env.envs.spec import EnvSpec, make_spec
from carformation_env.scenario import ObstacleSpec

__all__ = ["BatchedCore", "CarFormationVectorEnv", "INFO_KEYS"]


class BatchedCore:
    """B environments of one config on ``(B, A, ...)`` arrays (see the module docstring).

    Args:
        num_envs: B >= 1.
        config, **kwargs: as :func:`carformation_env.parallel_env` (an ``EnvConfig``, a mapping
            or a file, and/or keyword arguments; unknown keys raise ``ValueError``), including
            ``backend="compiled" | "numpy"`` (see the ParallelEnv's manual, *Backends*).
    """

    def __init__(self, num_envs: int, config: Any = None, **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        spec = make_spec(config, **kwargs)
        self.env_spec: EnvSpec = spec
        """The environments' constants (agents, layout, limits, spaces, backend tables)."""
        self.config = spec.config
        self.scenario = spec.scenario
        self.backend = spec.backend
        self.num_envs = int(num_envs)
        self.n_robots = spec.n_robots
        self.possible_agents = list(spec.agent_names)
        self.n_agents = spec.n_agents
        # The agents' robot rows are always the contiguous range first..N-1: as a slice, every
        # per-agent output below is a view (no copy; C-ordered rows, unlike a fancy index).
        self.rows = spec.rows
        self.mode_names = spec.mode_names
        self.single_observation_space = spec.observation_space
        self.single_action_space = spec.action_space
        self.rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self.state: pipeline.StepState | None = None
        self._workspace = pipeline.workspace(spec)
        self.steps = np.zeros(self.num_envs, dtype=np.int64)

    @property
    def observation_layout(self):
        """One agent's observation entries as named slices (read-only)."""
        return self.env_spec.observation_layout

    def observation_space(self, agent: str):
        """The agent's observation Box (one object for every agent, as ``single_...``)."""
        self._check_agent(agent)
        return self.single_observation_space

    def action_space(self, agent: str):
        """The agent's action Box (one object for every agent)."""
        self._check_agent(agent)
        return self.single_action_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise checks.unknown_agent(agent, self.possible_agents)

    def _part(self, name: str):
        return None if self.state is None else getattr(self.state, name)

    world = property(lambda self: self._part("world"), doc="The batched ``WorldState``.")
    ctl = property(lambda self: self._part("ctl"), doc="The batched ``ControlInfo``.")
    base = property(lambda self: self._part("base"), doc="``(B, N, 2)`` scripted commands.")
    base_used = property(lambda self: self._part("base_used"), doc="``(B, N, 2)`` residual base.")
    pre_sat = property(lambda self: self._part("pre_sat"), doc="``(B, N)`` or None.")
    history = property(lambda self: self._part("history"), doc="``(B, N, H, 4)`` or None.")

    # ------------------------------------------------------------------ reset
    def reset(self, seeds=None, indices=None, layouts=None) -> tuple[np.ndarray, np.ndarray]:
        """Reset all environments, or those in ``indices``; ``seeds`` one per reset env (or None).

        ``layouts`` (optional): one obstacle list per reset environment (``ObstacleSpec``s or
        their mappings), static or at constant velocity, as many as the config's scenario has:
        environment b then starts with those obstacles instead of the scenario's (the world
        steps obstacles from its state, so B placements run as one batch; evaluation's
        placement families use it). Returns the reset environments' observations
        ``(len, A, D)`` and clipped counts.
        """
        if indices is None:
            idx = np.arange(self.num_envs)
        else:
            idx = np.asarray(indices, dtype=np.intp).reshape(-1)
            if self.state is None and idx.size != self.num_envs:
                raise RuntimeError("the first reset must reset every environment")
        if seeds is None:
            seeds = [None] * idx.size
        elif isinstance(seeds, int | np.integer):
            seeds = [int(seeds) + k for k in range(idx.size)]
        seeds = list(seeds)
        if len(seeds) != idx.size:
            raise ValueError(f"need one seed per reset environment ({idx.size}), got {len(seeds)}")
        for b, s in zip(idx.tolist(), seeds, strict=True):
            if s is not None or self.rngs[b] is None:
                self.rngs[b] = np.random.default_rng(s)
        spec = self.env_spec
        scenarios = [self.scenario] * idx.size if layouts is None else self._layout_scenarios(
            layouts, idx.size)
        # a layout's scenario has its own constants (the world checks they belong to it)
        sub = batched.stack([world.reset(sc, self.rngs[b], None if layouts else spec.constants)
                             for sc, b in zip(scenarios, idx.tolist(), strict=True)])
        new, obs, n_clipped = pipeline.reset(spec, sub, [self.rngs[b] for b in idx.tolist()])
        if indices is None or self.state is None:
            order = np.argsort(idx)
            if not np.array_equal(order, np.arange(idx.size)):
                new = _take_state(new, order)
            self.state = new
        else:
            self.state = _set_state(self.state, idx, new)
        self.steps[idx] = 0
        return obs[:, self.rows], n_clipped

    def _layout_scenarios(self, layouts, n: int) -> list:
        """The scenario with each obstacle list of ``layouts`` (checked: count, no paths)."""
        layouts = list(layouts)
        if len(layouts) != n:
            raise ValueError(f"layouts needs one obstacle list per reset environment ({n}), "
                             f"got {len(layouts)}")
        K = len(self.scenario.obstacles)
        if any(ob.path is not None for ob in self.scenario.obstacles):
            raise ValueError("layouts: the config's scenario has obstacles on paths; layouts "
                             "replace static or constant-velocity obstacles only")
        out = []
        for k, lay in enumerate(layouts):
            sc = self.scenario.replace(obstacles=tuple(
                ob if isinstance(ob, ObstacleSpec) else ObstacleSpec.from_dict(ob) for ob in lay))
            if len(sc.obstacles) != K or any(ob.path is not None for ob in sc.obstacles):
                raise ValueError(f"layouts[{k}] must hold {K} obstacles without paths (as the "
                                 f"config's scenario), got {len(sc.obstacles)}")
            out.append(sc)
        return out

    # ------------------------------------------------------------------ step
    def step(self, actions):
        """One step of every environment; see the module docstring for the returns."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=np.float64)
        shape = (self.num_envs, self.n_agents, 2)
        if a.shape != shape:
            a = a.reshape(shape) if a.size == np.prod(shape) else a
            if a.shape != shape:
                raise ValueError(f"actions must have shape {shape}, got {np.shape(actions)}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (no NaN or inf)")
        rows = self.rows
        # the whole step (actions, world, rewards, observations, infos) by the backend
        self.state, out = pipeline.step(self.env_spec, self.state, a, rows, self.rngs,
                                        self._workspace)
        self.steps += 1
        truncated = self.steps >= self.config.episode_steps
        if self.config.terminate_on_collision:
            terminated = out.collision[:, rows]
        else:
            terminated = np.zeros((self.num_envs, self.n_agents), dtype=bool)
        W = self.state.world
        per_env = pipeline.env_info_arrays(out.n_clipped, W.mode, W.t, terminated.shape)
        infos = {k: per_env[k] if k in per_env else out.infos[k][:, rows] for k in INFO_KEYS}
        return out.obs[:, rows], out.reward[:, rows], terminated, truncated, infos

    def agent_info(self, infos: dict, b: int, j: int) -> dict[str, Any]:
        """The ParallelEnv-style info dict of agent ``j`` of environment ``b``."""
        out: dict[str, Any] = {}
        for k in INFO_KEYS:
            v = infos[k][b, j]
            if v.ndim == 1:
                out[k] = v.copy()
            elif k == "formation_mode":
                out[k] = self.mode_names[int(v)]
            elif k == "obs_clipped":
                out[k] = int(v)
            elif v.dtype == bool:
                out[k] = bool(v)
            else:
                out[k] = float(v)
        return out


def _set(a, idx, sub):
    """A copy of ``a`` with rows ``idx`` replaced by ``sub``."""
    out = np.array(a, copy=True)
    out[idx] = sub
    return out


def _take_rows(nt, idx):
    return type(nt)(*(np.asarray(v)[idx] for v in nt))


def _set_rows(nt, idx, sub):
    return type(nt)(*(_set(v, idx, s) for v, s in zip(nt, sub, strict=True)))


def _take_state(st: pipeline.StepState, order) -> pipeline.StepState:
    """``st`` with its environments in ``order``."""
    return pipeline.StepState(
        batched.take(st.world, order), _take_rows(st.ctl, order), st.base[order],
        st.base_used[order], None if st.pre_sat is None else st.pre_sat[order],
        None if st.history is None else st.history[order])


def _set_state(st: pipeline.StepState, idx, sub: pipeline.StepState) -> pipeline.StepState:
    """``st`` with environments ``idx`` replaced by those of ``sub``."""
    return pipeline.StepState(
        batched.set_envs(st.world, idx, sub.world), _set_rows(st.ctl, idx, sub.ctl),
        _set(st.base, idx, sub.base), _set(st.base_used, idx, sub.base_used),
        None if sub.pre_sat is None else _set(st.pre_sat, idx, sub.pre_sat),
        None if sub.history is None else _set(st.history, idx, sub.history))


# ---------------------------------------------------------------------- Gymnasium VectorEnv
try:
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space
except ImportError:  # pragma: no cover - gymnasium < 1.1 has no AutoresetMode
    import enum

    from gymnasium.vector import VectorEnv

    class AutoresetMode(enum.Enum):
        NEXT_STEP = "NextStep"
        SAME_STEP = "SameStep"
        DISABLED = "Disabled"

    from gymnasium.vector.utils import batch_space


class CarFormationVectorEnv(VectorEnv):
    """``num_envs`` ``CarFormation-v0`` environments as one Gymnasium ``VectorEnv``."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP,
                "render_fps": 20}

    def __init__(self, num_envs: int = 1, *, autoreset_mode: Any = None,
                 render_mode: str | None = None, config: Any = None, **kwargs: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"CarFormationVectorEnv renders only render_mode='rgb_array' (a "
                             f"frame per environment), got {render_mode!r}")
        self.core = BatchedCore(num_envs, config=config, **kwargs)
        self.num_envs = self.core.num_envs
        mode = AutoresetMode.NEXT_STEP if autoreset_mode is None else AutoresetMode(
            autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {mode}")
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self._renderer: Any = None
        self._collided: np.ndarray | None = None
        A = self.core.n_agents
        o = self.core.single_observation_space
        self.agent_names = list(self.core.possible_agents)
        self.mode_names = self.core.mode_names
        self.single_observation_space = spaces.Box(np.tile(o.low, A), np.tile(o.high, A),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2 * A,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    @property
    def observation_layout(self):
        """Named slices of one agent's block of a sub-environment's observation (as the
        single env's ``observation_layout``)."""
        return self.core.observation_layout

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        B = self.num_envs
        seed = checks.validate_seeds(seed)
        if isinstance(seed, int | np.integer):
            super().reset(seed=int(seed))
            seeds = [int(seed) + k for k in range(B)]
        elif seed is None:
            seeds = [None] * B
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ValueError(f"seed must be an int, None or {B} seeds, got {len(seeds)}")
        mask = None if options is None else options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (B,):
                raise ValueError(f"options['reset_mask'] must be ({B},) bool, got {mask.shape}")
            idx = np.flatnonzero(mask)
            obs, n_clipped = self.core.reset([seeds[i] for i in idx], idx)
            self._obs = self._obs.copy()
            self._obs[idx] = obs.reshape(idx.size, -1)
            self._autoreset[idx] = False
        else:
            idx = np.arange(B)
            obs, n_clipped = self.core.reset(seeds)
            self._obs = obs.reshape(B, -1)
            self._autoreset[:] = False
        return self._obs.copy(), _reset_info(self.core, idx, n_clipped)

    def step(self, actions):
        B = self.num_envs
        a = np.asarray(actions)
        if a.dtype.kind in "bc":
            checks.check_action_dtypes([", ".join(self.agent_names) + " (every env)"], [a])
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        obs, rew, term, trunc, ainfo = self.core.step(a.reshape(B, self.core.n_agents, 2))
        obs = obs.reshape(B, -1)
        # The single env's reward is np.mean over a contiguous (A,) array (pairwise sums); a
        # (B, A) array in another memory order (a fancy index on the agent axis gives Fortran
        # order) is reduced sequentially instead (1e-17 apart). C order makes them equal bit
        # for bit, whatever layout the core's arrays have.
        reward = np.ascontiguousarray(rew).mean(axis=1)
        terminated = term.any(axis=1)
        truncated = trunc & ~terminated
        info = _env_info(ainfo)
        self._collided = ainfo["collision"]
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            idx = np.flatnonzero(self._autoreset)
            if idx.size:
                r_obs, _ = self.core.reset(None, idx)
                obs[idx] = r_obs.reshape(idx.size, -1)
                reward[idx] = 0.0
                terminated[idx] = False
                truncated[idx] = False
            self._autoreset = terminated | truncated
        else:  # SAME_STEP
            done = terminated | truncated
            idx = np.flatnonzero(done)
            if idx.size:
                info["final_obs"] = np.where(done[:, None], obs, 0.0).astype(np.float32)
                info["_final_obs"] = done
                info["final_info"] = {k: v.copy() if isinstance(v, np.ndarray) else v
                                      for k, v in info.items() if not k.startswith("final")}
                info["_final_info"] = done
                r_obs, _ = self.core.reset(None, idx)
                obs[idx] = r_obs.reshape(idx.size, -1)
        self._obs = obs
        return obs.copy(), reward, terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """With ``render_mode="rgb_array"``: one uint8 H x W x 3 frame per environment (as
        Gymnasium's vector envs), drawn as the single env draws (without trails)."""
        if self.render_mode is None:
            return None
        if self.core.world is None:
            raise RuntimeError("call reset() before render()")
        from carformation_env.render import Renderer, world_frame

        if self._renderer is None:
            self._renderer = Renderer()
        core = self.core
        frames = []
        for b in range(self.num_envs):
            collided = None
            if self._collided is not None:
                collided = np.zeros(core.n_robots, dtype=bool)
                collided[core.rows] = self._collided[b]
            frames.append(self._renderer.render_rgb(world_frame(
                core.world, core.ctl.slot, core.scenario.vehicle, core.mode_names, env=b,
                collided=collided)))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _reset_info(core: BatchedCore, idx: np.ndarray, n_clipped: np.ndarray) -> dict[str, Any]:
    """The infos of ``reset()``: for each environment, its formation mode (index into
    ``mode_names``) and clipped-entry count, per environment ``(B,)`` and per agent
    ``(B, A)`` under ``agents``, with Gymnasium's masks ``_key`` of the environments reset."""
    B, A = core.num_envs, core.n_agents
    mask = np.zeros(B, dtype=bool)
    mask[idx] = True
    clipped = np.zeros(B, dtype=np.int64)
    clipped[idx] = n_clipped
    mode = np.where(mask, core.world.mode, 0)
    per_agent = {"formation_mode": np.repeat(mode[:, None], A, axis=1),
                 "obs_clipped": np.repeat(clipped[:, None], A, axis=1)}
    return {"formation_mode": mode, "obs_clipped": clipped, "agents": per_agent,
            "_formation_mode": mask, "_obs_clipped": mask.copy(), "_agents": mask.copy()}


def _env_info(ainfo: dict) -> dict[str, Any]:
    return {
        "formation_error": np.ascontiguousarray(ainfo["formation_error"]).mean(axis=1),
        "collisions": ainfo["collision"].sum(axis=1),
        "saturated": ainfo["saturated"].sum(axis=1),
        "formation_mode": ainfo["formation_mode"][:, 0].copy(),
        "time": ainfo["time"][:, 0].copy(),
        "agents": ainfo,
    }


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> CarFormationVectorEnv:
    """The ``vector_entry_point`` of ``CarFormation-v0``."""
    return CarFormationVectorEnv(num_envs, **kwargs)
