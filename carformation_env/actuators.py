"""Actuator model (paper section 4, eq 12-16; spec section 4), as pure array functions.

The chain applied every control step, in this order::

    command U = [tau1, tau2]              (..., 2)  from a controller or a policy
      -> saturate: U / rho                 eq (13), rho = max(|tau1|/tau1max, |tau2|/tau2max, 1)
      -> lag: first-order 1/(tau_f s + 1)  eq (14)-(15), exact hold form by default (erratum 15)
      -> steering limit: clip tau2 so that |phi + tau2 dt| <= phi_max   (erratum 16)
      -> plant (held over dt)

Every stage returns, per robot, a boolean saying whether it acted, for metrics and ``info``.
The lag has state (its output and, for the paper's eq (15), the previous input), carried in
:class:`LagState`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from carformation_env.dynamics import CONTROL_DIM, check_array
from carformation_env.params import ActuatorParams, check_positive

__all__ = [
    "LagState",
    "ActuatorReport",
    "saturate",
    "lag_init",
    "lag_step",
    "limit_steering",
    "actuate",
    "steering_torque",
]

# Relative tolerance below which the lag is said not to have acted (its output equals its input).
_LAG_TOL = 1e-9


class LagState(NamedTuple):
    """State of the first-order actuator lag.

    Attributes:
        output: ``(..., 2)`` filtered command tau_f(t) last applied.
        previous_input: ``(..., 2)`` command tau(t) of the previous step (eq (15) only).
    """

    output: np.ndarray
    previous_input: np.ndarray


class ActuatorReport(NamedTuple):
    """Per-robot flags ``(...,)`` (bool): which actuator stage acted this step."""

    saturated: np.ndarray
    """eq (13) scaled the command (rho > 1)."""
    lagged: np.ndarray
    """The lag's output differed from its (saturated) input."""
    lag_clipped: np.ndarray
    """The lag's output had to be clipped back into the limits (eq (15) only, erratum 15)."""
    steering_limited: np.ndarray
    """tau2 was clipped so that |phi| stays within phi_max (erratum 16)."""


def saturate(command, limits) -> tuple[np.ndarray, np.ndarray]:
    """Common scaling of eq (13): ``U_s = U / rho`` keeps the direction of U.

    Args:
        command: ``(..., 2)`` commands [tau1, tau2].
        limits: (tau1max, tau2max), each > 0.

    Returns:
        ``(U_s, saturated)``: scaled commands ``(..., 2)`` and flags ``(...,)`` where rho > 1.
    """
    command = np.asarray(command, dtype=np.float64)
    lim = np.asarray(limits, dtype=np.float64)
    rho = np.maximum(np.max(np.abs(command) / lim, axis=-1), 1.0)
    return command / rho[..., None], rho > 1.0


def lag_init(command) -> LagState:
    """A lag at rest at ``command`` (the filter's output and previous input both equal it)."""
    command = np.array(command, dtype=np.float64)
    return LagState(command.copy(), command.copy())


def lag_step(
    state: LagState, command, dt: float, params: ActuatorParams
) -> tuple[np.ndarray, LagState, np.ndarray, np.ndarray]:
    """Advance the actuator lag by one step of ``dt`` with input ``command`` (..., 2).

    ``lag_mode="exact"``: tau_f <- e^-a tau_f + (1 - e^-a) tau, a = dt / tau_f (the exact
    response to an input held over the step; a convex combination, so never beyond the limits).
    ``lag_mode="paper"``: eq (15) as printed, tau_f(t+1) = tau_f(t) e^-a +
    (tau(t+1) + tau(t) e^-a) dt / (2 tau_f); its DC gain (a/2) coth(a/2) exceeds 1, so the output
    is clipped to the limits (erratum 15). ``lag_mode="none"`` or tau_f = 0: no lag.

    Returns:
        ``(output, new_state, lagged, clipped)``.
    """
    command = np.asarray(command, dtype=np.float64)
    tf = params.lag_time_constant
    if params.lag_mode == "none" or tf == 0.0:
        out = command
        clipped = np.zeros(command.shape[:-1], dtype=bool)
    else:
        a = np.exp(-dt / tf)
        if params.lag_mode == "exact":
            out = a * state.output + (1.0 - a) * command
            clipped = np.zeros(command.shape[:-1], dtype=bool)
        else:  # "paper", eq (15)
            raw = a * state.output + (command + a * state.previous_input) * (dt / (2.0 * tf))
            lim = np.asarray(params.limits)
            out = np.clip(raw, -lim, lim)
            clipped = np.any(out != raw, axis=-1)
    scale = np.asarray(params.limits)
    lagged = np.any(np.abs(out - command) > _LAG_TOL * scale, axis=-1)
    return out, LagState(out, command), lagged, clipped


def limit_steering(tau2, phi, dt: float, phi_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact steering-angle limit (erratum 16): clip tau2 to [-phi_max - phi, phi_max - phi]/dt.

    Since phi_dot = tau2 is held over the step, phi(t + dt) = phi + tau2 dt stays in
    [-phi_max, phi_max] (to rounding). Returns ``(tau2_clipped, limited)``.
    """
    tau2 = np.asarray(tau2, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    lo = (-phi_max - phi) / dt
    hi = (phi_max - phi) / dt
    out = np.minimum(np.maximum(tau2, lo), hi)
    return out, out != tau2


def actuate(
    command, lag: LagState, phi, dt: float, params: ActuatorParams | None = None
) -> tuple[np.ndarray, LagState, ActuatorReport]:
    """The whole chain: saturation (eq 13) -> lag (eq 15) -> steering limit (erratum 16).

    Args:
        command: ``(..., 2)`` commanded [tau1 (N), tau2 (rad/s)], finite.
        lag: the lag's state (see :func:`lag_init`).
        phi: ``(...,)`` current steering angles [rad].
        dt: control step [s].
        params: actuator parameters.

    Returns:
        ``(applied, new_lag, report)``: the input to hold over the next ``dt``, the lag's new
        state (its output before the steering limit, which is a plant constraint), and flags.
    """
    params = params or ActuatorParams()
    command = check_array(command, "command", CONTROL_DIM)
    check_positive("actuate", "dt", dt)
    sat, saturated = saturate(command, params.limits)
    lagged_cmd, new_lag, lagged, clipped = lag_step(lag, sat, dt, params)
    tau2, limited = limit_steering(lagged_cmd[..., 1], phi, dt, params.phi_max)
    applied = np.stack((lagged_cmd[..., 0], tau2), axis=-1)
    return applied, new_lag, ActuatorReport(saturated, lagged, clipped, limited)


def steering_torque(tau2, params: ActuatorParams | None = None):
    """Steering torque tau2' = tau2 / C [N m] for reports (paper section 2, Table 1's C)."""
    params = params or ActuatorParams()
    return np.asarray(tau2) / params.steering_damping
