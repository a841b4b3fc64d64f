"""Rigid-body dynamics of the paper's front-steer, front-drive car, as pure array functions.

All functions work on arrays with any number of leading batch axes: a state is ``(..., 5)`` (reduced
form) or ``(..., 7)`` (the paper's form), a control is ``(..., 2)``; batch axes broadcast. No
function loops over robots.

Notation (spec section 2): M mass, I yaw inertia about the centre c, l wheelbase, theta body angle,
phi steering angle, beta = theta + phi the front wheel's heading, u the front wheel's speed along
beta. Inputs: tau1 = F1 [N], driving force at the front wheel along beta; tau2 = phi_dot [rad/s].

Reduced state ``s = [x, y, theta, phi, u]`` (the nonholonomic constraints of eq (1) hold by
construction)::

    x_dot     = u (cos phi cos theta - 1/2 sin phi sin theta)
    y_dot     = u (cos phi sin theta + 1/2 sin phi cos theta)
    theta_dot = u sin phi / l
    phi_dot   = tau2
    u_dot     = (tau1 - 1/2 m_eff'(phi) u tau2) / m_eff(phi)

with m_eff(phi) = M (cos^2 phi + 1/4 sin^2 phi) + (I/l^2) sin^2 phi, so that the kinetic energy is
T = 1/2 m_eff u^2 = 1/2 M (x_dot^2 + y_dot^2) + 1/2 I theta_dot^2 and dT/dt = tau1 u exactly.

The paper's form, eq (3)-(4): ``X = [x, x_dot, y, y_dot, theta, theta_dot, phi]``,
X_dot = f(X) + G(X) U, with the corrected Appendix entries (errata 2-10); see ``docs/model.md``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from carformation_env.params import VehicleParams

__all__ = [
    "REDUCED_DIM",
    "FULL_DIM",
    "CONTROL_DIM",
    "X",
    "Y",
    "THETA",
    "PHI",
    "U",
    "effective_mass",
    "effective_mass_derivative",
    "reduced_derivative",
    "control_affine",
    "full_derivative",
    "body_accelerations",
    "constraint_forces",
    "reduced_to_full",
    "full_to_reduced",
    "wheel_speed",
    "kinetic_energy",
    "kinetic_energy_full",
    "constraint_residual",
    "center_velocity",
    "check_array",
    "check_batch",
    "Trig",
    "trig",
    "center_velocity_unchecked",
    "reduced_derivative_unchecked",
    "yaw_rate_unchecked",
    "body_accelerations_unchecked",
    "kinematic_inverse_unchecked",
]

REDUCED_DIM = 5
"""Length of the reduced state [x, y, theta, phi, u]."""
FULL_DIM = 7
"""Length of the paper's state [x, x_dot, y, y_dot, theta, theta_dot, phi] (eq 4)."""
CONTROL_DIM = 2
"""Length of the input U = [tau1, tau2] (eq 4)."""

# Indices into the reduced state.
X, Y, THETA, PHI, U = range(5)


def check_array(value, name: str, last_dim: int, *, finite: bool = True) -> np.ndarray:
    """Return ``value`` as a float array of shape ``(..., last_dim)``, or raise naming ``name``.

    Raises ``ValueError`` if the last axis is not ``last_dim`` long or (with ``finite``) if any
    entry is NaN or infinite.
    """
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != last_dim:
        raise ValueError(
            f"{name} must have shape (..., {last_dim}), got shape {arr.shape}"
        )
    if finite:
        bad = ~np.isfinite(arr)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"{name} must be finite (no NaN or inf): {int(bad.sum())} non-finite "
                f"entr{'y' if bad.sum() == 1 else 'ies'}, first at index {first} = "
                f"{arr[first]!r}"
            )
    return arr


def check_batch(state: np.ndarray, control: np.ndarray,
                state_name: str = "state", control_name: str = "control") -> tuple[int, ...]:
    """Broadcast batch shape of ``state`` ``(..., n)`` and ``control`` ``(..., 2)``.

    Raises ``ValueError`` naming both arguments if their batch axes do not broadcast.
    """
    try:
        return np.broadcast_shapes(state.shape[:-1], control.shape[:-1])
    except ValueError:
        raise ValueError(
            f"{state_name} batch shape {state.shape[:-1]} and {control_name} batch shape "
            f"{control.shape[:-1]} do not broadcast"
        ) from None


