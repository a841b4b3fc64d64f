"""# CarFormation-v0: the formation as a single-agent Gymnasium environment

| Import            | `gymnasium.make("CarFormation-v0", **config)` after                     |
|                   | `import carformation_env`, or `"carformation_env:CarFormation-v0"`      |
|-------------------|-------------------------------------------------------------------------|
| Action space      | `Box(-1, 1, (2 * n_agents,), float32)`: the agents' actions in order    |
|                   | robot_1, robot_2, ... (robot_0 first if `leader_is_agent`)              |
| Observation space | `Box(low, high, (D * n_agents,), float32)`: the agents' observations    |
| Time limit        | the env's own: `max_episode_steps`, else the scenario's duration / dt   |
|                   | (paper run: 1400 steps, 70 s at dt = 0.05 s); no TimeLimit on the spec  |

One policy controls every follower jointly. Dynamics, action modes, observations, rewards and
arguments are those of the PettingZoo environment (``carformation_env.envs.parallel``, whose
docstring is the full manual); this view adds only:

* **reward**: the mean of the agents' rewards (so its scale does not grow with N);
* **terminated**: True when any agent terminates (only with `terminate_on_collision=True`);
* **truncated**: True at the step limit;
* **info**: `{"agents": {name: per-agent info}, "formation_error": mean [m],
  "collisions": number of agents in collision, "saturated": number of saturated agents,
  "formation_mode": str, "time": s}` from `step()`; `reset()` gives `{"agents": {name: reset
  info}}` only.

`render_mode` is `"rgb_array"` or `"human"` as in the PettingZoo env; `RecordVideo` works.
`observation_layout` (``env.unwrapped.observation_layout`` through ``gym.make``'s wrappers) names
the slices of one agent's block; `step()` before `reset()` raises "call reset() first".

## Version history

* v0: initial release. The registered spec carried `max_episode_steps=1400` at first, a
  TimeLimit that cut longer scenarios (`duration > 70`, or `make_vec`'s vector entry point) at
  1400 steps; it was removed, the env's own limit applies.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from carformation_env.envs.checks import check_action_dtypes, validate_seed
from carformation_env.envs.parallel import CarFormationParallelEnv

__all__ = ["CarFormationEnv"]


class CarFormationEnv(gym.Env):
    """All followers as one Gymnasium agent; see the module docstring."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, config: Any = None, **kwargs: Any):
        self.par = CarFormationParallelEnv(render_mode=render_mode, config=config, **kwargs)
        self.render_mode = render_mode
        self.config = self.par.config
        self.agent_names = list(self.par.possible_agents)
        n = len(self.agent_names)
        o = self.par.observation_space(self.agent_names[0])
        self.observation_space = spaces.Box(np.tile(o.low, n), np.tile(o.high, n),
                                            dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2 * n,), dtype=np.float32)

    @property
    def observation_layout(self):
        """Named slices (read-only mapping) of one agent's block of the observation, as the
        ParallelEnv's; agent k's block is ``obs[k * D:(k + 1) * D]``, D the per-agent size.
        Through ``gym.make``'s wrappers: ``env.unwrapped.observation_layout``."""
        return self.par.observation_layout

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=validate_seed(seed))
        self.par.np_random = self.np_random  # one RNG per env: the Gymnasium one
        obs, infos = self.par.reset(seed=None, options=options)
        return self._join(obs), {"agents": infos}

    def _join(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([obs[a] for a in self.agent_names])

    def step(self, action):
        if not self.par.started:
            raise RuntimeError("call reset() first (step() before the first reset())")
        check_action_dtypes(["the joint action of " + ", ".join(self.agent_names)], [action])
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action must have shape {self.action_space.shape} (2 per agent, agents "
                f"{self.agent_names}), got {a.shape}"
            )
        if not np.isfinite(a).all():
            raise ValueError("action must be finite (no NaN or inf)")
        live = self.par.agents
        if len(live) != len(self.agent_names):
            raise RuntimeError("the episode is over: call reset()")
        acts = {name: a[2 * k:2 * k + 2] for k, name in enumerate(self.agent_names)}
        obs, rew, term, trunc, infos = self.par.step(acts)
        reward = float(np.mean([rew[k] for k in self.agent_names]))
        terminated = any(term.values())
        truncated = any(trunc.values()) and not terminated
        info = {
            "agents": infos,
            "formation_error": float(np.mean([infos[k]["formation_error"]
                                              for k in self.agent_names])),
            "collisions": int(sum(infos[k]["collision"] for k in self.agent_names)),
            "saturated": int(sum(infos[k]["saturated"] for k in self.agent_names)),
            "formation_mode": infos[self.agent_names[0]]["formation_mode"],
            "time": infos[self.agent_names[0]]["time"],
        }
        return self._join(obs), reward, terminated, truncated, info

    def render(self):
        return self.par.render()

    def close(self):
        self.par.close()
        super().close()
