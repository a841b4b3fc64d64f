"""A parameter-sharing stable-baselines3 ``VecEnv`` over the PettingZoo ParallelEnv.

Every agent (robot) of every one of ``n_envs`` environments is one sub-environment *slot*: slot
``k * A + j`` is agent ``j`` (in ``possible_agents`` order) of environment ``k``, with ``A`` agents
per environment, so ``num_envs = n_envs * A``. One policy sees each slot's observation and
chooses each slot's action (parameter sharing). A VecEnv step calls ``env.step`` once per
environment with the actions of all its agents (vectorized over agents inside an env).

Semantics (``docs/training.md`` has the long form):

* **Seeding.** ``seed(s)`` (what ``PPO(seed=s)`` calls) makes the *next* ``reset()`` seed
  environment ``k`` with ``s + k`` (not ``s + slot``); later automatic resets pass ``seed=None``,
  so each environment continues its own generator and a seeded run is reproducible.
  ``seed()`` returns the per-slot seeds (the env seed repeated for each of its agents).
* **Episode end.** An environment's episode ends for all its slots at once, when

  - it truncates (the step limit, ``max_episode_steps``): every slot is ``done`` with
    ``info["TimeLimit.truncated"] = True``;
  - any agent terminates (only with ``terminate_on_collision=True``): the terminated agents are
    ``done`` with ``TimeLimit.truncated = False`` (a true terminal state, not bootstrapped); the
    agents still alive are ``done`` too, with ``TimeLimit.truncated = True`` (their episode was cut
    short, not finished, so SB3 bootstraps their value). Ending the whole environment keeps the
    slot layout fixed: an agent removed mid-episode would otherwise leave a hole in the batch.

  On ``done`` the slot's info holds ``terminal_observation`` (the last observation of the ended
  episode) and ``episode = {"r": return, "l": length, "t": seconds since the VecEnv was made}``
  (what SB3's ``Monitor`` writes; ``r`` is the sum of that slot's rewards), and the returned
  observation is the first one of the environment's next episode (automatic reset).
* **Staggered resets** (``stagger=True``; the trainer's ``stagger_resets``, on by default).
  All environments reset together and the episodes have one length, so without it every
  rollout of ``n_steps`` covers the same window of every episode (with 1400-step episodes and
  ``n_steps`` 256 the same 13 s). With it, environment k's first episode is cut (as a time-limit
  truncation: ``TimeLimit.truncated = True``, bootstrapped) after L_k steps, L_k uniform in [1,
  episode_steps] from a generator of its own (:func:`first_episode_lengths`), so later episodes
  are spread over every phase. The environments' own generators, and so their episodes, are
  unchanged.
* **Statistics.** Because of ``episode``, SB3 logs ``rollout/ep_rew_mean`` without a monitor and
  ``VecNormalize`` (which passes infos through) reports raw returns; ``env_is_wrapped(Monitor)``
  is True for that reason (False with ``monitor=False``). Wrapping in ``VecMonitor`` also works
  (it recomputes the same numbers, after a harmless warning).

The trainer builds its VecEnv with :func:`make_vec_env`, whose ``backend`` names an entry of
:data:`BACKENDS`: a later batched simulator (issue 6) registers its VecEnv there and the trainer,
evaluation and tests need no other change. A backend takes ``(n_envs, env_kwargs, seed,
render_mode, monitor)`` and returns an SB3 VecEnv with the slot layout above and an
``agents_per_env`` attribute.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

import carformation_env
from carformation_env.envs.vector import BatchedCore

__all__ = ["ParallelVecEnv", "BatchedVecEnv", "ConcatVecEnv", "make_vec_env", "BACKENDS",
           "register_backend", "first_episode_lengths", "end_of_episode", "writes_monitor"]


def end_of_episode(info: dict[str, Any], terminated: bool, last_obs: np.ndarray,
                   ep_return, ep_length, now: float, monitor: bool) -> dict[str, Any]:
    """A done slot's ``info`` (updated in place and returned): ``TimeLimit.truncated`` (not
    terminated: the episode was cut short, by the time limit or another agent of its
    environment terminating, so SB3 bootstraps), ``terminal_observation`` (a copy of
    ``last_obs``) and, with ``monitor``, SB3 ``Monitor``'s ``episode`` = {r, l, t}. Shared by
    :class:`ParallelVecEnv` and :class:`BatchedVecEnv`."""
    info["TimeLimit.truncated"] = not terminated
    info["terminal_observation"] = last_obs.copy()
    if monitor:
        info["episode"] = {"r": float(ep_return), "l": int(ep_length), "t": now}
    return info


def writes_monitor(monitor: bool, wrapper_class: type) -> bool:
    """``env_is_wrapped``'s answer for one slot: True for SB3's ``Monitor`` (or a subclass)
    when the adapter writes its statistics (``monitor``)."""
    return monitor and issubclass(wrapper_class, Monitor)


def _slot_indices(indices: VecEnvIndices, num_envs: int) -> Iterable[int]:
    """The slots SB3's ``indices`` argument names: all (None), one (an int) or a sequence."""
    if indices is None:
        return range(num_envs)
    if isinstance(indices, (int, np.integer)):
        return [int(indices)]
    return [int(i) for i in indices]