def effective_mass(phi, params: VehicleParams):
    """m_eff(phi) = M (cos^2 phi + 1/4 sin^2 phi) + (I/l^2) sin^2 phi [kg] (spec section 2)."""
    return _effective_mass(np.sin(phi), params)


def effective_mass_derivative(phi, params: VehicleParams):
    """d m_eff / d phi = 2 sin phi cos phi (I/l^2 - 3/4 M) [kg/rad]."""
    phi = np.asarray(phi)
    return _effective_mass_derivative(np.sin(phi), np.cos(phi), params)


def _effective_mass(sp, params: VehicleParams):
    """m_eff from s = sin phi: M (1 - 3/4 s^2) + (I/l^2) s^2 (cos^2 = 1 - s^2)."""
    s2 = sp * sp
    return params.mass * (1.0 - 0.75 * s2) + (params.inertia / params.wheelbase**2) * s2


def _effective_mass_derivative(sp, cp, params: VehicleParams):
    """m_eff' from sin phi and cos phi."""
    return 2.0 * sp * cp * (params.inertia / params.wheelbase**2 - 0.75 * params.mass)


def center_velocity(state):
    """World velocity (x_dot, y_dot) of the centre c from a reduced state; shape (..., 2)."""
    return center_velocity_unchecked(check_array(state, "state", REDUCED_DIM))


class Trig(NamedTuple):
    """The cosines and sines of a reduced state's angles, each ``(...)``."""

    cos_theta: np.ndarray
    sin_theta: np.ndarray
    cos_phi: np.ndarray
    sin_phi: np.ndarray


def trig(state: np.ndarray) -> Trig:
    """``(cos theta, sin theta, cos phi, sin phi)`` of float reduced states ``(..., 5)``: taken
    once by a caller that needs them in several of the functions below (each takes them as an
    optional ``tr``, computing them itself when not given)."""
    th, ph = state[..., THETA], state[..., PHI]
    return Trig(np.cos(th), np.sin(th), np.cos(ph), np.sin(ph))


def center_velocity_unchecked(state: np.ndarray, tr: Trig | None = None) -> np.ndarray:
    """:func:`center_velocity` without the checks (a float ``(..., 5)`` array; ``tr``: its
    :func:`trig`, if at hand)."""
    ct, st, cp, sp = trig(state) if tr is None else tr
    u = state[..., U]
    return np.stack((u * (cp * ct - 0.5 * sp * st),
                     u * (cp * st + 0.5 * sp * ct)), axis=-1)


def yaw_rate_unchecked(state: np.ndarray, params: VehicleParams,
                       tr: Trig | None = None) -> np.ndarray:
    """theta_dot = u sin phi / l ``(...)`` [rad/s] of float reduced states (``tr``: their
    :func:`trig`, if at hand)."""
    sp = np.sin(state[..., PHI]) if tr is None else tr.sin_phi
    return state[..., U] * sp / params.wheelbase


def kinematic_inverse_unchecked(state: np.ndarray, V: np.ndarray, params: VehicleParams,
                                u_min: float, tr: Trig | None = None, vel=None):
    """The part of eq (10)'s inverse that follows from the kinematics alone (spec section 3).

    For the desired centre accelerations ``V (..., 2)`` (world frame) of float reduced states,
    returns ``(w_t, w_n, tau2)``, each ``(...)``: the body-frame acceleration demand without
    the drift, w = R(theta)^T (V - theta_dot J v_c) with J a quarter turn, i.e.
    w_t = cos th (Vx + yd thd) + sin th (Vy - xd thd), w_n = -sin th (...) + cos th (...), and
    the steering rate tau2 = (2 cos phi w_n - sin phi w_t) / u_reg, u_reg = sgn(u) max(|u|,
    u_min), sgn(0) = +1 (erratum 12). Every vehicle model with this no-slip kinematics (the
    centre midway between the axles, u the front wheel's speed, phi_dot = tau2) shares them;
    the models differ in the tau1 that gives w (:mod:`carformation_env.vehicles`). ``tr``,
    ``vel``: :func:`trig` and :func:`center_velocity_unchecked` of ``state``, if at hand.
    """
    tr = trig(state) if tr is None else tr
    vel = center_velocity_unchecked(state, tr) if vel is None else vel
    ct, st, cp, sp = tr
    xd, yd = vel[..., 0], vel[..., 1]
    u = state[..., U]
    thd = yaw_rate_unchecked(state, params, tr)
    ax = V[..., 0] + yd * thd
    ay = V[..., 1] - xd * thd
    w_t = ct * ax + st * ay
    w_n = -st * ax + ct * ay
    u_reg = np.where(u >= 0.0, np.maximum(u, u_min), np.minimum(u, -u_min))
    return w_t, w_n, (2.0 * cp * w_n - sp * w_t) / u_reg


