"""Physical and actuator parameters, as frozen dataclasses with units.

Every field carries its unit, the paper's symbol and where the value comes from (Table 1 of the
paper unless said otherwise). Values are validated on construction: an impossible value raises a
``ValueError`` that names the field and the allowed range.

Where a default departs from the paper the comment cites the erratum of
``docs/model.md`` (numbered as in the project's model-and-errata spec).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

__all__ = [
    "VehicleParams",
    "ActuatorParams",
    "check_positive",
    "check_nonnegative",
    "replace_checked",
]


def check_positive(owner: str, name: str, value: float, *, allow_inf: bool = False) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number > 0 (or +inf, with
    ``allow_inf``, for limits that may be switched off)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise TypeError(f"{owner}.{name} must be a real number, got {type(value).__name__}")
    if allow_inf:
        if math.isnan(value) or value <= 0:
            raise ValueError(f"{owner}.{name} must be > 0 (inf allowed), got {value!r}")
    elif not math.isfinite(value) or value <= 0:
        raise ValueError(f"{owner}.{name} must be finite and > 0, got {value!r}")


def check_nonnegative(owner: str, name: str, value: float) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number >= 0."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise TypeError(f"{owner}.{name} must be a real number, got {type(value).__name__}")
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{owner}.{name} must be finite and >= 0, got {value!r}")


def replace_checked(obj: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` that names unknown fields in its error (the stdlib's does not)."""
    names = {f.name for f in dataclasses.fields(obj)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise TypeError(
            f"unknown {type(obj).__name__} field(s) {unknown}; allowed: {sorted(names)}"
        )
    return dataclasses.replace(obj, **changes)


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body parameters of one front-steer, front-drive car (the paper's bike model).

    The centre ``c`` lies midway between the axles: front contact at ``+wheelbase/2`` along the
    body axis, rear contact at ``-wheelbase/2`` (erratum 1).
    """

    mass: float = 6.0
    """M [kg], Table 1."""
    inertia: float = 0.065
    """I [kg m^2], yaw inertia about the centre c, Table 1 (= M(d^2 + w^2)/12 for 0.3 x 0.2 m)."""
    wheelbase: float = 0.3
    """l [m], axle-to-axle distance. Default d = 0.3 m (erratum 1: Table 1 and the Appendix's W
    use a wheelbase of d); 0.6 m (= 2d) is the literal reading of eq (1)."""
    length: float = 0.3
    """d [m], body length (Table 1); used for drawing and body-overlap checks."""
    width: float = 0.2
    """w [m], body width (Table 1); used for drawing and body-overlap checks."""
    model: str = "dynamic_car"
    """The vehicle model (:mod:`carformation_env.vehicles`): its reduced dynamics, the
    controller's linearization and the measured acceleration. ``"dynamic_car"`` (default): the
    paper's rigid body (docs/model.md); ``"kinematic_bicycle"``: no inertia, tau1 / M is the
    centre's longitudinal acceleration (docs/model.md, "The kinematic bicycle"). The name is
    checked against the registry by :class:`carformation_env.scenario.Scenario`."""

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "wheelbase", "length", "width"):
            check_positive("VehicleParams", name, getattr(self, name))
        if not isinstance(self.model, str):
            raise ValueError(f"VehicleParams.model must be a vehicle model name (a string), "
                             f"got {self.model!r}")

    @property
    def c_n(self) -> float:
        """c_n = M/4 + I/l^2 [kg], the lateral inertia coefficient of spec section 3."""
        return self.mass / 4.0 + self.inertia / self.wheelbase**2


LagMode = Literal["exact", "paper", "none"]


@dataclass(frozen=True)
class ActuatorParams:
    """Actuator limits and lag (paper section 4, eq 12-16; spec section 4).

    Units (spec section 4): the driving input tau1 = F1 is a force in N at the front wheel; the
    steering input tau2 = phi_dot is a steering rate in rad/s. The steering torque reported for
    metrics is tau2 / C with C the steering damping coefficient.
    """

    tau1_max: float = 1.0
    """tau1max [N], eq (12), Table 1 ("1 N.m" in the paper: the input is F1 = tau1'/r_w)."""
    tau2_max: float = 1.0
    """tau2max [rad/s], eq (12), Table 1 (the input is phi_dot = C_s tau2')."""
    phi_max: float = math.radians(60.0)
    """phi_max [rad], steering-angle limit (Table 1: 60 deg). Enforced by the exact tau2 clip
    (erratum 16), not the paper's eq (16) freeze."""
    lag_time_constant: float = 0.1
    """tau_f [s], time constant of the first-order lag 1/(tau_f s + 1), eq (14). Table 1 gives
    none; 0.1 s is the spec's checked default (section 6). 0 disables the lag."""
    lag_mode: LagMode = "exact"
    """"exact": zero-order-hold discretisation tau_f <- e^-a tau_f + (1 - e^-a) tau, a = dt/tau_f;
    "paper": eq (15) as printed (trapezoidal input), clipped to the limits (erratum 15);
    "none": no lag."""
    steering_damping: float = 0.5
    """C [-], Table 1 steering damper: steering torque = tau2 / C, for reports only."""

    def __post_init__(self) -> None:
        check_positive("ActuatorParams", "tau1_max", self.tau1_max)
        check_positive("ActuatorParams", "tau2_max", self.tau2_max)
        check_positive("ActuatorParams", "phi_max", self.phi_max)
        if self.phi_max >= math.pi / 2:
            raise ValueError(
                f"ActuatorParams.phi_max must be < pi/2 rad (90 deg), got {self.phi_max!r}"
            )
        check_nonnegative("ActuatorParams", "lag_time_constant", self.lag_time_constant)
        if self.lag_mode not in ("exact", "paper", "none"):
            raise ValueError(
                f"ActuatorParams.lag_mode must be one of 'exact', 'paper', 'none', "
                f"got {self.lag_mode!r}"
            )
        check_positive("ActuatorParams", "steering_damping", self.steering_damping)

    @property
    def limits(self) -> tuple[float, float]:
        """(tau1max, tau2max) in (N, rad/s)."""
        return (self.tau1_max, self.tau2_max)
