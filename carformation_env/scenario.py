"""``Scenario``: a frozen, validated description of one run, with a dict round trip.

A scenario says what is simulated (robots, formations, leader path, obstacles, parameter preset,
time step, duration, vehicle and actuator parameters, integrator, initial perturbation, and the
evaluation suite's additions to the paper: the vehicle parameters the controller assumes, which
may differ from the true ones, and noise on what each follower measures of its predecessor); how
it is exposed to learners (which robots are agents, rewards) belongs to the environment's config.

``Scenario.from_dict(d)`` accepts the nested plain-data dict produced by ``to_dict()`` (so JSON or
YAML files work); unknown keys raise ``ValueError`` naming the key and listing the allowed ones,
invalid values raise naming the field. :func:`paper_scenario` is the paper's seven-robot run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from carformation_env import obstacles
from carformation_env.control.formations import formation_names
from carformation_env.control.paths import PathSpec
from carformation_env.integrators import METHODS
from carformation_env.params import ActuatorParams, VehicleParams
from carformation_env.presets import PRESET_NAMES, get_preset
from carformation_env.vehicles import get_model

__all__ = [
    "ObstacleSpec",
    "RandomObstacleSpec",
    "PerturbationSpec",
    "SensorNoiseSpec",
    "Scenario",
    "paper_scenario",
]


def to_plain(value: Any) -> Any:
    """``value`` as plain data for the ``from_dict`` builders: numpy scalars and arrays become
    Python numbers and lists, the package's parameter dataclasses (``VehicleParams``,
    ``ObstacleSpec``, ``PathSpec``, ...) their dicts, mappings and sequences are converted
    item by item. Anything else is returned as is (and validated by the builder)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        d = value.to_dict() if hasattr(value, "to_dict") else {
            f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
        return to_plain(d)
    if isinstance(value, Mapping):
        return {k: to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(to_plain(v) for v in value)
    return value


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


def _real(owner: str, name: str, v, *, positive=False, nonneg=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{owner}.{name} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"{owner}.{name} must be finite, got {v!r}")
    if positive and v <= 0:
        raise ValueError(f"{owner}.{name} must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ValueError(f"{owner}.{name} must be >= 0, got {v!r}")
    return v


def _tuple(owner: str, name: str, v, length: int, **kw) -> tuple[float, ...]:
    try:
        items = tuple(v)
    except TypeError:
        raise ValueError(f"{owner}.{name} must be a sequence of {length} numbers, got {v!r}") \
            from None
    if len(items) != length:
        raise ValueError(f"{owner}.{name} must have {length} numbers, got {v!r}")
    return tuple(_real(owner, name, a, **kw) for a in items)


def _check_keys(cls, d, what: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{what} must be a dict, got {type(d).__name__}")
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(d) - set(allowed), key=str)
    if unknown:
        raise ValueError(f"unknown {what} key(s) {unknown}; allowed: {allowed}")


def _simple_from_dict(cls, d, what):
    _check_keys(cls, d, what)
    return cls(**d)


@dataclass(frozen=True)
class ObstacleSpec:
    """An obstacle of one of the kinds of :mod:`carformation_env.obstacles` (a circle, or an
    oriented rectangle, e.g. a wall): static, at constant velocity, or moving along a path (its
    orientation stays fixed)."""

    position: tuple[float, float] = (0.0, 0.0)
    """[m], centre at t = 0 (ignored when ``path`` is given)."""
    radius: float | None = None
    """[m], a circle's radius, > 0 (default 0.3); not given for other kinds."""
    velocity: tuple[float, float] = (0.0, 0.0)
    """[m/s], constant velocity (ignored when ``path`` is given)."""
    path: PathSpec | None = None
    """If given, the centre follows this path (position and velocity from it)."""
    shape: str = "circle"
    """The kind, one of ``obstacles.KINDS``: "circle" (``radius``) or "rectangle" (``size``,
    ``angle``)."""
    size: tuple[float, float] | None = None
    """[m], a rectangle's (length, width) along its own axes, both > 0 (a wall: a long thin
    one); not given for circles."""
    angle: float = 0.0
    """[rad], a rectangle's orientation: its length axis from the world's x axis (0 for
    circles)."""

    def __post_init__(self) -> None:
        o = "ObstacleSpec"
        _set(self, "position", _tuple(o, "position", self.position, 2))
        _set(self, "velocity", _tuple(o, "velocity", self.velocity, 2))
        kind = self.shape
        obstacles.kind_code(kind)  # ValueError naming the kinds
        given = {"radius": self.radius is not None, "size": self.size is not None,
                 "angle": self.angle != 0.0}
        allowed = obstacles.PARAMETERS[kind]
        for name, was_given in given.items():
            if was_given and name not in allowed:
                raise ValueError(f"{o}.{name} does not apply to a {kind} (its parameters: "
                                 f"{list(allowed)}), got {getattr(self, name)!r}")
        if "radius" in allowed:
            _set(self, "radius", _real(o, "radius", 0.3 if self.radius is None else self.radius,
                                       positive=True))
        if "size" in allowed:
            if self.size is None:
                raise ValueError(f"{o}.size (length, width) [m] is required for a {kind}")
            _set(self, "size", _tuple(o, "size", self.size, 2, positive=True))
        _set(self, "angle", _real(o, "angle", self.angle))
        if self.path is not None and not isinstance(self.path, PathSpec):
            raise ValueError(f"{o}.path must be a PathSpec or None, got {self.path!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data dict (a circle's as before kinds existed: no ``shape`` key)."""
        d: dict[str, Any] = {"position": list(self.position)}
        if self.shape != "circle":
            d["shape"] = self.shape
        for name in obstacles.PARAMETERS[self.shape]:
            v = getattr(self, name)
            d[name] = list(v) if isinstance(v, tuple) else v
        d["velocity"] = list(self.velocity)
        d["path"] = None if self.path is None else self.path.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ObstacleSpec:
        """From a dict; unknown keys raise ``ValueError``."""
        _check_keys(cls, d, "obstacle")
        kw = dict(d)
        if kw.get("path") is not None:
            kw["path"] = PathSpec.from_dict(kw["path"])
        return cls(**kw)


@dataclass(frozen=True)
class RandomObstacleSpec:
    """Obstacles drawn at reset from the environment's ``np.random.Generator``."""

    count: int = 3
    """Number of obstacles, >= 0."""
    region: tuple[float, float, float, float] = (5.0, 30.0, -4.0, 4.0)
    """[m], (x_min, x_max, y_min, y_max) of the centres at t = 0."""
    radius_range: tuple[float, float] = (0.2, 0.4)
    """[m], radius drawn uniformly in [min, max]."""
    speed_range: tuple[float, float] = (0.0, 0.0)
    """[m/s], speed drawn uniformly in [min, max], heading uniformly in [0, 2 pi)."""
    min_start_clearance: float = 1.0
    """[m], minimum clearance from every robot's starting position (rejection sampling)."""

    def __post_init__(self) -> None:
        o = "RandomObstacleSpec"
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 0:
            raise ValueError(f"{o}.count must be an integer >= 0, got {self.count!r}")
        r = _tuple(o, "region", self.region, 4)
        if r[1] <= r[0] or r[3] <= r[2]:
            raise ValueError(f"{o}.region must have x_min < x_max and y_min < y_max, got {r}")
        _set(self, "region", r)
        rr = _tuple(o, "radius_range", self.radius_range, 2, positive=True)
        sr = _tuple(o, "speed_range", self.speed_range, 2, nonneg=True)
        for name, v in (("radius_range", rr), ("speed_range", sr)):
            if v[1] < v[0]:
                raise ValueError(f"{o}.{name} must have min <= max, got {v}")
        _set(self, "radius_range", rr)
        _set(self, "speed_range", sr)
        _set(self, "min_start_clearance",
             _real(o, "min_start_clearance", self.min_start_clearance, nonneg=True))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data dict."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True)
class PerturbationSpec:
    """Initial perturbation of the followers (uniform, independent per robot and axis)."""

    position: float = 0.0
    """[m], each follower's x and y offset drawn in [-position, position]."""
    heading: float = 0.0
    """[rad], each follower's body angle offset drawn in [-heading, heading]."""

    def __post_init__(self) -> None:
        _set(self, "position", _real("PerturbationSpec", "position", self.position, nonneg=True))
        _set(self, "heading", _real("PerturbationSpec", "heading", self.heading, nonneg=True))
        if self.heading >= math.pi / 2:
            raise ValueError(f"PerturbationSpec.heading must be < pi/2, got {self.heading!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data dict."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SensorNoiseSpec:
    """Additive Gaussian noise on what each follower measures of its predecessor (not in the
    paper; an addition for the evaluation suite).

    At every call of :func:`carformation_env.world.scripted_command`, each follower's measurement
    of its predecessor's centre position, heading, centre velocity and measured acceleration gets
    independent zero-mean Gaussian noise with these standard deviations, drawn from the
    environment's ``np.random.Generator`` (one ``standard_normal((N, 7))`` draw per environment
    and call; the leader's row is not used). The controller builds the slot and its feed-forward
    from the noisy measurement; the plant, the collision reports and the formation error stay
    exact. All zeros means no noise (and no draws).
    """

    position: float = 0.0
    """[m], std of each of the x and y components of the predecessor's measured position."""
    velocity: float = 0.0
    """[m/s], std of each component of the predecessor's measured velocity."""
    heading: float = 0.0
    """[rad], std of the predecessor's measured heading theta."""
    acceleration: float = 0.0
    """[m/s^2], std of each component of the predecessor's measured acceleration (the
    feed-forward of the slot's desired acceleration)."""

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "heading", "acceleration"):
            _set(self, name, _real("SensorNoiseSpec", name, getattr(self, name), nonneg=True))

    @property
    def active(self) -> bool:
        """True if any standard deviation is > 0."""
        return any(v > 0 for v in (self.position, self.velocity, self.heading,
                                   self.acceleration))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data dict."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Scenario:
    """One run: robots, formations, leader path, obstacles, parameters, timing."""

    name: str = "custom"
    """Free-form label."""
    n_robots: int = 7
    """N, number of robots including the leader (robot 0), >= 2."""
    formations: tuple[str, ...] = ("arrowhead", "double_line", "convoy")
    """Registered formation names, ordered loosest to tightest: the switching levels (section 7).
    The preset's switching thresholds must have at least ``len(formations) - 1`` entries."""
    initial_formation: str = "arrowhead"
    """Formation at reset (one of ``formations``); robots start in its slots."""
    leader_path: PathSpec = field(default_factory=PathSpec)
    """The leader's desired path (default: 0.5 m/s along +x from the origin)."""
    obstacles: tuple[ObstacleSpec, ...] = ()
    """Fixed obstacles."""
    random_obstacles: RandomObstacleSpec | None = None
    """Extra obstacles drawn at reset from the passed generator (None: none)."""
    preset: str = "paper-calibrated"
    """Parameter preset (see :mod:`carformation_env.presets`)."""
    dt: float = 0.05
    """[s], control and integration step (Table 1)."""
    duration: float = 70.0
    """[s], run length (the formation needs 65-70 s to settle after the obstacles, spec 6-7)."""
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    """Rigid-body parameters of every robot: the true ones, used by the dynamics (the plant),
    the body-overlap checks and the observations."""
    controller_vehicle: VehicleParams | None = None
    """The vehicle parameters the scripted controller assumes (model mismatch; not in the
    paper): the feedback linearization of eq (10) (and the ``"acceleration"`` action mode's), the
    predecessors' measured accelerations computed from state and applied input, and the field's
    force-to-acceleration 1/M of eq (21). None: the true ``vehicle`` (no mismatch)."""
    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    """Actuator limits and lag."""
    integrator: str = "rk4"
    """``"rk4"`` (default) or ``"euler"`` (the paper's)."""
    substeps: int = 1
    """Integrator sub-steps per dt (control held), >= 1."""
    perturbation: PerturbationSpec = field(default_factory=PerturbationSpec)
    """Initial perturbation of the followers."""
    schedule: tuple[tuple[float, str], ...] = ()
    """Forced formation changes ((time [s], formation name), ...), sorted by time. When non-empty
    it replaces the automatic switching."""
    sensor_noise: SensorNoiseSpec | None = None
    """Noise on each follower's measurement of its predecessor (not in the paper; see
    :class:`SensorNoiseSpec`). None (or all zeros): exact measurements. When active,
    ``world.scripted_command`` needs the environment's generator (``rng=``)."""

    def __post_init__(self) -> None:
        o = "Scenario"
        if not isinstance(self.name, str):
            raise ValueError(f"{o}.name must be a string, got {self.name!r}")
        if isinstance(self.n_robots, bool) or not isinstance(self.n_robots, int) \
                or self.n_robots < 2:
            raise ValueError(f"{o}.n_robots must be an integer >= 2, got {self.n_robots!r}")
        if isinstance(self.formations, str):
            raise ValueError(f"{o}.formations must be a sequence of names, got a string")
        forms = tuple(self.formations)
        known = formation_names()
        if not forms:
            raise ValueError(f"{o}.formations must name at least one formation")
        for f in forms:
            if f not in known:
                raise ValueError(f"{o}.formations: unknown formation {f!r}; registered: "
                                 f"{list(known)}")
        if len(set(forms)) != len(forms):
            raise ValueError(f"{o}.formations must not repeat names, got {forms}")
        _set(self, "formations", forms)
        if self.initial_formation not in forms:
            raise ValueError(f"{o}.initial_formation {self.initial_formation!r} must be one of "
                             f"formations {list(forms)}")
        if not isinstance(self.leader_path, PathSpec):
            raise ValueError(f"{o}.leader_path must be a PathSpec, got {self.leader_path!r}")
        obs = tuple(self.obstacles)
        if not all(isinstance(ob, ObstacleSpec) for ob in obs):
            raise ValueError(f"{o}.obstacles must be ObstacleSpec instances")
        _set(self, "obstacles", obs)
        if self.random_obstacles is not None and not isinstance(self.random_obstacles,
                                                                RandomObstacleSpec):
            raise ValueError(f"{o}.random_obstacles must be a RandomObstacleSpec or None")
        if self.preset not in PRESET_NAMES:
            raise ValueError(f"{o}.preset: unknown preset {self.preset!r}; allowed: "
                             f"{list(PRESET_NAMES)}")
        n_th = len(get_preset(self.preset).switching.thresholds)
        if len(forms) - 1 > n_th:
            raise ValueError(f"{o}.formations: {len(forms)} levels need {len(forms) - 1} "
                             f"switching thresholds, preset {self.preset!r} has {n_th}")
        _set(self, "dt", _real(o, "dt", self.dt, positive=True))
        _set(self, "duration", _real(o, "duration", self.duration, positive=True))
        if self.dt > self.duration:
            raise ValueError(f"{o}.dt ({self.dt} s) must not exceed {o}.duration "
                             f"({self.duration} s)")
        if not isinstance(self.vehicle, VehicleParams):
            raise ValueError(f"{o}.vehicle must be a VehicleParams")
        if self.controller_vehicle is not None and not isinstance(self.controller_vehicle,
                                                                  VehicleParams):
            raise ValueError(f"{o}.controller_vehicle must be a VehicleParams or None, got "
                             f"{self.controller_vehicle!r}")
        for nm in ("vehicle", "controller_vehicle"):
            veh = getattr(self, nm)
            if veh is not None:
                try:
                    get_model(veh.model)
                except ValueError as exc:
                    raise ValueError(f"{o}.{nm}.model: {exc}") from None
        if self.sensor_noise is not None and not isinstance(self.sensor_noise, SensorNoiseSpec):
            raise ValueError(f"{o}.sensor_noise must be a SensorNoiseSpec or None, got "
                             f"{self.sensor_noise!r}")
        if not isinstance(self.actuator, ActuatorParams):
            raise ValueError(f"{o}.actuator must be an ActuatorParams")
        if self.integrator not in METHODS:
            raise ValueError(f"{o}.integrator must be one of {list(METHODS)}, "
                             f"got {self.integrator!r}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) \
                or self.substeps < 1:
            raise ValueError(f"{o}.substeps must be an integer >= 1, got {self.substeps!r}")
        if not isinstance(self.perturbation, PerturbationSpec):
            raise ValueError(f"{o}.perturbation must be a PerturbationSpec")
        sched = []
        for entry in self.schedule:
            try:
                t, nm = entry
            except (TypeError, ValueError):
                raise ValueError(f"{o}.schedule entries must be (time, formation), got "
                                 f"{entry!r}") from None
            t = _real(o, "schedule", t, nonneg=True)
            if nm not in forms:
                raise ValueError(f"{o}.schedule: formation {nm!r} not in formations "
                                 f"{list(forms)}")
            sched.append((t, nm))
        if any(b[0] < a[0] for a, b in zip(sched, sched[1:], strict=False)):
            raise ValueError(f"{o}.schedule must be sorted by time, got {sched}")
        _set(self, "schedule", tuple(sched))

    @property
    def assumed_vehicle(self) -> VehicleParams:
        """The vehicle parameters the controller uses: ``controller_vehicle``, else ``vehicle``."""
        return self.vehicle if self.controller_vehicle is None else self.controller_vehicle

    @property
    def noisy(self) -> bool:
        """True if ``sensor_noise`` is set with a standard deviation > 0."""
        return self.sensor_noise is not None and self.sensor_noise.active

    @property
    def n_steps(self) -> int:
        """Number of steps of ``dt`` in ``duration`` (rounded)."""
        return int(round(self.duration / self.dt))

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes`` (validated); unknown names raise ``ValueError``."""
        names = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(changes) - set(names))
        if unknown:
            raise ValueError(f"unknown Scenario field(s) {unknown}; allowed: {names}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Nested plain-data dict (JSON/YAML-ready); ``from_dict(to_dict())`` is the identity."""
        return {
            "name": self.name,
            "n_robots": self.n_robots,
            "formations": list(self.formations),
            "initial_formation": self.initial_formation,
            "leader_path": self.leader_path.to_dict(),
            "obstacles": [ob.to_dict() for ob in self.obstacles],
            "random_obstacles": None if self.random_obstacles is None
            else self.random_obstacles.to_dict(),
            "preset": self.preset,
            "dt": self.dt,
            "duration": self.duration,
            "vehicle": dataclasses.asdict(self.vehicle),
            "actuator": dataclasses.asdict(self.actuator),
            "integrator": self.integrator,
            "substeps": self.substeps,
            "perturbation": self.perturbation.to_dict(),
            "schedule": [[t, nm] for t, nm in self.schedule],
            "controller_vehicle": None if self.controller_vehicle is None
            else dataclasses.asdict(self.controller_vehicle),
            "sensor_noise": None if self.sensor_noise is None else self.sensor_noise.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        """Build from a nested dict; unknown keys (at any level) raise ``ValueError``."""
        _check_keys(cls, d, "scenario")
        kw = to_plain(dict(d))
        try:
            if "leader_path" in kw:
                kw["leader_path"] = PathSpec.from_dict(kw["leader_path"])
            if "obstacles" in kw:
                obs = kw["obstacles"]
                if not isinstance(obs, (list, tuple)):
                    raise ValueError("Scenario.obstacles must be a list of dicts")
                kw["obstacles"] = tuple(ObstacleSpec.from_dict(o) for o in obs)
            if kw.get("random_obstacles") is not None:
                kw["random_obstacles"] = _simple_from_dict(
                    RandomObstacleSpec, kw["random_obstacles"], "random_obstacles")
            if "vehicle" in kw:
                kw["vehicle"] = _simple_from_dict(VehicleParams, kw["vehicle"], "vehicle")
            if kw.get("controller_vehicle") is not None:
                kw["controller_vehicle"] = _simple_from_dict(
                    VehicleParams, kw["controller_vehicle"], "controller_vehicle")
            if kw.get("sensor_noise") is not None:
                kw["sensor_noise"] = _simple_from_dict(SensorNoiseSpec, kw["sensor_noise"],
                                                       "sensor_noise")
            if "actuator" in kw:
                kw["actuator"] = _simple_from_dict(ActuatorParams, kw["actuator"], "actuator")
            if "perturbation" in kw:
                kw["perturbation"] = _simple_from_dict(PerturbationSpec, kw["perturbation"],
                                                       "perturbation")
            if "formations" in kw and not isinstance(kw["formations"], str):
                kw["formations"] = tuple(kw["formations"])
            if "schedule" in kw:
                kw["schedule"] = tuple(tuple(e) for e in kw["schedule"])
        except TypeError as exc:  # e.g. VehicleParams type errors
            raise ValueError(str(exc)) from None
        return cls(**kw)


def paper_scenario(**changes: Any) -> Scenario:
    """The paper's run (spec section 7): 7 robots in arrowhead, leader at 0.5 m/s along +x.

    Obstacles: one (r = 0.3 m) at (8.4, 0.1), on the leader's nominal path at t = 16.8 s
    (slightly off-centre: an obstacle exactly on the path is a saddle, spec section 7), and two
    (r = 0.4 m) at (10.5, +-2.3), where the arrowhead's wings would hit them. 70 s at dt = 0.05 s.
    ``changes`` override fields (validated).
    """
    sc = Scenario(
        name="paper",
        n_robots=7,
        formations=("arrowhead", "double_line", "convoy"),
        initial_formation="arrowhead",
        leader_path=PathSpec("line", start=(0.0, 0.0), heading=0.0, speed=0.5),
        obstacles=(
            ObstacleSpec((8.4, 0.1), 0.3),
            ObstacleSpec((10.5, 2.3), 0.4),
            ObstacleSpec((10.5, -2.3), 0.4),
        ),
        preset="paper-calibrated",
        dt=0.05,
        duration=70.0,
    )
    return sc.replace(**changes) if changes else sc