def reduced_derivative_unchecked(state: np.ndarray, control: np.ndarray,
                                 params: VehicleParams) -> np.ndarray:
    """:func:`reduced_derivative` without the checks (float arrays whose batch shapes
    broadcast); the derivative the integrators and the world use."""
    tr = trig(state)
    cp, sp = tr.cos_phi, tr.sin_phi
    u = state[..., U]
    tau1, tau2 = control[..., 0], control[..., 1]
    m_eff = _effective_mass(sp, params)
    dm_eff = _effective_mass_derivative(sp, cp, params)
    shape = np.broadcast_shapes(state.shape[:-1], control.shape[:-1]) + (REDUCED_DIM,)
    out = np.empty(shape)
    out[..., X:Y + 1] = center_velocity_unchecked(state, tr)  # x_dot, y_dot
    out[..., THETA] = yaw_rate_unchecked(state, params, tr)
    out[..., PHI] = tau2
    out[..., U] = (tau1 - 0.5 * dm_eff * u * tau2) / m_eff
    return out


def reduced_derivative(state, control, params: VehicleParams | None = None) -> np.ndarray:
    """Time derivative of the reduced state ``[x, y, theta, phi, u]`` (spec section 2).

    Args:
        state: ``(..., 5)`` reduced states.
        control: ``(..., 2)`` inputs ``[tau1 (N), tau2 (rad/s)]``, broadcast against ``state``.
        params: vehicle parameters (default: Table 1).

    Returns:
        ``(..., 5)`` derivative ``[x_dot, y_dot, theta_dot, phi_dot, u_dot]``.
    """
    params = params or VehicleParams()
    state = check_array(state, "state", REDUCED_DIM)
    control = check_array(control, "control", CONTROL_DIM)
    check_batch(state, control)
    return reduced_derivative_unchecked(state, control, params)


def wheel_speed(full_state, params: VehicleParams | None = None) -> np.ndarray:
    """Front wheel speed u = x_dot cos beta + y_dot sin beta + (l/2) theta_dot sin phi, (...,)."""
    params = params or VehicleParams()
    X7 = check_array(full_state, "full_state", FULL_DIM)
    beta = X7[..., 4] + X7[..., 6]
    return (X7[..., 1] * np.cos(beta) + X7[..., 3] * np.sin(beta)
            + 0.5 * params.wheelbase * X7[..., 5] * np.sin(X7[..., 6]))


def reduced_to_full(state, params: VehicleParams | None = None) -> np.ndarray:
    """Map ``(..., 5)`` reduced states to the paper's ``(..., 7)`` states (eq 4)."""
    params = params or VehicleParams()
    s = check_array(state, "state", REDUCED_DIM)
    v = center_velocity(s)
    out = np.empty(s.shape[:-1] + (FULL_DIM,))
    out[..., 0] = s[..., X]
    out[..., 1] = v[..., 0]
    out[..., 2] = s[..., Y]
    out[..., 3] = v[..., 1]
    out[..., 4] = s[..., THETA]
    out[..., 5] = yaw_rate_unchecked(s, params)
    out[..., 6] = s[..., PHI]
    return out