class ParallelVecEnv(VecEnv):
    """Parameter-sharing VecEnv: one slot per agent per environment (see the module docstring).

    Args:
        env_fns: one zero-argument callable per environment, each returning a PettingZoo
            ParallelEnv; all must have the same agents and spaces.
        monitor: write SB3 ``Monitor`` episode statistics (``info["episode"]``) on done.
    """

    def __init__(self, env_fns: Sequence[Callable[[], Any]], *, monitor: bool = True,
                 stagger: bool = False):
        if len(env_fns) < 1:
            raise ValueError("ParallelVecEnv needs at least one environment")
        self.envs = [fn() for fn in env_fns]
        first = self.envs[0]
        self.agents: list[str] = list(first.possible_agents)
        if not self.agents:
            raise ValueError("the environment has no agents")
        for e in self.envs[1:]:
            if list(e.possible_agents) != self.agents:
                raise ValueError(
                    f"all environments must have the same agents; got {list(e.possible_agents)} "
                    f"and {self.agents}"
                )
        obs_space = first.observation_space(self.agents[0])
        act_space = first.action_space(self.agents[0])
        for e in self.envs:
            for a in self.agents:
                if e.observation_space(a) != obs_space or e.action_space(a) != act_space:
                    raise ValueError(
                        f"parameter sharing needs one observation and action space for all "
                        f"agents; agent {a!r} differs"
                    )
        if not isinstance(obs_space, spaces.Box) or not isinstance(act_space, spaces.Box):
            raise TypeError("ParallelVecEnv supports Box observation and action spaces")
        self.n_envs = len(self.envs)
        self.agents_per_env = len(self.agents)
        self.monitor = bool(monitor)
        self.render_mode = getattr(first, "render_mode", None)
        super().__init__(self.n_envs * self.agents_per_env, obs_space, act_space)
        self._env_seeds: list[int | None] = [None] * self.n_envs
        self._actions: np.ndarray | None = None
        self._obs = np.zeros((self.num_envs, *obs_space.shape), dtype=obs_space.dtype)
        self._ep_return = np.zeros(self.num_envs, dtype=np.float64)
        self._ep_length = np.zeros(self.num_envs, dtype=np.int64)
        self._t_start = time.time()
        self.stagger = bool(stagger)
        self._first_len = np.zeros(self.n_envs, dtype=np.int64)

    # ---------------------------------------------------------------- layout
    def slot(self, env_index: int, agent: str) -> int:
        """The slot of ``agent`` in environment ``env_index``."""
        return env_index * self.agents_per_env + self.agents.index(agent)

    def _slots(self, k: int) -> slice:
        a = self.agents_per_env
        return slice(k * a, (k + 1) * a)

    def _env_indices(self, indices: VecEnvIndices) -> list[int]:
        """Environments owning the slots ``indices``, in order, without repeats."""
        slots = self._get_indices(indices)
        out: list[int] = []
        for s in slots:
            k = int(s) // self.agents_per_env
            if k not in out:
                out.append(k)
        return out

    # ---------------------------------------------------------------- seeding / reset
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed environment k with ``seed + k`` at the next ``reset()``; per-slot seeds."""
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**31 - 1))
        self._env_seeds = [int(seed) + k for k in range(self.n_envs)]
        self._seeds = [self._env_seeds[s // self.agents_per_env] for s in range(self.num_envs)]
        return list(self._seeds)

    def _reset_env(self, k: int, seed: int | None) -> list[dict]:
        options = self._options[k * self.agents_per_env] or None
        obs, infos = self.envs[k].reset(seed=seed, options=options)
        missing = [a for a in self.agents if a not in obs]
        if missing:
            raise RuntimeError(f"env {k} reset without observations for {missing}")
        sl = self._slots(k)
        self._obs[sl] = np.stack([obs[a] for a in self.agents])
        self._ep_return[sl] = 0.0
        self._ep_length[sl] = 0
        return [dict(infos.get(a, {})) for a in self.agents]

    def reset(self) -> np.ndarray:
        for k in range(self.n_envs):
            infos = self._reset_env(k, self._env_seeds[k])
            self.reset_infos[self._slots(k)] = infos
        if self.stagger:
            self._first_len = first_episode_lengths(self._env_seeds,
                                                    self.envs[0].config.episode_steps)
        self._env_seeds = [None] * self.n_envs
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    # ---------------------------------------------------------------- step
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        actions = self._actions.reshape(self.num_envs, *self.action_space.shape)
        self._actions = None
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for k, env in enumerate(self.envs):
            sl = self._slots(k)
            base = sl.start
            act = {a: actions[base + j] for j, a in enumerate(self.agents)}
            obs, rew, term, trunc, info = env.step(act)
            ended = False
            terminated = np.zeros(self.agents_per_env, dtype=bool)
            truncated = np.zeros(self.agents_per_env, dtype=bool)
            for j, a in enumerate(self.agents):
                s = base + j
                self._obs[s] = obs[a]
                r = float(rew[a])
                rewards[s] = r
                self._ep_return[s] += r
                self._ep_length[s] += 1
                terminated[j] = bool(term[a])
                truncated[j] = bool(trunc[a])
                infos[s] = dict(info.get(a, {}))
            cut = 0 < self._first_len[k] <= self._ep_length[base]
            if terminated.any() or truncated.any() or not env.agents or cut:
                ended = True
                self._first_len[k] = 0
            if ended:
                now = round(time.time() - self._t_start, 6)
                for j in range(self.agents_per_env):
                    s = base + j
                    dones[s] = True
                    end_of_episode(infos[s], bool(terminated[j]), self._obs[s],
                                   self._ep_return[s], self._ep_length[s], now, self.monitor)
                reset_infos = self._reset_env(k, None)
                self.reset_infos[sl] = reset_infos
        return self._obs.copy(), rewards, dones, infos

    # ---------------------------------------------------------------- attributes / methods
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """``getattr`` on the environment of each slot in ``indices`` (one entry per slot)."""
        return [getattr(self.envs[int(s) // self.agents_per_env], attr_name)
                for s in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """``setattr`` on each environment owning a slot in ``indices`` (once per env)."""
        for k in self._env_indices(indices):
            setattr(self.envs[k], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call the method once per environment owning a slot in ``indices``; the result of
        that call is repeated for each of the environment's slots asked for."""
        slots = list(self._get_indices(indices))
        results: dict[int, Any] = {}
        for k in self._env_indices(slots):
            results[k] = getattr(self.envs[k], method_name)(*method_args, **method_kwargs)
        return [results[int(s) // self.agents_per_env] for s in slots]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """True for SB3's ``Monitor`` when the adapter writes its statistics; else False (the
        environments are PettingZoo envs, never Gymnasium wrappers)."""
        wrapped = writes_monitor(self.monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]

    def get_images(self) -> list[np.ndarray | None]:
        return [e.render() for e in self.envs]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The ``rgb_array`` frame of environment 0 (envs must be made with that render_mode)."""
        if mode not in (None, "rgb_array") or self.render_mode != "rgb_array":
            return super().render(mode)
        return self.envs[0].render()

    def close(self) -> None:
        for e in self.envs:
            e.close()

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        return _slot_indices(indices, self.num_envs)


class ConcatVecEnv(VecEnv):
    """Slots of several VecEnvs side by side: ``venvs[0]``'s slots first, then ``venvs[1]``'s...

    Used by :func:`make_vec_env` for training on several env variants at once (the trainer's
    ``env_variants``: e.g. lags 0.1-0.3 s, mass mismatch, sensor noise), each one a VecEnv of
    any backend. All must have the same observation and action spaces and ``agents_per_env``.
    ``seed(s)`` seeds the environments of ``venvs[v]`` with ``s + o_v + k`` (``o_v`` the number
    of environments before it), so every environment of the whole gets its own seed.
    """

    def __init__(self, venvs: Sequence[VecEnv]):
        if len(venvs) < 1:
            raise ValueError("ConcatVecEnv needs at least one VecEnv")
        self.venvs = list(venvs)
        first = self.venvs[0]
        self.agents_per_env = int(getattr(first, "agents_per_env", 1))
        for v in self.venvs[1:]:
            if (v.observation_space != first.observation_space
                    or v.action_space != first.action_space):
                raise ValueError("all VecEnvs must have the same observation and action spaces "
                                 f"(got {v.observation_space} and {first.observation_space})")
            if int(getattr(v, "agents_per_env", 1)) != self.agents_per_env:
                raise ValueError("all VecEnvs must have the same agents_per_env")
        self._bounds = np.cumsum([0] + [v.num_envs for v in self.venvs])
        self.render_mode = getattr(first, "render_mode", None)
        super().__init__(int(self._bounds[-1]), first.observation_space, first.action_space)

    def _split(self, indices: VecEnvIndices) -> list[tuple[int, list[int], list[int]]]:
        """``(venv, local slots, positions in the request)`` for the slots ``indices``."""
        slots = [int(s) for s in self._get_indices(indices)]
        out: dict[int, tuple[list[int], list[int]]] = {}
        for pos, s in enumerate(slots):
            if not 0 <= s < self.num_envs:
                raise IndexError(f"slot {s} out of range [0, {self.num_envs})")
            v = int(np.searchsorted(self._bounds, s, side="right")) - 1
            loc, where = out.setdefault(v, ([], []))
            loc.append(s - int(self._bounds[v]))
            where.append(pos)
        return [(v, loc, where) for v, (loc, where) in sorted(out.items())]

    def _gather(self, indices: VecEnvIndices, call: Callable[[VecEnv, list[int]], list[Any]]):
        n = len(list(self._get_indices(indices)))
        result: list[Any] = [None] * n
        for v, loc, where in self._split(indices):
            for w, r in zip(where, call(self.venvs[v], loc), strict=True):
                result[w] = r
        return result

    def seed(self, seed: int | None = None) -> list[int | None]:
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**31 - 1))
        out: list[int | None] = []
        offset = 0
        for v in self.venvs:
            out += v.seed(int(seed) + offset)
            offset += v.num_envs // self.agents_per_env
        return out

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        if isinstance(options, list):
            for k, v in enumerate(self.venvs):
                v.set_options(options[self._bounds[k]:self._bounds[k + 1]])
        else:
            for v in self.venvs:
                v.set_options(options)

    def reset(self) -> np.ndarray:
        obs = [v.reset() for v in self.venvs]
        self.reset_infos = [i for v in self.venvs for i in v.reset_infos]
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        for k, v in enumerate(self.venvs):
            v.step_async(actions[self._bounds[k]:self._bounds[k + 1]])

    def step_wait(self):
        res = [v.step_wait() for v in self.venvs]
        self.reset_infos = [i for v in self.venvs for i in v.reset_infos]
        return (np.concatenate([r[0] for r in res]), np.concatenate([r[1] for r in res]),
                np.concatenate([r[2] for r in res]), [i for r in res for i in r[3]])

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._gather(indices, lambda v, loc: v.get_attr(attr_name, loc))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for v, loc, _ in self._split(indices):
            self.venvs[v].set_attr(attr_name, value, loc)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        return self._gather(indices, lambda v, loc: v.env_method(
            method_name, *method_args, indices=loc, **method_kwargs))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return self._gather(indices, lambda v, loc: v.env_is_wrapped(wrapper_class, loc))

    def get_images(self) -> list[np.ndarray | None]:
        return [img for v in self.venvs for img in v.get_images()]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return self.venvs[0].render(mode)

    def close(self) -> None:
        for v in self.venvs:
            v.close()

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        return _slot_indices(indices, self.num_envs)


