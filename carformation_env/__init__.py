"""carformation-env: formations of car-like robots with full rigid-body dynamics.

Implements, and corrects, Sayyaadi et al., "Flexible formation of multiple car-like robots with
respect to a dynamic environment" (see ``docs/model.md`` for the model and the errata).

Entry points: :func:`parallel_env` (PettingZoo ParallelEnv), :func:`env` (PettingZoo AEC), and
the Gymnasium id ``CarFormation-v0`` (one agent controlling every follower). Importing the package
registers that id and does nothing else; the environment modules load on first use, and so do
subpackages reached as attributes (``carformation_env.envs.parallel``, whose docstring is the
manual: ``help(carformation_env.envs.parallel)``).
"""

from __future__ import annotations

from typing import Any

from carformation_env.params import ActuatorParams, VehicleParams
from carformation_env.registration import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

_LAZY = {
    "parallel_env": "carformation_env.envs.parallel",
    "env": "carformation_env.envs.aec",
    "CarFormationParallelEnv": "carformation_env.envs.parallel",
    "CarFormationEnv": "carformation_env.envs.single",
    "EnvConfig": "carformation_env.envs.config",
    "RewardWeights": "carformation_env.envs.config",
    "Scenario": "carformation_env.scenario",
}

__all__ = ["__version__", "ENV_IDS", "ActuatorParams", "VehicleParams", "register_envs",
           *_LAZY]


def __getattr__(name: str) -> Any:  # PEP 562: load the env modules on first use
    import importlib

    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if not name.startswith("_"):  # a submodule or subpackage: carformation_env.envs, ...
        import importlib.util

        if importlib.util.find_spec(f"{__name__}.{name}") is not None:
            return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'carformation_env' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