def full_to_reduced(full_state, params: VehicleParams | None = None) -> np.ndarray:
    """Map the paper's ``(..., 7)`` states to reduced ``(..., 5)`` states.

    The wheel speed is recovered by :func:`wheel_speed`; on states that violate the constraints
    (see :func:`constraint_residual`) this is the projection along the front wheel's heading.
    """
    params = params or VehicleParams()
    X7 = check_array(full_state, "full_state", FULL_DIM)
    out = np.empty(X7.shape[:-1] + (REDUCED_DIM,))
    out[..., X] = X7[..., 0]
    out[..., Y] = X7[..., 2]
    out[..., THETA] = X7[..., 4]
    out[..., PHI] = X7[..., 6]
    out[..., U] = wheel_speed(X7, params)
    return out


def body_accelerations(state, control, params: VehicleParams | None = None):
    """Body-frame acceleration of c and yaw acceleration, spec section 2.

    Returns ``(a_t, a_n, theta_ddot)``, each ``(...,)``: [x_ddot, y_ddot] = R(theta) [a_t, a_n].
    """
    params = params or VehicleParams()
    s = check_array(state, "state", REDUCED_DIM)
    c = check_array(control, "control", CONTROL_DIM)
    check_batch(s, c)
    return body_accelerations_unchecked(s, c, params)


def body_accelerations_unchecked(s: np.ndarray, c: np.ndarray, params: VehicleParams,
                                 tr: Trig | None = None):
    """:func:`body_accelerations` without the checks (float arrays of broadcasting shapes;
    ``tr``: :func:`trig` of ``s``, if at hand)."""
    M, I, l = params.mass, params.inertia, params.wheelbase
    _, _, cp, sp = trig(s) if tr is None else tr
    u = s[..., U]
    tau1, tau2 = c[..., 0], c[..., 1]
    D = l * l * _effective_mass(sp, params)
    a_t = -u * u * sp * sp / (2 * l) + (l * l * cp * tau1 - 0.25 * (4 * I + M * l * l) * u * sp
                                         * tau2) / D
    a_n = u * u * sp * cp / l + (0.5 * l * l * sp * tau1 + 0.5 * M * l * l * u * cp * tau2) / D
    th_dd = (l * sp * tau1 + M * l * u * cp * tau2) / D
    return a_t, a_n, th_dd


def control_affine(full_state, params: VehicleParams | None = None):
    """Drift f(X) and input matrix G(X) of eq (3)-(4), corrected (errata 2-10).

    Args:
        full_state: ``(..., 7)`` paper states ``[x, x_dot, y, y_dot, theta, theta_dot, phi]``.

    Returns:
        ``f`` of shape ``(..., 7)`` and ``G`` of shape ``(..., 7, 2)`` with
        f = [x_dot, -y_dot theta_dot, y_dot, x_dot theta_dot, theta_dot, 0, 0] and the g_ij of
        spec section 2, evaluated with u recovered by :func:`wheel_speed`.
    """
    params = params or VehicleParams()
    X7 = check_array(full_state, "full_state", FULL_DIM)
    M, I, l = params.mass, params.inertia, params.wheelbase
    xd, yd, th, thd, ph = X7[..., 1], X7[..., 3], X7[..., 4], X7[..., 5], X7[..., 6]
    u = wheel_speed(X7, params)
    sp, cp = np.sin(ph), np.cos(ph)
    st, ct = np.sin(th), np.cos(th)
    D = l * l * effective_mass(ph, params)

    f = np.zeros(X7.shape)
    f[..., 0] = xd
    f[..., 1] = -yd * thd  # f2 (erratum 4: equals the Appendix's f2 times W on the manifold)
    f[..., 2] = yd
    f[..., 3] = xd * thd  # f4
    f[..., 4] = thd
    # f6 = 0 and f7 = 0

    G = np.zeros(X7.shape + (CONTROL_DIM,))
    G[..., 1, 0] = l * l * (cp * ct - 0.5 * sp * st) / D  # g21, erratum 5
    G[..., 3, 0] = l * l * (cp * st + 0.5 * sp * ct) / D  # g41, erratum 6
    G[..., 5, 0] = l * sp / D  # g61, erratum 7
    k = I + 0.25 * M * l * l
    G[..., 1, 1] = -u * (k * sp * ct + 0.5 * M * l * l * cp * st) / D  # g22, erratum 8
    G[..., 3, 1] = -u * (k * sp * st - 0.5 * M * l * l * cp * ct) / D  # g42, erratum 9
    G[..., 5, 1] = M * l * u * cp / D  # g62, erratum 10
    G[..., 6, 1] = 1.0  # phi_dot = tau2
    return f, G


