"""What a vehicle model gives the simulation: :class:`VehicleModel`.

A vehicle model is the reduced dynamics of one kind of car on the shared reduced state
``s = [x, y, theta, phi, u]`` (the centre c midway between the axles, u the front wheel's speed
along beta = theta + phi; ``carformation_env.dynamics``), under the shared command
``U = [tau1 N, tau2 rad/s]`` with phi_dot = tau2, plus what the scripted controller needs of it:
the feedback linearization of eq (10) for the centre as output, and the centre's acceleration
under an applied input (the measured acceleration fed along the chain, errata 18 and 20).

Every model reads the command in the same units, so the actuator chain of eq (12)-(16) (limits
``ActuatorParams.tau1_max`` [N] and ``tau2_max`` [rad/s], lag, steering limit), the action
modes' normalisation and the observations are the same for every model; a model says what
tau1 does (the dynamic car: the driving force at the front wheel; the kinematic bicycle:
tau1 / M is the centre's longitudinal acceleration, so its limit is tau1_max / M).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = ["VehicleModel"]


class VehicleModel(NamedTuple):
    """One vehicle kind: its name and three pure array functions (unchecked: float arrays of
    broadcasting batch shapes, as the world holds them)."""

    name: str
    """The registry name, ``VehicleParams.model``."""
    derivative: Callable[..., np.ndarray]
    """``derivative(state (..., 5), control (..., 2), params) -> (..., 5)``, the time derivative
    of the reduced state under the command held (what the integrators step)."""
    linearizing_command: Callable[..., np.ndarray]
    """``linearizing_command(state, V (..., 2), params, u_min, tr=None, vel=None) -> (..., 2)``:
    eq (10) for this model, the command [tau1, tau2] whose centre acceleration is V (before the
    actuators); ``tr``, ``vel``: ``dynamics.trig`` and the centre velocities, if at hand."""
    acceleration: Callable[..., np.ndarray]
    """``acceleration(state, applied (..., 2), params, tr=None) -> (..., 2)``: the centre's
    world-frame acceleration under ``applied`` (``world.measured_acceleration``)."""
    summary: str
    """One line for the docs and error messages."""
