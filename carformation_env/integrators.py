"""Fixed-step integrators with the control held over the step (zero-order hold).

``step(state, control, dt, params)`` advances reduced states ``(..., 5)`` under inputs
``(..., 2)`` held constant over ``dt``. RK4 is the default: on the reduced form it keeps the
nonholonomic constraints exactly (they hold by construction) and closes the work balance
dT/dt = tau1 u to integrator accuracy. Euler is available to reproduce the paper's scheme
(the paper steps Euler at dt = 0.05 s; over the 40 s run of the work-balance test it leaves a
1.2 J work-balance error against 7e-9 J for RK4, see docs/model.md section 5).

The integrators are generic: any ``deriv(state, control, params) -> d_state`` works, e.g.
:func:`carformation_env.dynamics.full_derivative` for the paper's 7-state form.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np

from carformation_env.dynamics import (
    CONTROL_DIM,
    REDUCED_DIM,
    check_array,
)
from carformation_env.params import VehicleParams, check_positive
from carformation_env.vehicles import get_model

__all__ = ["rk4", "euler", "integrate", "step", "Method", "METHODS"]

Method = Literal["rk4", "euler"]
METHODS: tuple[str, ...] = ("rk4", "euler")
Derivative = Callable[[np.ndarray, np.ndarray, VehicleParams], np.ndarray]


def rk4(deriv: Derivative, state, control, dt: float, params: VehicleParams) -> np.ndarray:
    """One classical Runge-Kutta 4 step of ``deriv`` with ``control`` held over ``dt``."""
    k1 = deriv(state, control, params)
    k2 = deriv(state + (0.5 * dt) * k1, control, params)
    k3 = deriv(state + (0.5 * dt) * k2, control, params)
    k4 = deriv(state + dt * k3, control, params)
    return state + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def euler(deriv: Derivative, state, control, dt: float, params: VehicleParams) -> np.ndarray:
    """One explicit Euler step of ``deriv`` with ``control`` held over ``dt``."""
    return state + dt * deriv(state, control, params)


_SCHEMES = {"rk4": rk4, "euler": euler}


def integrate(
    deriv: Derivative,
    state,
    control,
    dt: float,
    params: VehicleParams,
    *,
    method: Method = "rk4",
    substeps: int = 1,
) -> np.ndarray:
    """Advance ``state`` by ``dt`` with ``substeps`` equal steps of ``method``; control held.

    Unchecked: ``state`` and ``control`` must already be float arrays of matching batch shape.
    """
    scheme = _SCHEMES[method]
    h = dt / substeps
    for _ in range(substeps):
        state = scheme(deriv, state, control, h, params)
    return state


def step(
    state,
    control,
    dt: float,
    params: VehicleParams | None = None,
    *,
    method: Method = "rk4",
    substeps: int = 1,
) -> np.ndarray:
    """Advance reduced states ``(..., 5)`` by ``dt`` seconds under inputs ``(..., 2)``.

    Args:
        state: ``(..., 5)`` reduced states ``[x, y, theta, phi, u]``.
        control: ``(..., 2)`` inputs ``[tau1 (N), tau2 (rad/s)]``, held over the step.
        dt: step length [s], > 0.
        params: vehicle parameters (default: Table 1); ``params.model`` selects the vehicle
            model's derivative (:mod:`carformation_env.vehicles`).
        method: ``"rk4"`` (default) or ``"euler"``.
        substeps: number of equal sub-steps (>= 1), the control held over all of them.

    Raises:
        ValueError: naming the argument, for wrong shapes, non-finite values, ``dt <= 0``,
            an unknown ``method``, ``substeps < 1`` or an unknown ``params.model``.
    """
    params = params or VehicleParams()
    state = check_array(state, "state", REDUCED_DIM)
    control = check_array(control, "control", CONTROL_DIM)
    check_positive("step", "dt", float(dt) if isinstance(dt, np.floating | np.integer) else dt)
    if not isinstance(method, str) or method not in _SCHEMES:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if (isinstance(substeps, bool) or not isinstance(substeps, int | np.integer)
            or substeps < 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    try:
        np.broadcast_shapes(state.shape[:-1], control.shape[:-1])
    except ValueError:
        raise ValueError(
            f"state batch shape {state.shape[:-1]} and control batch shape "
            f"{control.shape[:-1]} do not broadcast"
        ) from None
    return integrate(get_model(params.model).derivative, state, control, dt, params,
                     method=method, substeps=int(substeps))
