"""Actuator model (paper section 4, eq 12-16; spec section 4), as pure array functions.

The chain applied every control step, in this order::

    command U = [tau1, tau2]              (..., 2)  from a controller or a policy
      -> saturate: U / rho                 eq (13), rho = max(|tau1|/tau1max, |tau2|/tau2max, 1)
      -> lag: first-order 1/(tau_f s + 1)  eq (14)-(15), exact hold form by default (erratum 15)
      -> steering limit: clip tau2 so that |phi + tau2 dt| <= phi_max   (erratum 16)
      -> plant (held over dt), e.g. integrators.step
      -> clamp_steering: clip phi of the new state to [-phi_max, phi_max] (removes the few-ulp
         rounding excess that phi + tau2 dt can carry through the integrator)

Every stage returns, per robot, a boolean saying whether it acted, for metrics and ``info``.
The lag has state (its output and, for the paper's eq (15), the previous input), carried in
:class:`LagState`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from carformation_env.dynamics import CONTROL_DIM, PHI, REDUCED_DIM, check_array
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
    "clamp_steering",
    "saturate_unchecked",
    "lag_step_unchecked",
    "limit_steering_unchecked",
    "actuate_unchecked",
    "clamp_steering_unchecked",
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


def _check_limits(limits) -> np.ndarray:
    lim = np.asarray(limits, dtype=np.float64)
    if lim.shape != (CONTROL_DIM,):
        raise ValueError(f"limits must be (tau1max, tau2max), got shape {lim.shape}")
    if not (np.isfinite(lim).all() and (lim > 0).all()):
        raise ValueError(f"limits must be finite and > 0, got {tuple(lim.tolist())}")
    return lim


def _check_dt(owner: str, dt: float) -> None:
    if isinstance(dt, np.floating | np.integer):
        dt = float(dt)
    check_positive(owner, "dt", dt)


def saturate(command, limits) -> tuple[np.ndarray, np.ndarray]:
    """Common scaling of eq (13): ``U_s = U / rho`` keeps the direction of U.

    The component that sets rho is set to exactly ``sign * limit`` (the literal eq (13)) and the
    other is clipped to its limit, so ``|U_s| <= limits`` holds exactly, not only to rounding
    (``U / rho`` alone can exceed a limit by one ulp).

    Args:
        command: ``(..., 2)`` finite commands [tau1, tau2].
        limits: (tau1max, tau2max), each finite and > 0.

    Returns:
        ``(U_s, saturated)``: scaled commands ``(..., 2)`` and flags ``(...,)`` where rho > 1.

    Raises:
        ValueError: naming ``command`` or ``limits``.
    """
    command = check_array(command, "command", CONTROL_DIM)
    return saturate_unchecked(command, _check_limits(limits))


def saturate_unchecked(command: np.ndarray, lim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`saturate` without the checks: ``command`` a finite float ``(..., 2)`` array,
    ``lim`` the float ``(2,)`` limits (> 0)."""
    ratio = np.abs(command) / lim  # |tau_k| / tau_k,max
    rmax = ratio.max(axis=-1)
    rho = np.maximum(rmax, 1.0)  # eq (13)
    saturated = rho > 1.0
    scaled = np.clip(command / rho[..., None], -lim, lim)
    at_limit = (ratio == rmax[..., None]) & saturated[..., None]
    scaled = np.where(at_limit, np.copysign(lim, command), scaled)
    return scaled, saturated


def lag_init(command) -> LagState:
    """A lag at rest at ``command`` (the filter's output and previous input both equal it)."""
    command = np.array(command, dtype=np.float64)
    return LagState(command.copy(), command.copy())


