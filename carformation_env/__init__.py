"""carformation-env: formations of car-like robots with full rigid-body dynamics.

Implements, and corrects, Sayyaadi et al., "Flexible formation of multiple car-like robots with
respect to a dynamic environment" (see ``docs/model.md`` for the model and the errata).

Importing the package has no side effect beyond registering the Gymnasium ids.
"""

from __future__ import annotations

from carformation_env import actuators, dynamics, integrators
from carformation_env.params import ActuatorParams, VehicleParams

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "ActuatorParams",
    "VehicleParams",
    "actuators",
    "dynamics",
    "integrators",
]
