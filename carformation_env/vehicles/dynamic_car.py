"""The paper's front-steer, front-drive rigid-body car (the default vehicle model).

Its equations are :mod:`carformation_env.dynamics` (spec section 2): mass M and yaw inertia I,
tau1 = F1 [N] the driving force at the front wheel along beta, tau2 = phi_dot [rad/s]::

    u_dot = (tau1 - 1/2 m_eff'(phi) u tau2) / m_eff(phi)

Eq (10) in the closed form of spec section 3: with (w_t, w_n, tau2) of
``dynamics.kinematic_inverse_unchecked``, tau1 = M cos(phi) w_t + 2 c_n sin(phi) w_n, so that
x_ddot = V before the actuators (eq 11).
"""

from __future__ import annotations

import numpy as np

from carformation_env import dynamics
from carformation_env.params import VehicleParams
from carformation_env.vehicles.base import VehicleModel

__all__ = ["MODEL", "linearizing_command", "acceleration"]


def linearizing_command(state: np.ndarray, V: np.ndarray, vehicle: VehicleParams, u_min: float,
                        tr=None, vel=None) -> np.ndarray:
    """Eq (10): tau1 = M cos phi w_t + 2 c_n sin phi w_n and the kinematic tau2, ``(..., 2)``."""
    tr = dynamics.trig(state) if tr is None else tr
    w_t, w_n, tau2 = dynamics.kinematic_inverse_unchecked(state, V, vehicle, u_min, tr, vel)
    tau1 = vehicle.mass * tr.cos_phi * w_t + 2.0 * vehicle.c_n * tr.sin_phi * w_n
    return np.stack(np.broadcast_arrays(tau1, tau2), axis=-1)


def acceleration(state: np.ndarray, applied: np.ndarray, vehicle: VehicleParams, tr=None
                 ) -> np.ndarray:
    """[x_ddot, y_ddot] = R(theta) [a_t, a_n] (spec section 2), ``(..., 2)``."""
    tr = dynamics.trig(state) if tr is None else tr
    a_t, a_n, _ = dynamics.body_accelerations_unchecked(state, applied, vehicle, tr)
    ct, st = tr.cos_theta, tr.sin_theta
    return np.stack((ct * a_t - st * a_n, st * a_t + ct * a_n), axis=-1)


MODEL = VehicleModel(
    name="dynamic_car", derivative=dynamics.reduced_derivative_unchecked,
    linearizing_command=linearizing_command, acceleration=acceleration,
    summary="the paper's rigid-body car: mass, yaw inertia, driving force at the front wheel",
)