def lag_step(
    state: LagState, command, dt: float, params: ActuatorParams
) -> tuple[np.ndarray, LagState, np.ndarray, np.ndarray]:
    """Advance the actuator lag by one step of ``dt`` with input ``command`` (..., 2).

    With ``a = e^(-dt/tau_f)``:
    ``lag_mode="exact"``: tau_f <- a tau_f + (1 - a) tau (the exact response to an input held
    over the step; a convex combination, so within the limits whenever its inputs are).
    ``lag_mode="paper"``: eq (15) as printed, tau_f(t+1) = tau_f(t) a +
    (tau(t+1) + tau(t) a) dt / (2 tau_f); its DC gain (h/2) coth(h/2), h = dt/tau_f, exceeds 1
    (erratum 15). ``lag_mode="none"`` or tau_f = 0: no lag.
    In every mode the output is clipped to the limits; ``clipped`` says where that changed it
    (in "exact" and "none" only for a lag state or command outside the limits).

    Returns:
        ``(output, new_state, lagged, clipped)``; the flags are ``(...,)`` booleans.

    Raises:
        ValueError: naming ``command``, ``state`` or ``dt``.
    """
    command = check_array(command, "command", CONTROL_DIM)
    _check_dt("lag_step", dt)
    return lag_step_unchecked(_check_lag(state, command), command, dt, params)


def _check_lag(state: LagState, command: np.ndarray) -> LagState:
    """The lag state as float arrays, or raise naming the field that is bad or does not
    broadcast with ``command``."""
    prev_out = check_array(state.output, "state.output", CONTROL_DIM)
    prev_in = check_array(state.previous_input, "state.previous_input", CONTROL_DIM)
    for name, arr in (("state.output", prev_out), ("state.previous_input", prev_in)):
        try:
            np.broadcast_shapes(arr.shape, command.shape)
        except ValueError:
            raise ValueError(
                f"lag {name} shape {arr.shape} does not broadcast with command shape "
                f"{command.shape}"
            ) from None
    return LagState(prev_out, prev_in)


def lag_step_unchecked(state: LagState, command: np.ndarray, dt: float, params: ActuatorParams):
    """:func:`lag_step` without the checks (float arrays of broadcasting shapes, dt > 0)."""
    lim = np.asarray(params.limits, dtype=np.float64)
    prev_out = state.output
    tf = params.lag_time_constant
    if params.lag_mode == "none" or tf == 0.0:
        raw = command
    else:
        a = math.exp(-dt / tf)
        if params.lag_mode == "exact":
            raw = a * prev_out + (1.0 - a) * command
        else:  # "paper", eq (15)
            h = dt / (2.0 * tf)
            if math.isinf(h):
                # tau_f so small (subnormal) that dt / (2 tau_f) overflows: a = 0 and the gain is
                # infinite, so the output is +-inf along the command (clipped to the limits
                # below) and 0 where the command is 0 (the limit of a h -> 0; 0 * inf is NaN).
                raw = a * prev_out + np.where(command != 0.0, np.copysign(np.inf, command),
                                              0.0)
            else:
                raw = a * prev_out + (command + a * state.previous_input) * h
    out = np.clip(raw, -lim, lim)
    clipped = (out != raw).any(axis=-1)
    lagged = (np.abs(out - command) > _LAG_TOL * lim).any(axis=-1)
    prev = np.broadcast_to(command, out.shape).copy()
    return out, LagState(out, prev), lagged, clipped