class BatchedVecEnv(VecEnv):
    """Parameter-sharing VecEnv on :class:`~carformation_env.envs.vector.BatchedCore`: every
    environment and robot in one array step, with the slots, seeding, episode ends, infos and
    ``stagger`` of :class:`ParallelVecEnv` (tested step for step equal to it). Per-slot infos
    are empty dicts except on done slots, which carry the agent's full info; ``full_info=True``
    gives every slot its full info each step (a Python loop over slots; off by default);
    ``last_infos`` always holds the per-agent arrays ``(B, A[, 2])`` of the last step. No
    rendering.

    Args:
        n_envs: environments B; ``num_envs = B * A`` slots.
        env_kwargs: keyword arguments of :func:`carformation_env.parallel_env`.
        monitor: write Monitor-style ``info["episode"]`` on done.
        full_info: every slot's info dict holds its agent's full info every step.
        stagger: cut each environment's first episode after a random number of steps (see
            the module docstring).
    """

    def __init__(self, n_envs: int, env_kwargs: dict | None = None, *,
                 monitor: bool = True, full_info: bool = False, stagger: bool = False):
        self.core = BatchedCore(n_envs, **dict(env_kwargs or {}))
        self.stagger = bool(stagger)
        self._first_len = np.zeros(self.core.num_envs, dtype=np.int64)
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
        if self.stagger:
            self._first_len = first_episode_lengths(self._env_seeds, self.core.config.episode_steps)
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
        cut = (self._first_len > 0) & (self._ep_length >= self._first_len)
        done_env = trunc | term.any(axis=1) | cut
        self._first_len[done_env] = 0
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
                    infos[s] = end_of_episode(infos[s] or self.core.agent_info(ainfo, b, j),
                                              bool(term[b, j]), obs[b, j],
                                              self._ep_return[b, j], self._ep_length[b], now,
                                              self.monitor)
            r_obs, _ = self.core.reset(None, ended)
            obs = obs.copy()
            obs[ended] = r_obs
            self._ep_return[ended] = 0.0
            self._ep_length[ended] = 0
        dones = np.repeat(done_env, A)
        return (obs.reshape(n, -1), rew.reshape(n).astype(np.float32), dones, infos)

    # -------------------------------------------------------------- attributes / methods
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """``getattr`` on the (shared) ``BatchedCore``, once per slot asked for."""
        value = getattr(self.core, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set an attribute on the ``BatchedCore`` (shared by every environment)."""
        setattr(self.core, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        """Call a method of the ``BatchedCore`` once; its result for each slot."""
        result = getattr(self.core, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices=None) -> list[bool]:
        """True for SB3's ``Monitor`` when episode statistics are written (as the
        adapter)."""
        wrapped = writes_monitor(self.monitor, wrapper_class)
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


def first_episode_lengths(seeds: Sequence[int | None], episode_steps: int) -> np.ndarray:
    """Each environment's first-episode length for ``stagger``: uniform in [1, episode_steps],
    environment k's drawn from ``np.random.default_rng([seeds[k], 0x57A6])`` (fresh entropy for
    a None seed), a generator of its own, so the environment's trajectories do not change."""
    out = np.empty(len(seeds), dtype=np.int64)
    for k, s in enumerate(seeds):
        rng = np.random.default_rng(None if s is None else [int(s), 0x57A6])
        out[k] = rng.integers(1, episode_steps + 1)
    return out


