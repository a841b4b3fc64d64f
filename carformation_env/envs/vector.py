"""# Batched environments: B CarFormation environments stepped in one call

| Class                  | What                                                              |
|------------------------|-------------------------------------------------------------------|
| `BatchedCore`          | B PettingZoo-equivalent environments on ``(B, A, ...)`` arrays    |
| `CarFormationVectorEnv`| Gymnasium 1.x ``VectorEnv`` of ``CarFormation-v0``:               |
|                        | ``gymnasium.make_vec("CarFormation-v0", num_envs=B,``             |
|                        | ``vectorization_mode="vector_entry_point")``                      |
| `CarFormationVecEnv`   | stable-baselines3 ``VecEnv`` for parameter sharing: one slot per  |
|                        | agent per environment (backend ``"batched"`` of                  |
|                        | ``training.vec_env.make_vec_env``)                                |

All three run the batch-general world (:mod:`carformation_env.world`,
:mod:`carformation_env.batched`): dynamics, actuators, controller, potential field, switching,
observations and rewards of all B environments in one call of the same functions the
PettingZoo ParallelEnv uses; no Python loop over environments or robots on the step path
(only the environments being reset are visited, each drawing from its own
``np.random.Generator``). Environment b equals a ``CarFormationParallelEnv`` with the same
config, seed and actions bit for bit: states, observations, rewards and infos
(``tests/test_batched.py``).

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
``agents``: the per-agent arrays ``(B, A[, 2])``.

## CarFormationVecEnv (stable-baselines3)

Slot ``k * A + j`` is agent j of environment k; ``num_envs = B * A``; the semantics are those of
``training.vec_env.ParallelVecEnv`` (seeding ``seed + k`` at the next reset, the episode of an
environment ends for all its slots when it truncates or any agent terminates, on done
``terminal_observation``, ``TimeLimit.truncated`` (False only for terminated agents) and the
Monitor-style ``episode = {"r", "l", "t"}``, automatic reset). Per-slot infos are empty dicts
except on done slots, which carry the agent's full info; ``full_info=True`` gives every slot its
full info each step (a Python loop over slots; off by default); ``last_infos`` always holds the
per-agent arrays ``(B, A[, 2])`` of the last step. The class is made on first use (the module's
``__getattr__``), so importing this module, as ``gymnasium.make_vec`` does, imports neither
stable-baselines3 nor torch.

## Version history

* v0: initial release.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from gymnasium import spaces

from carformation_env import batched, compiled, world
from carformation_env.envs.parallel import (
    CarFormationParallelEnv,
    actions_to_command,
    merge_saturation,
    observe_world,
    step_rewards,
)

__all__ = ["BatchedCore", "CarFormationVectorEnv", "CarFormationVecEnv", "sb3_backend",  # noqa: F822
           "INFO_KEYS"]  # CarFormationVecEnv: made on first use by the module's __getattr__

INFO_KEYS = ("formation_error", "nearest_robot_distance", "nearest_obstacle_clearance",
             "collision", "body_overlap", "too_close", "obstacle_collision", "base_command",
             "applied_command", "saturated", "lagged", "steering_limited", "action_clipped",
             "obs_clipped", "formation_mode", "time")
"""The per-agent info keys of the ParallelEnv, in its order."""


class BatchedCore:
    """B environments of one config on ``(B, A, ...)`` arrays (see the module docstring).

    Args:
        num_envs: B >= 1.
        config, **kwargs: as :func:`carformation_env.parallel_env` (an ``EnvConfig``, a mapping
            or a file, and/or keyword arguments; unknown keys raise ``ValueError``), including
            ``backend="numpy" | "compiled"`` (the world step's; see the ParallelEnv's manual).
    """

    def __init__(self, num_envs: int, config: Any = None, **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        t = CarFormationParallelEnv(config=config, **kwargs)
        self.template = t
        self.config = t.config
        self.scenario = t.scenario
        self.num_envs = int(num_envs)
        self.possible_agents = list(t.possible_agents)
        self.n_agents = len(self.possible_agents)
        # The agents' robot rows are always the contiguous range first..N-1: as a slice, every
        # per-agent output below is a view (no copy; C-ordered rows, unlike a fancy index).
        rows = t._agent_rows
        self.rows = slice(int(rows[0]), int(rows[-1]) + 1)
        assert np.array_equal(np.arange(t.n_robots)[self.rows], rows)
        self.mode_names = t._mode_names
        self.single_observation_space = t.observation_space(self.possible_agents[0])
        self.single_action_space = t.action_space(self.possible_agents[0])
        self._layout = t._layout
        self._limits = t._limits
        self._residual_scale = t._residual_scale
        self._u_min = t._u_min
        self._body_radius = t._body_radius
        self._episode_steps = self.config.episode_steps
        self.rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self.world: world.WorldState | None = None
        self.base: np.ndarray | None = None
        self.ctl: world.ControlInfo | None = None
        self.steps = np.zeros(self.num_envs, dtype=np.int64)
        self._pairs_ok = t._pairs_ok
        self.backend = t.backend
        self._prep = t._prep

    # ------------------------------------------------------------------ reset
    def reset(self, seeds=None, indices=None) -> tuple[np.ndarray, np.ndarray]:
        """Reset all environments, or those in ``indices``; ``seeds`` one per reset env (or None).

        Returns the reset environments' observations ``(len, A, D)`` and clipped counts.
        """
        if indices is None:
            idx = np.arange(self.num_envs)
        else:
            idx = np.asarray(indices, dtype=np.intp).reshape(-1)
            if self.world is None and idx.size != self.num_envs:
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
        sub = batched.stack([world.reset(self.scenario, self.rngs[b]) for b in idx.tolist()])
        base, ctl = world.scripted_command(sub, self.scenario,
                                           rng=[self.rngs[b] for b in idx.tolist()])
        obs, n_clipped = observe_world(self._layout, sub, ctl, base, self._limits, self.config,
                                       self._body_radius)
        if indices is None or self.world is None:
            order = np.argsort(idx)
            self.world = batched.take(sub, order) if not np.array_equal(
                order, np.arange(idx.size)) else sub
            self.base, self.ctl = base[order], _take_rows(ctl, order)
        else:
            self.world = batched.set_envs(self.world, idx, sub)
            self.base = self.base.copy()
            self.base[idx] = base
            self.ctl = _set_rows(self.ctl, idx, ctl)
        self.steps[idx] = 0
        return obs[:, self.rows], n_clipped

    # ------------------------------------------------------------------ step
    def step(self, actions):
        """One step of every environment; see the module docstring for the returns."""
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=np.float64)
        shape = (self.num_envs, self.n_agents, 2)
        if a.shape != shape:
            a = a.reshape(shape) if a.size == np.prod(shape) else a
            if a.shape != shape:
                raise ValueError(f"actions must have shape {shape}, got {np.shape(actions)}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (no NaN or inf)")
        clipped_a = np.maximum(a, -1.0)  # np.clip(a, -1, 1), as min(max(a, -1), 1)
        np.minimum(clipped_a, 1.0, out=clipped_a)
        changed = clipped_a != a
        action_clipped = changed[..., 0] | changed[..., 1]  # any over the two inputs
        cfg = self.config
        sc = self.scenario
        rows = self.rows
        base_cmd = self.base
        command, pre_sat = actions_to_command(base_cmd, self.world.robots, rows, clipped_a, cfg,
                                              self._limits, self._residual_scale,
                                              sc.assumed_vehicle, self._u_min)
        # world.step, then world.scripted_command at the new state (shared work done once),
        # by the backend of the template env (numpy or compiled).
        self.world, sinfo, self.base, self.ctl = compiled.step_world(
            self.world, command, sc, self._prep, self.ctl, rng=self.rngs)
        sinfo = merge_saturation(sinfo, pre_sat)
        self.steps += 1
        obs, n_clipped = observe_world(self._layout, self.world, self.ctl, self.base,
                                       self._limits, cfg, self._body_radius,
                                       self._pairs_ok(sinfo.neighbors))
        reward = step_rewards(cfg, sinfo, rows, clipped_a)[:, rows]
        truncated = self.steps >= self._episode_steps
        if cfg.terminate_on_collision:
            terminated = sinfo.collision[:, rows]
        else:
            terminated = np.zeros((self.num_envs, self.n_agents), dtype=bool)
        A = self.n_agents
        infos = {
            "formation_error": sinfo.formation_error[:, rows],
            "nearest_robot_distance": sinfo.nearest_robot_distance[:, rows],
            "nearest_obstacle_clearance": sinfo.nearest_obstacle_clearance[:, rows],
            "collision": sinfo.collision[:, rows],
            "body_overlap": sinfo.body_overlap[:, rows],
            "too_close": sinfo.too_close[:, rows],
            "obstacle_collision": sinfo.obstacle_collision[:, rows],
            "base_command": base_cmd[:, rows],
            "applied_command": sinfo.applied[:, rows],
            "saturated": sinfo.saturated[:, rows],
            "lagged": sinfo.lagged[:, rows],
            "steering_limited": sinfo.steering_limited[:, rows],
            "action_clipped": action_clipped,
            "obs_clipped": np.broadcast_to(n_clipped[:, None], (self.num_envs, A)),
            "formation_mode": np.broadcast_to(self.world.mode[:, None], (self.num_envs, A)),
            "time": np.broadcast_to(self.world.t[:, None], (self.num_envs, A)),
        }
        return obs[:, rows], reward, terminated, truncated, infos

    def agent_info(self, infos: dict, b: int, j: int) -> dict[str, Any]:
        """The ParallelEnv-style info dict of agent ``j`` of environment ``b``."""
        out: dict[str, Any] = {}
        for k in INFO_KEYS:
            v = infos[k][b, j]
            if k in ("base_command", "applied_command"):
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


def _take_rows(nt, idx):
    return type(nt)(*(np.asarray(v)[idx] for v in nt))


def _set_rows(nt, idx, sub):
    out = []
    for v, s in zip(nt, sub, strict=True):
        a = np.array(v, copy=True)
        a[idx] = s
        out.append(a)
    return type(nt)(*out)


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

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, autoreset_mode: Any = None,
                 render_mode: str | None = None, config: Any = None, **kwargs: Any):
        if render_mode is not None:
            raise ValueError("CarFormationVectorEnv does not render; use the single env")
        self.core = BatchedCore(num_envs, config=config, **kwargs)
        self.num_envs = self.core.num_envs
        mode = AutoresetMode.NEXT_STEP if autoreset_mode is None else AutoresetMode(
            autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {mode}")
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.render_mode = None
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

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        B = self.num_envs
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
            obs, _ = self.core.reset([seeds[i] for i in idx], idx)
            self._obs = self._obs.copy()
            self._obs[idx] = obs.reshape(idx.size, -1)
            self._autoreset[idx] = False
        else:
            obs, _ = self.core.reset(seeds)
            self._obs = obs.reshape(B, -1)
            self._autoreset[:] = False
        return self._obs.copy(), {}

    def step(self, actions):
        B = self.num_envs
        a = np.asarray(actions)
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


def _env_info(ainfo: dict) -> dict[str, Any]:
    return {
        "formation_error": np.ascontiguousarray(ainfo["formation_error"]).mean(axis=1),
        "collisions": ainfo["collision"].sum(axis=1),
        "saturated": ainfo["saturated"].sum(axis=1),
        "formation_mode": ainfo["formation_mode"][:, 0].copy(),
        "time": ainfo["time"][:, 0].copy(),
        "agents": ainfo,
    }


# ---------------------------------------------------------------------- SB3 VecEnv
# Defined on first use (module ``__getattr__``), so that importing this module, e.g. by
# ``gymnasium.make_vec``, does not import stable-baselines3 and torch (about 2 s).
_SB3_CLASS: type | None = None


def _sb3_vec_env_class() -> type:
    """The class :class:`CarFormationVecEnv` (a subclass of SB3's ``VecEnv``), made once."""
    global _SB3_CLASS
    if _SB3_CLASS is not None:
        return _SB3_CLASS
    try:
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _SB3VecEnv
    except ImportError:  # pragma: no cover - SB3 is an optional dependency
        raise ImportError('the SB3 VecEnv needs stable-baselines3: pip install '
                          '"carformation-env[training]" (torch==2.13.0 first, see README)'
                          ) from None

    class CarFormationVecEnv(_SB3VecEnv):
            """Parameter-sharing SB3 VecEnv on :class:`BatchedCore` (see the module docstring).

            Args:
                n_envs: environments B; ``num_envs = B * A`` slots.
                env_kwargs: keyword arguments of :func:`carformation_env.parallel_env`.
                monitor: write Monitor-style ``info["episode"]`` on done.
                full_info: every slot's info dict holds its agent's full info every step.
            """

            def __init__(self, n_envs: int, env_kwargs: dict | None = None, *,
                         monitor: bool = True, full_info: bool = False):
                self.core = BatchedCore(n_envs, **dict(env_kwargs or {}))
                self.n_envs = self.core.num_envs
                self.agents = list(self.core.possible_agents)
                self.agents_per_env = self.core.n_agents
                self.monitor = bool(monitor)
                self.full_info = bool(full_info)
                self.render_mode = None
                super().__init__(self.n_envs * self.agents_per_env,
                                 self.core.single_observation_space,
                                 self.core.single_action_space)
                self._env_seeds: list[int | None] = [None] * self.n_envs
                self._actions: np.ndarray | None = None
                self._ep_return = np.zeros((self.n_envs, self.agents_per_env))
                self._ep_length = np.zeros(self.n_envs, dtype=np.int64)
                self._t_start = time.time()
                self.last_infos: dict | None = None

            def slot(self, env_index: int, agent: str) -> int:
                """The slot of ``agent`` in environment ``env_index``."""
                return env_index * self.agents_per_env + self.agents.index(agent)

            def seed(self, seed: int | None = None) -> list[int | None]:
                """Seed environment k with ``seed + k`` at the next ``reset()``; per-slot seeds."""
                if seed is None:
                    seed = int(np.random.default_rng().integers(0, 2**31 - 1))
                self._env_seeds = [int(seed) + k for k in range(self.n_envs)]
                self._seeds = list(np.repeat(self._env_seeds, self.agents_per_env).tolist())
                return list(self._seeds)

            def reset(self) -> np.ndarray:
                obs, n_clipped = self.core.reset(self._env_seeds)
                self._env_seeds = [None] * self.n_envs
                self._ep_return[:] = 0.0
                self._ep_length[:] = 0
                self._reset_seeds()
                self._reset_options()
                self.reset_infos = [{} for _ in range(self.num_envs)]
                return obs.reshape(self.num_envs, -1)

            def step_async(self, actions: np.ndarray) -> None:
                self._actions = np.asarray(actions)

            def step_wait(self):
                if self._actions is None:
                    raise RuntimeError("step_async() must be called before step_wait()")
                A = self.agents_per_env
                actions = self._actions.reshape(self.n_envs, A, 2)
                self._actions = None
                obs, rew, term, trunc, ainfo = self.core.step(actions)
                self.last_infos = ainfo
                self._ep_return += rew
                self._ep_length += 1
                done_env = trunc | term.any(axis=1)
                n = self.num_envs
                infos: list[dict[str, Any]] = [{} for _ in range(n)]
                ended = np.flatnonzero(done_env)
                if self.full_info:
                    for s in range(n):
                        infos[s] = self.core.agent_info(ainfo, s // A, s % A)
                if ended.size:
                    now = round(time.time() - self._t_start, 6)
                    for b in ended.tolist():
                        for j in range(A):
                            s = b * A + j
                            info = infos[s] or self.core.agent_info(ainfo, b, j)
                            info["TimeLimit.truncated"] = not bool(term[b, j])
                            info["terminal_observation"] = obs[b, j].copy()
                            if self.monitor:
                                info["episode"] = {"r": float(self._ep_return[b, j]),
                                                   "l": int(self._ep_length[b]), "t": now}
                            infos[s] = info
                    r_obs, _ = self.core.reset(None, ended)
                    obs = obs.copy()
                    obs[ended] = r_obs
                    self._ep_return[ended] = 0.0
                    self._ep_length[ended] = 0
                dones = np.repeat(done_env, A)
                return (obs.reshape(n, -1), rew.reshape(n).astype(np.float32), dones, infos)

            # -------------------------------------------------------------- attributes / methods
            def get_attr(self, attr_name: str, indices=None) -> list[Any]:
                """``getattr`` on the (shared) template ParallelEnv, once per slot asked for."""
                value = getattr(self.core.template, attr_name)
                return [value for _ in self._get_indices(indices)]

            def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
                """Set an attribute on the template ParallelEnv (shared by every environment)."""
                setattr(self.core.template, attr_name, value)

            def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
                """Call a method of the template ParallelEnv once; its result for each slot."""
                result = getattr(self.core.template, method_name)(*method_args, **method_kwargs)
                return [result for _ in self._get_indices(indices)]

            def env_is_wrapped(self, wrapper_class: type, indices=None) -> list[bool]:
                """True for SB3's ``Monitor`` when episode statistics are written (as the
                adapter)."""
                from stable_baselines3.common.monitor import Monitor

                wrapped = self.monitor and issubclass(wrapper_class, Monitor)
                return [wrapped for _ in self._get_indices(indices)]

            def get_images(self) -> list[np.ndarray | None]:
                return [None for _ in range(self.n_envs)]

            def close(self) -> None:
                pass

            def _get_indices(self, indices):
                if indices is None:
                    return range(self.num_envs)
                if isinstance(indices, int | np.integer):
                    return [int(indices)]
                return [int(i) for i in indices]


    CarFormationVecEnv.__qualname__ = "CarFormationVecEnv"  # pickles as vector.CarFormationVecEnv
    _SB3_CLASS = CarFormationVecEnv
    return CarFormationVecEnv


def __getattr__(name: str) -> Any:
    if name == "CarFormationVecEnv":
        return _sb3_vec_env_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def sb3_backend(n_envs: int, env_kwargs: dict[str, Any], seed: int | None,
                render_mode: str | None, monitor: bool):
    """A ``training.vec_env`` backend factory: ``register_backend("batched", sb3_backend)``."""
    if render_mode is not None:
        raise ValueError("the batched VecEnv does not render; use backend='python' to render")
    venv = _sb3_vec_env_class()(n_envs, env_kwargs, monitor=monitor)
    if seed is not None:
        venv.seed(seed)
    return venv


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> CarFormationVectorEnv:
    """The ``vector_entry_point`` of ``CarFormation-v0``."""
    return CarFormationVectorEnv(num_envs, **kwargs)