def limit_steering(tau2, phi, dt: float, phi_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact steering-angle limit (erratum 16): clip tau2 to [-phi_max - phi, phi_max - phi]/dt.

    Since phi_dot = tau2 is held over the step, phi(t + dt) = phi + tau2 dt stays in
    [-phi_max, phi_max] up to a few ulps of rounding in the integrator; :func:`clamp_steering`
    removes those. For |phi| <= phi_max the clip only moves tau2 towards 0, so |tau2| never grows.
    Returns ``(tau2_clipped, limited)``.

    Raises:
        ValueError: naming ``tau2``, ``phi``, ``dt`` or ``phi_max``.
    """
    tau2 = np.asarray(tau2, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    for name, arr in (("tau2", tau2), ("phi", phi)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} must be finite (no NaN or inf)")
    _check_dt("limit_steering", dt)
    _check_phi_max(phi_max)
    return limit_steering_unchecked(tau2, phi, dt, phi_max)


def limit_steering_unchecked(tau2, phi, dt: float, phi_max: float):
    """:func:`limit_steering` without the checks (finite float arrays, dt > 0)."""
    lo = (-phi_max - phi) / dt
    hi = (phi_max - phi) / dt
    out = np.clip(tau2, lo, hi)
    return out, out != tau2


def _check_phi_max(phi_max: float) -> None:
    if isinstance(phi_max, np.floating | np.integer):
        phi_max = float(phi_max)
    check_positive("steering limit", "phi_max", phi_max)
    if phi_max >= math.pi / 2:
        raise ValueError(f"phi_max must be < pi/2 rad (90 deg), got {phi_max!r}")


def clamp_steering(state, phi_max: float) -> np.ndarray:
    """Reduced states ``(..., 5)`` with phi clipped to [-phi_max, phi_max] (erratum 16).

    Call it on the plant state after each integrator step. With tau2 from
    :func:`limit_steering` the integrated phi = phi + tau2 dt can exceed phi_max by a few ulps
    (rounding in the RK4 stages and in the substeps); this removes exactly that, so
    ``|phi| <= phi_max`` holds exactly. A clipped phi keeps the state physical: the reduced form
    satisfies the nonholonomic constraints for any phi. Returns a new array.

    Raises:
        ValueError: naming ``state`` or ``phi_max``.
    """
    state = check_array(state, "state", REDUCED_DIM)
    _check_phi_max(phi_max)
    return clamp_steering_unchecked(state, phi_max)


def clamp_steering_unchecked(state: np.ndarray, phi_max: float) -> np.ndarray:
    """:func:`clamp_steering` without the checks (a float ``(..., 5)`` array; a new array)."""
    out = state.copy()
    out[..., PHI] = np.clip(state[..., PHI], -phi_max, phi_max)
    return out


def actuate(
    command, lag: LagState, phi, dt: float, params: ActuatorParams | None = None
) -> tuple[np.ndarray, LagState, ActuatorReport]:
    """The whole chain: saturation (eq 13) -> lag (eq 15) -> steering limit (erratum 16).

    Args:
        command: ``(..., 2)`` commanded [tau1 (N), tau2 (rad/s)], finite.
        lag: the lag's state (see :func:`lag_init`).
        phi: ``(...,)`` current steering angles [rad], broadcastable to the command's batch
            shape.
        dt: control step [s].
        params: actuator parameters.

    Returns:
        ``(applied, new_lag, report)``: the input to hold over the next ``dt``, the lag's new
        state (its output before the steering limit, which is a plant constraint), and flags.
    """
    params = params or ActuatorParams()
    command = check_array(command, "command", CONTROL_DIM)
    _check_dt("actuate", dt)
    phi = np.asarray(phi, dtype=np.float64)
    if not np.isfinite(phi).all():
        raise ValueError("phi must be finite (no NaN or inf)")
    try:
        ok = np.broadcast_shapes(phi.shape, command.shape[:-1]) == command.shape[:-1]
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(
            f"phi shape {phi.shape} must broadcast to the command batch shape "
            f"{command.shape[:-1]}"
        )
    return actuate_unchecked(command, _check_lag(lag, command), phi, dt, params)


def actuate_unchecked(command: np.ndarray, lag: LagState, phi: np.ndarray, dt: float,
                      params: ActuatorParams) -> tuple[np.ndarray, LagState, ActuatorReport]:
    """:func:`actuate` without the checks: finite float arrays of matching shapes, as the world
    holds them (``command (..., 2)``, the lag's ``(..., 2)`` arrays, ``phi (...)``), dt > 0."""
    sat, saturated = saturate_unchecked(command, np.asarray(params.limits, dtype=np.float64))
    lagged_cmd, new_lag, lagged, clipped = lag_step_unchecked(lag, sat, dt, params)
    tau2, limited = limit_steering_unchecked(lagged_cmd[..., 1], phi, dt, params.phi_max)
    applied = lagged_cmd.copy()  # the lag's output stays its state
    applied[..., 1] = tau2
    return applied, new_lag, ActuatorReport(saturated, lagged, clipped, limited)


def steering_torque(tau2, params: ActuatorParams | None = None):
    """Steering torque tau2' = tau2 / C [N m] for reports (paper section 2, Table 1's C)."""
    params = params or ActuatorParams()
    return np.asarray(tau2) / params.steering_damping
