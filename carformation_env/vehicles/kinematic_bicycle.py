"""The kinematic bicycle (as VMAS and highway-env use it): a cheap ablation of the dynamic car.

The kinematic bicycle model of Polack et al. (2017), highway-env's ``Vehicle`` and VMAS's
``KinematicBicycle`` dynamics, with the reference point at the centre c midway between the axles
(l_r = l/2) and the inputs of CommonRoad's version: the longitudinal acceleration and the
steering rate. In their variables (v the centre's speed, beta the slip angle at c)::

    x_dot = v cos(theta + beta),  y_dot = v sin(theta + beta),  theta_dot = v sin(beta) / (l/2),
    beta = atan(1/2 tan phi),     phi_dot = tau2,               v_dot = a = tau1 / M

The command is the shared ``[tau1 N, tau2 rad/s]`` (:mod:`carformation_env.vehicles.base`):
tau1 / M is the acceleration a [m/s^2] along the centre's velocity, so its limit is
``ActuatorParams.tau1_max / VehicleParams.mass`` (1/6 m/s^2 with Table 1: the dynamic car's top
acceleration at phi = 0), and tau2 = phi_dot [rad/s] as for the car. Only M and the wheelbase l
enter (the yaw inertia I does not); M also turns the field's forces into accelerations (eq 21).

The state is the shared reduced state ``[x, y, theta, phi, u]``, u the front wheel's speed
along beta_f = theta + phi. The kinematics above are the car's (spec section 2, erratum 11): the
centre's speed is v = k(phi) u with k = sqrt(cos^2 phi + 1/4 sin^2 phi), and theta + beta is the
direction of the centre's velocity. So only the speed equation differs from the car's::

    u_dot = (a - k'(phi) u tau2) / k = a / k + 3/4 sin(phi) cos(phi) u tau2 / k^2

What it leaves out of the rigid-body car: the yaw inertia and the mass's coupling to the
steering (m_eff(phi), the -1/2 m_eff' u tau2 term), and with them the kinetic-energy balance
and the lateral constraint forces; the drive pushes the centre along its velocity, not the
front wheel along its heading. Eq (10) for it: with (w_t, w_n, tau2) of
``dynamics.kinematic_inverse_unchecked`` (kinematic, shared with the car),
a = (cos phi w_t + 1/2 sin phi w_n) / k, the demand's component along the centre's velocity,
and tau1 = M a.
"""

from __future__ import annotations

import numpy as np

from carformation_env import dynamics
from carformation_env.params import VehicleParams
from carformation_env.vehicles.base import VehicleModel

__all__ = ["MODEL", "speed_factor", "center_speed", "derivative", "linearizing_command",
           "acceleration"]


def speed_factor(sin_phi):
    """k = sqrt(cos^2 phi + 1/4 sin^2 phi) = sqrt(1 - 3/4 sin^2 phi) from sin phi (k >= 1/2)."""
    return np.sqrt(1.0 - 0.75 * sin_phi * sin_phi)


def center_speed(state) -> np.ndarray:
    """The centre's signed speed v = k(phi) u ``(...)`` [m/s] of reduced states ``(..., 5)``
    (highway-env's and VMAS's speed state)."""
    s = dynamics.check_array(state, "state", dynamics.REDUCED_DIM)
    return speed_factor(np.sin(s[..., dynamics.PHI])) * s[..., dynamics.U]


def _u_dot(u, tau1, tau2, cp, sp, mass):
    """u_dot = a / k + 3/4 sin phi cos phi u tau2 / k^2, a = tau1 / M."""
    k = speed_factor(sp)
    return tau1 / (mass * k) + 0.75 * sp * cp * u * tau2 / (k * k)


def derivative(state: np.ndarray, control: np.ndarray, vehicle: VehicleParams) -> np.ndarray:
    """Time derivative ``(..., 5)`` of the reduced state under ``control (..., 2)`` held."""
    tr = dynamics.trig(state)
    tau1, tau2 = control[..., 0], control[..., 1]
    shape = np.broadcast_shapes(state.shape[:-1], control.shape[:-1]) + (dynamics.REDUCED_DIM,)
    out = np.empty(shape)
    out[..., dynamics.X:dynamics.Y + 1] = dynamics.center_velocity_unchecked(state, tr)
    out[..., dynamics.THETA] = dynamics.yaw_rate_unchecked(state, vehicle, tr)
    out[..., dynamics.PHI] = tau2
    out[..., dynamics.U] = _u_dot(state[..., dynamics.U], tau1, tau2, tr.cos_phi, tr.sin_phi,
                                  vehicle.mass)
    return out


def acceleration(state: np.ndarray, applied: np.ndarray, vehicle: VehicleParams, tr=None
                 ) -> np.ndarray:
    """The centre's world acceleration ``(..., 2)`` under ``applied``: R(theta) [a_t, a_n] with
    a_t = u_dot cos phi - u tau2 sin phi - u^2 sin^2 phi / (2 l),
    a_n = 1/2 (u_dot sin phi + u tau2 cos phi) + u^2 sin phi cos phi / l."""
    tr = dynamics.trig(state) if tr is None else tr
    ct, st, cp, sp = tr
    u, tau2, l = state[..., dynamics.U], applied[..., 1], vehicle.wheelbase
    ud = _u_dot(u, applied[..., 0], tau2, cp, sp, vehicle.mass)
    a_t = ud * cp - u * tau2 * sp - u * u * sp * sp / (2.0 * l)
    a_n = 0.5 * (ud * sp + u * tau2 * cp) + u * u * sp * cp / l
    return np.stack((ct * a_t - st * a_n, st * a_t + ct * a_n), axis=-1)


def linearizing_command(state: np.ndarray, V: np.ndarray, vehicle: VehicleParams, u_min: float,
                        tr=None, vel=None) -> np.ndarray:
    """Eq (10) for the bicycle: tau1 = M (cos phi w_t + 1/2 sin phi w_n) / k and the kinematic
    tau2, ``(..., 2)``, so that x_ddot = V before the actuators."""
    tr = dynamics.trig(state) if tr is None else tr
    w_t, w_n, tau2 = dynamics.kinematic_inverse_unchecked(state, V, vehicle, u_min, tr, vel)
    cp, sp = tr.cos_phi, tr.sin_phi
    tau1 = vehicle.mass * (cp * w_t + 0.5 * sp * w_n) / speed_factor(sp)
    return np.stack(np.broadcast_arrays(tau1, tau2), axis=-1)


MODEL = VehicleModel(
    name="kinematic_bicycle", derivative=derivative, linearizing_command=linearizing_command,
    acceleration=acceleration,
    summary="the kinematic bicycle (VMAS, highway-env): no inertia, tau1 / M accelerates the "
            "centre",
)
