"""The ParallelEnv as an RLlib ``MultiAgentEnv`` (needs the ``rllib`` extra: ``ray[rllib]``).

:class:`CarFormationRLlibEnv` is RLlib's own ``ParallelPettingZooEnv`` wrapper around
:func:`carformation_env.parallel_env`, with three of that wrapper's behaviours handled:

* **render.** ``ParallelPettingZooEnv.render()`` calls ``par_env.render(render_mode)``, but a
  PettingZoo ParallelEnv's ``render()`` takes no argument (the mode is fixed at construction).
  Here ``render()`` calls ``par_env.render()``, and ``render_mode`` is the wrapped env's.
* **reset in the constructor.** The wrapper resets the env without a seed to learn its agents,
  which makes the env's generator from fresh entropy. Harmless as long as the first reset RLlib
  itself makes is seeded (``training.rllib_train`` sets ``debugging(seed=...)``: RLlib then seeds
  each env runner's first reset): a seeded ``reset(seed=s)`` after construction returns exactly
  the episode of a fresh env reset with ``s`` (tested).
* **episode end.** The wrapper sets ``terminateds["__all__"] = all(terminated)`` and
  ``truncateds["__all__"] = all(truncated)``; in a step where some agents terminate and the
  others truncate, neither is True although the env has removed every agent, and RLlib would
  step an env without agents. Here the episode ends exactly when the env has no live agent left:
  ``terminateds["__all__"]`` is True if every agent of that last step terminated, otherwise
  ``truncateds["__all__"]`` is True (the episode was cut, not finished, for someone).

Use it through RLlib's registry (``training.rllib_train`` does)::

    from ray.tune.registry import register_env
    from carformation_env.envs.rllib import make_rllib_env
    register_env("carformation", make_rllib_env)   # env_config: parallel_env keyword arguments

This module imports ray; nothing else in ``carformation_env`` does.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

try:
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
except ImportError as e:  # pragma: no cover - depends on the install
    raise ImportError(
        'carformation_env.envs.rllib needs Ray RLlib: pip install "carformation-env[rllib]" '
        "(into its own virtualenv: ray pins gymnasium exactly; see docs/scaling.md)"
    ) from e

__all__ = ["CarFormationRLlibEnv", "make_rllib_env", "episode_end_flags"]


def episode_end_flags(terminations: Mapping[str, bool], truncations: Mapping[str, bool],
                      live_agents: list[str]) -> tuple[bool, bool]:
    """``(terminateds["__all__"], truncateds["__all__"])`` for one step of a ParallelEnv.

    The episode is over when no agent is live any more. It counts as terminated if every agent
    reported in this step terminated, else as truncated. While agents are live both are False.
    """
    if live_agents:
        return False, False
    all_terminated = bool(terminations) and all(bool(v) for v in terminations.values())
    return all_terminated, not all_terminated


class CarFormationRLlibEnv(ParallelPettingZooEnv):
    """RLlib ``ParallelPettingZooEnv`` over a car-formation ParallelEnv; see the module docstring.

    Args:
        env: a PettingZoo ParallelEnv (``carformation_env.parallel_env(...)``), or None to make
            one from ``env_kwargs``.
        **env_kwargs: keyword arguments of :func:`carformation_env.parallel_env` (when ``env``
            is None).
    """

    def __init__(self, env: Any = None, **env_kwargs: Any):
        if env is None:
            import carformation_env

            env = carformation_env.parallel_env(**env_kwargs)
        elif env_kwargs:
            raise TypeError("pass either an env or parallel_env keyword arguments, not both")
        super().__init__(env)
        self.render_mode = getattr(env, "render_mode", None)
        # the wrapper lists its agents from a set: keep the env's order
        self.agents = list(env.agents)
        self.possible_agents = list(env.possible_agents)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = super().reset(seed=seed, options=options)
        self.agents = list(self.par_env.agents)
        return obs, infos

    def step(self, action_dict):
        obs, rewards, terminations, truncations, infos = self.par_env.step(action_dict)
        self.agents = list(self.par_env.agents)
        term_all, trunc_all = episode_end_flags(terminations, truncations, self.agents)
        terminations = {**terminations, "__all__": term_all}
        truncations = {**truncations, "__all__": trunc_all}
        return obs, rewards, terminations, truncations, infos

    def render(self):
        return self.par_env.render()


def make_rllib_env(env_config: Mapping[str, Any] | None = None) -> CarFormationRLlibEnv:
    """RLlib env creator: ``env_config`` holds :func:`carformation_env.parallel_env` keyword
    arguments (``render_mode`` included). RLlib's ``EnvContext`` (a dict) is accepted."""
    return CarFormationRLlibEnv(**dict(env_config or {}))
