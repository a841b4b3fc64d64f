"""Feedback-linearising tracking controller, eq (8)-(10), in the closed form of spec section 3.

For a reduced state ``[x, y, theta, phi, u]`` and a desired centre trajectory (position, velocity,
acceleration), the outer loop is eq (8)::

    V = [xdd_d - k1 (xd - xd_d) - k2 (x - x_d),  ydd_d - k3 (yd - yd_d) - k4 (y - y_d)]

(erratum 13: k1, k3 velocity gains, k2, k4 position gains), with the position error clipped to the
norm ``position_error_bound`` (spec section 7), and V's outward turn faded past the heading
guard (``heading_guard``, issue 15; :mod:`carformation_env.control.guards`), and there its
backward push floored (``forward_guard``). The inner loop
inverts the decoupling matrix E of eq (7) in closed form::

    w_t =  cos(theta) (Vx + yd thd) + sin(theta) (Vy - xd thd)
    w_n = -sin(theta) (Vx + yd thd) + cos(theta) (Vy - xd thd)
    tau1 = M cos(phi) w_t + 2 c_n sin(phi) w_n
    tau2 = (2 cos(phi) w_n - sin(phi) w_t) / u_reg,   u_reg = sgn(u) max(|u|, u_min), sgn(0) = +1

so that, before the actuators, xdd = Vx and ydd = Vy exactly (eq 11). That is the dynamic car's
inverse; the vehicle model ``vehicle.model`` gives it (:mod:`carformation_env.vehicles`: w_t,
w_n and tau2 are kinematic and shared, tau1 is the model's). The wheel speed is
regularised inside the controller only (erratum 12); the physical state is never changed.

All functions are pure and work on arrays with any leading batch axes ``(..., 5)``.
"""

from __future__ import annotations

import numpy as np

from carformation_env import dynamics
from carformation_env.control.guards import heading_guard
from carformation_env.params import VehicleParams
from carformation_env.presets import ControllerParams
from carformation_env.vehicles import get_model

__all__ = ["outer_loop", "linearizing_command", "tracking_command"]


def outer_loop(pos, vel, pos_d, vel_d, acc_d, gains: ControllerParams) -> np.ndarray:
    """Eq (8): the artificial input V ``(..., 2)`` from the tracking errors.

    The position error ``pos - pos_d`` is clipped to the norm ``gains.position_error_bound``.
    """
    e = np.asarray(pos, dtype=np.float64) - pos_d
    bound = gains.position_error_bound
    if np.isfinite(bound):
        e = e * (bound / np.maximum(np.hypot(e[..., 0], e[..., 1]), bound))[..., None]
    ev = np.asarray(vel, dtype=np.float64) - vel_d
    k_vel = np.array([gains.k1, gains.k3])
    k_pos = np.array([gains.k2, gains.k4])
    return acc_d - k_vel * ev - k_pos * e


def linearizing_command(state, V, vehicle: VehicleParams, u_min: float, tr=None,
                        vel=None) -> np.ndarray:
    """Eq (10): the command ``(..., 2)`` [tau1 N, tau2 rad/s] making xdd = V, for the vehicle
    model ``vehicle.model`` (:mod:`carformation_env.vehicles`; the dynamic car's closed form
    is in the module docstring).

    Args:
        state: ``(..., 5)`` reduced states.
        V: ``(..., 2)`` desired centre accelerations in the world frame [m/s^2].
        vehicle: vehicle parameters (the model, M, I, wheelbase).
        u_min: speed regularisation [m/s] (erratum 12).
        tr, vel: ``dynamics.trig(state)`` and the centre velocities ``(..., 2)``, if at hand
            (computed when not given).
    """
    state = np.asarray(state, dtype=np.float64)
    return get_model(vehicle.model).linearizing_command(state, V, vehicle, u_min, tr, vel)


def tracking_command(
    state, pos_d, vel_d, acc_d, gains: ControllerParams, vehicle: VehicleParams, tr=None,
    vel=None, heading_deviation=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq (8)-(10): command ``(..., 2)`` and V ``(..., 2)`` tracking a desired centre trajectory.

    Args:
        state: ``(..., 5)`` reduced states ``[x, y, theta, phi, u]``.
        pos_d, vel_d, acc_d: ``(..., 2)`` desired centre position [m], velocity [m/s] and
            acceleration [m/s^2] in the world frame.
        gains: controller parameters (Table 1 gains, u_min, error bound).
        vehicle: vehicle parameters.
        tr, vel: ``dynamics.trig(state)`` and the centre velocities, if at hand.
        heading_deviation: ``(...)`` [rad], each robot's heading minus the leader path's
            (wrapped), for the heading guard (``gains.heading_guard``; None: no guard).

    Returns:
        ``(command, V)``: the command before the actuators, and the V of eq (8).
    """
    state = np.asarray(state, dtype=np.float64)
    tr = dynamics.trig(state) if tr is None else tr
    vel = dynamics.center_velocity_unchecked(state, tr) if vel is None else vel
    V = outer_loop(state[..., :2], vel, pos_d, np.asarray(vel_d, dtype=np.float64),
                   np.asarray(acc_d, dtype=np.float64), gains)
    if heading_deviation is not None:
        V = heading_guard(V, tr[0], tr[1], heading_deviation, gains.heading_guard,
                          gains.heading_guard_width, state[..., 4], gains.forward_guard)
    return linearizing_command(state, V, vehicle, gains.u_min, tr, vel), V
