"""Gymnasium registration, in one idempotent function called by the package's ``__init__``."""

from __future__ import annotations

__all__ = ["ENV_IDS", "register_envs"]

ENV_IDS = ("CarFormation-v0",)


def register_envs() -> None:
    """Register the Gymnasium ids (no other side effect; calling it twice is harmless)."""
    import gymnasium

    if "CarFormation-v0" not in gymnasium.registry:
        gymnasium.register(
            id="CarFormation-v0",
            entry_point="carformation_env.envs.single:CarFormationEnv",
            vector_entry_point="carformation_env.envs.vector:make_vector_env",
        )
    # No ``max_episode_steps`` in the spec: the env truncates itself at its own step limit
    # (``max_episode_steps`` if given, else the scenario's duration / dt: 1400 for the paper
    # run). A spec limit would be a TimeLimit on top of that, cutting a longer scenario short,
    # and ``make_vec`` would pass it to the vector entry point as the env's own limit.
