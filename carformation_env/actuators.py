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

import functools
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
    lim = _check_limits(limits)
    return _saturate(command, lim, -lim)


_COLUMNS_FROM = 256
"""Command entries from which the actuator kernels work input by input (columns of the
``(..., 2)`` arrays): numpy then loops over the batch, not over pairs; below, whole arrays
(fewer numpy calls). The same operations on the same values either way."""


def _saturate(command: np.ndarray, lim: np.ndarray, neg_lim: np.ndarray):
    """Unchecked kernel of :func:`saturate` (``neg_lim = -lim``)."""
    if command.size >= _COLUMNS_FROM and command.ndim >= 2 and lim.shape == (2,):
        return _saturate_columns(command, lim, neg_lim)
    ratio = np.abs(command) / lim
    # max over the two inputs (exact in any order; a reduction over a length-2 axis is slow)
    rmax = np.maximum(ratio[..., 0], ratio[..., 1])
    rho = np.maximum(rmax, 1.0)
    saturated = rho > 1.0
    # min(max(x, lo), hi) is np.clip's definition, without its Python-level wrapper.
    scaled = np.maximum(command / rho[..., None], neg_lim)
    np.minimum(scaled, lim, out=scaled)
    at_limit = ratio == rmax[..., None]
    at_limit &= saturated[..., None]
    np.copyto(scaled, np.copysign(lim, command), where=at_limit)
    return scaled, saturated


def _saturate_columns(command: np.ndarray, lim: np.ndarray, neg_lim: np.ndarray):
    """:func:`_saturate` input by input (``lim`` of shape (2,)): eq (13), the same operations."""
    c0, c1 = command[..., 0], command[..., 1]
    r0 = np.abs(c0)
    np.divide(r0, lim[0], out=r0)  # |tau_k| / tau_k,max
    r1 = np.abs(c1)
    np.divide(r1, lim[1], out=r1)
    rmax = np.maximum(r0, r1)
    rho = np.maximum(rmax, 1.0)
    saturated = rho > 1.0
    scaled = np.empty(command.shape)
    if (rmax <= 1.0).all():
        # No command scaled: rho = 1 everywhere, U / 1 is U exactly and no entry is at_limit,
        # so only the clip to the limits is left (it still acts where |U| / lim rounded to 1).
        for k, ck in enumerate((c0, c1)):
            sk = np.maximum(ck, neg_lim[k])
            scaled[..., k] = np.minimum(sk, lim[k], out=sk)
        return scaled, saturated
    for k, (ck, rk) in enumerate(((c0, r0), (c1, r1))):
        sk = np.divide(ck, rho)  # U / rho, clipped to the limits (contiguous, then stored)
        np.maximum(sk, neg_lim[k], out=sk)
        np.minimum(sk, lim[k], out=sk)
        at_limit = rk == rmax
        at_limit &= saturated
        np.copyto(sk, np.copysign(lim[k], ck), where=at_limit)
        scaled[..., k] = sk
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
    return _lag_step(LagState(prev_out, prev_in), command, dt, params, *_limits_of(params))


@functools.lru_cache(maxsize=64)
def _limits_of(params: ActuatorParams) -> tuple[np.ndarray, np.ndarray]:
    """``(lim, -lim)`` float arrays of ``params.limits`` (read-only, built once per params)."""
    lim = np.asarray(params.limits, dtype=np.float64)
    neg = -lim
    lim.setflags(write=False)
    neg.setflags(write=False)
    return lim, neg


def _lag_step(state: LagState, command: np.ndarray, dt: float, params: ActuatorParams,
              lim: np.ndarray, neg_lim: np.ndarray):
    """Unchecked kernel of :func:`lag_step` (``lim``, ``neg_lim`` from :func:`_limits_of`)."""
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
    columns = raw.size >= _COLUMNS_FROM and raw.ndim >= 2 and lim.shape == (2,)
    # np.clip(raw, -lim, lim), as min(max(x, lo), hi)
    if columns:  # input by input (see _COLUMNS_FROM)
        out = np.empty(raw.shape)
        for k in (0, 1):
            ok = np.maximum(raw[..., k], neg_lim[k])
            out[..., k] = np.minimum(ok, lim[k], out=ok)
    else:
        out = np.maximum(raw, neg_lim)
        np.minimum(out, lim, out=out)
    # any over the two inputs, as element-wise ors (a reduction over a length-2 axis is slow)
    ne = out != raw
    clipped = ne[..., 0] | ne[..., 1]
    dev = np.abs(out - command)
    if columns:
        lagged = dev[..., 0] > _LAG_TOL * lim[0]
        lagged |= dev[..., 1] > _LAG_TOL * lim[1]
    else:
        big = dev > _LAG_TOL * lim
        lagged = big[..., 0] | big[..., 1]
    prev = command.copy() if command.shape == out.shape else np.broadcast_to(
        command, out.shape).copy()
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
    return _limit_steering(tau2, phi, dt, phi_max)


def _limit_steering(tau2, phi, dt: float, phi_max: float):
    """Unchecked kernel of :func:`limit_steering`."""
    lo = (-phi_max - phi) / dt
    hi = (phi_max - phi) / dt
    out = np.minimum(np.maximum(tau2, lo), hi)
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
    return _clamp_steering(state, phi_max)


def _clamp_steering(state: np.ndarray, phi_max: float, in_place: bool = False) -> np.ndarray:
    """Unchecked kernel of :func:`clamp_steering` (a float ``(..., 5)`` array, in a new array;
    ``in_place``: in ``state`` itself, for a caller's own fresh array)."""
    out = state if in_place else state.copy()
    # np.clip(phi, -phi_max, phi_max), written as its definition min(max(x, lo), hi).
    out[..., PHI] = np.minimum(np.maximum(state[..., PHI], -phi_max), phi_max)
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
    sat, saturated = saturate(command, params.limits)
    lagged_cmd, new_lag, lagged, clipped = lag_step(lag, sat, dt, params)
    tau2, limited = limit_steering(lagged_cmd[..., 1], phi, dt, params.phi_max)
    applied = lagged_cmd.copy()  # np.stack((tau1, tau2)); the lag's output stays its state
    applied[..., 1] = tau2
    return applied, new_lag, ActuatorReport(saturated, lagged, clipped, limited)


def _actuate(command: np.ndarray, lag: LagState, phi: np.ndarray, dt: float,
             params: ActuatorParams) -> tuple[np.ndarray, LagState, ActuatorReport]:
    """Unchecked kernel of :func:`actuate`: float arrays of matching shapes, as the world holds
    them (``command (..., 2)``, the lag's ``(..., 2)`` arrays, ``phi (...)``), dt > 0."""
    lim, neg_lim = _limits_of(params)
    sat, saturated = _saturate(command, lim, neg_lim)
    lagged_cmd, new_lag, lagged, clipped = _lag_step(lag, sat, dt, params, lim, neg_lim)
    tau2, limited = _limit_steering(lagged_cmd[..., 1], phi, dt, params.phi_max)
    applied = lagged_cmd.copy()  # the lag's output stays its state
    applied[..., 1] = tau2
    return applied, new_lag, ActuatorReport(saturated, lagged, clipped, limited)


def steering_torque(tau2, params: ActuatorParams | None = None):
    """Steering torque tau2' = tau2 / C [N m] for reports (paper section 2, Table 1's C)."""
    params = params or ActuatorParams()
    return np.asarray(tau2) / params.steering_damping
