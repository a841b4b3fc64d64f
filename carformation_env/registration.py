"""Gymnasium registration, in one idempotent function called by the package's ``__init__``."""

from __future__ import annotations

__all__ = ["ENV_IDS", "register_envs"]

ENV_IDS = ("CarFormation-v0",)
PAPER_EPISODE_STEPS = 1400  # the paper run: 70 s at dt = 0.05 s


def register_envs() -> None:
    """Register the Gymnasium ids (no other side effect; calling it twice is harmless)."""
    import gymnasium

    if "CarFormation-v0" not in gymnasium.registry:
        gymnasium.register(
            id="CarFormation-v0",
            entry_point="carformation_env.envs.single:CarFormationEnv",
            vector_entry_point="carformation_env.envs.vector:make_vector_env",
            max_episode_steps=PAPER_EPISODE_STEPS,
        )
