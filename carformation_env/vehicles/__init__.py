"""The vehicle models, selected by name in one place: ``VehicleParams.model``.

::

    model = get_model(scenario.vehicle.model)     # a VehicleModel
    d_state = model.derivative(state, control, vehicle)
    command = model.linearizing_command(state, V, vehicle, u_min)
    acc = model.acceleration(state, applied, vehicle)

The world integrates ``model.derivative`` of the true vehicle (``scenario.vehicle``); the
scripted controller and the measured accelerations use the model of the vehicle it assumes
(``scenario.assumed_vehicle``), so ``controller_vehicle`` may also set a model mismatch in kind.
Every model shares the reduced state, the command's units and the actuators
(:mod:`carformation_env.vehicles.base`). To add a model: write a module defining its
``MODEL = VehicleModel(...)`` and list it in :data:`MODELS` below; the compiled backend runs the
models listed in ``carformation_env.compiled.equations.VEHICLE_KINDS``.
"""

from __future__ import annotations

from carformation_env.vehicles import dynamic_car, kinematic_bicycle
from carformation_env.vehicles.base import VehicleModel

__all__ = ["VehicleModel", "MODELS", "VEHICLE_MODELS", "get_model"]

MODELS: dict[str, VehicleModel] = {
    m.name: m for m in (dynamic_car.MODEL, kinematic_bicycle.MODEL)}
"""The registry: name -> model."""
VEHICLE_MODELS: tuple[str, ...] = tuple(MODELS)
"""The allowed values of ``VehicleParams.model``; the first is the default."""


def get_model(name: str) -> VehicleModel:
    """The model registered as ``name``; ``ValueError`` listing the allowed names otherwise."""
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"vehicle model must be one of {list(VEHICLE_MODELS)}, got "
                         f"{name!r}") from None
