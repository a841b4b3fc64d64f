"""Environment adapters: PettingZoo parallel and AEC, and the single-agent Gymnasium view."""

from __future__ import annotations

from carformation_env.envs.aec import env
from carformation_env.envs.config import EnvConfig, RewardWeights
from carformation_env.envs.parallel import CarFormationParallelEnv, parallel_env
from carformation_env.envs.single import CarFormationEnv

__all__ = [
    "CarFormationEnv",
    "CarFormationParallelEnv",
    "EnvConfig",
    "RewardWeights",
    "env",
    "parallel_env",
]