def _python_backend(n_envs: int, env_kwargs: dict[str, Any], seed: int | None,
                    render_mode: str | None, monitor: bool, stagger: bool = False
                    ) -> ParallelVecEnv:
    kwargs = dict(env_kwargs)

    def make() -> Any:
        return carformation_env.parallel_env(render_mode=render_mode, **kwargs)

    venv = ParallelVecEnv([make] * n_envs, monitor=monitor, stagger=stagger)
    if seed is not None:
        venv.seed(seed)
    return venv


def _batched_backend(n_envs: int, env_kwargs: dict[str, Any], seed: int | None,
                     render_mode: str | None, monitor: bool, stagger: bool = False
                     ) -> BatchedVecEnv:
    if render_mode is not None:
        raise ValueError("the batched VecEnv does not render; use backend='python' to render")
    venv = BatchedVecEnv(n_envs, env_kwargs, monitor=monitor, stagger=stagger)
    if seed is not None:
        venv.seed(seed)
    return venv


BACKENDS: dict[str, Callable[..., VecEnv]] = {"python": _python_backend,
                                             "batched": _batched_backend}
"""VecEnv factories by name. ``"python"``: :class:`ParallelVecEnv` over ``n_envs`` ParallelEnvs
(renders); ``"batched"``: :class:`BatchedVecEnv`, all envs and
robots in one array step (same slots, infos and episode ends, tested step for step equal; no
rendering)."""