def full_derivative(full_state, control, params: VehicleParams | None = None) -> np.ndarray:
    """X_dot = f(X) + G(X) U for ``(..., 7)`` states and ``(..., 2)`` inputs (eq 3)."""
    U_ = check_array(control, "control", CONTROL_DIM)
    X7 = check_array(full_state, "full_state", FULL_DIM)
    check_batch(X7, U_, "full_state", "control")
    f, G = control_affine(X7, params)
    return f + np.einsum("...ij,...j->...i", G, U_)


def constraint_forces(state, control, params: VehicleParams | None = None) -> np.ndarray:
    """Lateral constraint forces ``(..., 2)``: [lambda1 (front, F2), lambda2 (rear, F3)] [N].

    They are the Lagrange multipliers of eq (2) with the constraint rows A of eq (1) (d = l/2),
    M_q q_ddot = Q + A^T lambda, i.e. the forces the ground exerts on each wheel perpendicular to
    its heading [N]: lambda1 positive along (sin beta, -cos beta), lambda2 along
    (sin theta, -cos theta), to each wheel's right.
    """
    params = params or VehicleParams()
    s = check_array(state, "state", REDUCED_DIM)
    c = check_array(control, "control", CONTROL_DIM)
    check_batch(s, c)
    M, I, l = params.mass, params.inertia, params.wheelbase
    ph, u = s[..., PHI], s[..., U]
    tau1, tau2 = c[..., 0], c[..., 1]
    sp, cp = np.sin(ph), np.cos(ph)
    D = l * l * effective_mass(ph, params)
    lam1 = (-M * u * u * sp / (2 * l)
            + ((3 * M * l * l - 4 * I) * np.sin(2 * ph) * tau1 / 8
               - M * (4 * I + M * l * l) * u * tau2 / 4) / D)
    lam2 = (-M * u * u * sp * cp / (2 * l)
            + ((4 * I - M * l * l) * sp * tau1 + M * (4 * I - M * l * l) * u * cp * tau2)
            / (4 * D))
    return np.stack((lam1, lam2), axis=-1)


def kinetic_energy(state, params: VehicleParams | None = None) -> np.ndarray:
    """T = 1/2 m_eff(phi) u^2 [J] of ``(..., 5)`` reduced states."""
    params = params or VehicleParams()
    s = check_array(state, "state", REDUCED_DIM)
    return 0.5 * effective_mass(s[..., PHI], params) * s[..., U] ** 2


def kinetic_energy_full(full_state, params: VehicleParams | None = None) -> np.ndarray:
    """T = 1/2 M (x_dot^2 + y_dot^2) + 1/2 I theta_dot^2 [J] of ``(..., 7)`` paper states."""
    params = params or VehicleParams()
    X7 = check_array(full_state, "full_state", FULL_DIM)
    return 0.5 * params.mass * (X7[..., 1] ** 2 + X7[..., 3] ** 2) + 0.5 * params.inertia * X7[
        ..., 5] ** 2


def constraint_residual(full_state, params: VehicleParams | None = None) -> np.ndarray:
    """Residual of the nonholonomic constraints eq (1), ``(..., 2)`` [m/s].

    Row 0 (front wheel): x_dot sin beta - y_dot cos beta - (l/2) theta_dot cos phi;
    row 1 (rear wheel):  x_dot sin theta - y_dot cos theta + (l/2) theta_dot.
    Both vanish on physical states (eq 1 with d = l/2, erratum 1).
    """
    params = params or VehicleParams()
    X7 = check_array(full_state, "full_state", FULL_DIM)
    xd, yd, th, thd, ph = X7[..., 1], X7[..., 3], X7[..., 4], X7[..., 5], X7[..., 6]
    beta = th + ph
    h = 0.5 * params.wheelbase
    front = xd * np.sin(beta) - yd * np.cos(beta) - h * thd * np.cos(ph)
    rear = xd * np.sin(th) - yd * np.cos(th) + h * thd
    return np.stack((front, rear), axis=-1)