def register_backend(name: str, factory: Callable[..., VecEnv]) -> None:
    """Make ``factory(n_envs, env_kwargs, seed, render_mode, monitor, stagger=False)``
    available by ``name``."""
    BACKENDS[name] = factory


def make_vec_env(n_envs: int, env_kwargs: dict[str, Any] | None = None, *, seed: int | None = None,
                 backend: str = "python", render_mode: str | None = None,
                 monitor: bool = True, variants: Sequence[dict[str, Any]] | None = None,
                 stagger: bool = False) -> VecEnv:
    """The trainer's VecEnv: ``n_envs`` environments built with ``carformation_env.parallel_env(
    **env_kwargs)``, one slot per agent, seeded ``seed + k`` at the first reset.

    With ``variants`` (a list of env keyword overrides), ``n_envs`` environments of each variant
    ``{**env_kwargs, **variant}``, side by side in a :class:`ConcatVecEnv` (variant 0's slots
    first); environment ``k`` of the whole is seeded ``seed + k``. ``stagger``: see the module
    docstring."""
    if not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown VecEnv backend {backend!r}; known: {sorted(BACKENDS)}")
    base = dict(env_kwargs or {})
    if variants is None:
        return BACKENDS[backend](n_envs, base, seed, render_mode, monitor, stagger=stagger)
    variants = list(variants)
    if not variants or not all(isinstance(v, dict) for v in variants):
        raise ValueError(f"variants must be a non-empty list of mappings, got {variants!r}")
    venvs = [BACKENDS[backend](n_envs, {**base, **v}, None, render_mode, monitor,
                               stagger=stagger) for v in variants]
    venv = ConcatVecEnv(venvs)
    if seed is not None:
        venv.seed(seed)
    return venv
