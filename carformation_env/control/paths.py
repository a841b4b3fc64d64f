"""Leader (and obstacle) paths with exact derivatives, vectorised in t.

A :class:`PathSpec` is plain data (no callables): ``path_eval(spec, t)`` returns the position,
velocity and acceleration, each ``t.shape + (2,)``, computed in closed form.

Kinds:

``line``      ``start + speed t [cos heading, sin heading]`` (the paper's leader: 0.5 m/s along +x).
``sinusoid``  the line plus ``amplitude sin(2 pi t / period)`` along its left normal.
``circle``    centre ``center``, radius ``radius``, starting at angle ``start_angle``; positive
              ``speed`` is counter-clockwise; centripetal acceleration speed^2 / radius.
``polyline``  constant ``speed`` through ``waypoints`` (starting at the first), each corner rounded
              by a circular fillet of radius up to ``corner_radius`` (shrunk where segments are
              short), so the acceleration is bounded by speed^2 / fillet radius; before t = 0 and
              after the last waypoint it continues straight along the first / last segment.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["PathSpec", "PATH_KINDS", "path_eval", "compile_polyline"]

PATH_KINDS = ("line", "sinusoid", "circle", "polyline")


def _pair(name: str, v) -> tuple[float, float]:
    try:
        x, y = (float(a) for a in v)
    except (TypeError, ValueError):
        raise ValueError(f"PathSpec.{name} must be a pair of numbers, got {v!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"PathSpec.{name} must be finite, got {v!r}")
    return (x, y)


def _num(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"PathSpec.{name} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"PathSpec.{name} must be finite, got {v!r}")
    return v


@dataclass(frozen=True)
class PathSpec:
    """A path as data. Fields not used by ``kind`` are ignored (and round-trip unchanged)."""

    kind: str = "line"
    """One of ``line``, ``sinusoid``, ``circle``, ``polyline``."""
    start: tuple[float, float] = (0.0, 0.0)
    """[m], position at t = 0 (line, sinusoid)."""
    heading: float = 0.0
    """[rad], direction of travel (line, sinusoid), CCW from +x."""
    speed: float = 0.5
    """[m/s], speed along the path (line, polyline, circle: signed, > 0 CCW; sinusoid: the speed
    along the heading)."""
    amplitude: float = 1.0
    """[m], lateral amplitude (sinusoid)."""
    period: float = 20.0
    """[s], period of the lateral oscillation (sinusoid), > 0."""
    center: tuple[float, float] = (0.0, 0.0)
    """[m], circle centre."""
    radius: float = 5.0
    """[m], circle radius, > 0."""
    start_angle: float = -math.pi / 2
    """[rad], polar angle of the circle's starting point about ``center``."""
    waypoints: tuple[tuple[float, float], ...] = ()
    """[m], polyline vertices (at least 2, consecutive ones distinct)."""
    corner_radius: float = 1.0
    """[m], largest fillet radius at each polyline corner, > 0."""

    def __post_init__(self) -> None:
        if self.kind not in PATH_KINDS:
            raise ValueError(f"PathSpec.kind must be one of {PATH_KINDS}, got {self.kind!r}")
        set_ = functools.partial(object.__setattr__, self)
        set_("start", _pair("start", self.start))
        set_("center", _pair("center", self.center))
        for name in ("heading", "speed", "amplitude", "period", "radius", "start_angle",
                     "corner_radius"):
            set_(name, _num(name, getattr(self, name)))
        for name in ("period", "radius", "corner_radius"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PathSpec.{name} must be > 0, got {getattr(self, name)!r}")
        wps = tuple(_pair("waypoints", w) for w in self.waypoints)
        set_("waypoints", wps)
        if self.kind == "polyline":
            if len(wps) < 2:
                raise ValueError("PathSpec.waypoints needs at least 2 points for a polyline")
            if self.speed <= 0:
                raise ValueError(f"PathSpec.speed must be > 0 for a polyline, got {self.speed}")
            d = np.diff(np.asarray(wps), axis=0)
            if np.any(np.hypot(d[:, 0], d[:, 1]) < 1e-9):
                raise ValueError("PathSpec.waypoints: consecutive waypoints must differ")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data dict (lists for pairs), accepted by :meth:`from_dict`."""
        d = dataclasses.asdict(self)
        d["start"] = list(self.start)
        d["center"] = list(self.center)
        d["waypoints"] = [list(w) for w in self.waypoints]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PathSpec:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        if not isinstance(d, dict):
            raise ValueError(f"path spec must be a dict, got {type(d).__name__}")
        allowed = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(allowed))
        if unknown:
            raise ValueError(f"unknown path key(s) {unknown}; allowed: {allowed}")
        kw = dict(d)
        if "waypoints" in kw:
            kw["waypoints"] = tuple(tuple(w) for w in kw["waypoints"])
        return cls(**kw)


@functools.lru_cache(maxsize=128)
def compile_polyline(waypoints: tuple, corner_radius: float):
    """Segments of a filleted polyline as arrays (kind 0 line, 1 arc), by arc length."""
    P = np.asarray(waypoints, dtype=np.float64)
    d = np.diff(P, axis=0)
    seg_len = np.hypot(d[:, 0], d[:, 1])
    e = d / seg_len[:, None]
    n_seg = len(seg_len)
    # Tangent lengths at interior corners.
    cut = np.zeros(n_seg + 1)
    radius = np.zeros(n_seg + 1)
    turn = np.zeros(n_seg + 1)
    for k in range(1, n_seg):
        cross = e[k - 1, 0] * e[k, 1] - e[k - 1, 1] * e[k, 0]
        dot = float(np.clip(e[k - 1] @ e[k], -1.0, 1.0))
        g = math.atan2(cross, dot)  # signed turn angle
        if abs(g) < 1e-9:
            continue
        if abs(g) > math.pi - 1e-6:
            raise ValueError("PathSpec.waypoints: a polyline cannot reverse (180 deg corner)")
        t = math.tan(abs(g) / 2)
        c = min(corner_radius * t, 0.5 * seg_len[k - 1], 0.5 * seg_len[k])
        cut[k] = c
        radius[k] = c / t
        turn[k] = g
    rows = []  # kind, s0, length, px, py, ex, ey, cx, cy, r, a0, sgn
    s = 0.0
    for k in range(n_seg):
        a = P[k] + e[k] * cut[k]
        length = seg_len[k] - cut[k] - cut[k + 1]
        rows.append((0, s, length, a[0], a[1], e[k, 0], e[k, 1], 0, 0, 0, 0, 0))
        s += length
        if k + 1 < n_seg and radius[k + 1] > 0:
            g = turn[k + 1]
            sgn = 1.0 if g > 0 else -1.0
            b = P[k + 1] - e[k] * cut[k + 1]
            nrm = np.array((-e[k, 1], e[k, 0])) * sgn
            c = b + radius[k + 1] * nrm
            a0 = math.atan2(b[1] - c[1], b[0] - c[0])
            arc_len = radius[k + 1] * abs(g)
            rows.append((1, s, arc_len, b[0], b[1], e[k, 0], e[k, 1], c[0], c[1],
                         radius[k + 1], a0, sgn))
            s += arc_len
    tab = np.asarray(rows, dtype=np.float64)
    tab.setflags(write=False)
    return tab


def _polyline_eval(spec: PathSpec, t):
    tab = compile_polyline(spec.waypoints, spec.corner_radius)
    v = spec.speed
    s = v * t
    idx = np.clip(np.searchsorted(tab[:, 1], s, side="right") - 1, 0, len(tab) - 1)
    row = tab[idx]
    ds = s - row[..., 1]
    kind = row[..., 0]
    e = row[..., 5:7]
    p_line = row[..., 3:5] + ds[..., None] * e
    r = np.where(kind > 0, row[..., 9], 1.0)
    sgn = row[..., 11]
    ang = row[..., 10] + sgn * ds / r
    radial = np.stack((np.cos(ang), np.sin(ang)), axis=-1)
    tangent = sgn[..., None] * np.stack((-np.sin(ang), np.cos(ang)), axis=-1)
    p_arc = row[..., 7:9] + r[..., None] * radial
    is_arc = (kind > 0)[..., None]
    pos = np.where(is_arc, p_arc, p_line)
    vel = v * np.where(is_arc, tangent, e)
    acc = np.where(is_arc, -(v * v / r)[..., None] * radial, 0.0)
    return pos, vel, acc


def path_eval(spec: PathSpec, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position [m], velocity [m/s], acceleration [m/s^2] of ``spec`` at times ``t`` [s].

    ``t`` may be a scalar or an array of any shape; each output has shape ``t.shape + (2,)``.
    """
    t = np.asarray(t, dtype=np.float64)
    if spec.kind == "polyline":
        return _polyline_eval(spec, t)
    if spec.kind == "circle":
        w = spec.speed / spec.radius
        ang = spec.start_angle + w * t
        radial = np.stack((np.cos(ang), np.sin(ang)), axis=-1)
        tang = np.stack((-np.sin(ang), np.cos(ang)), axis=-1)
        pos = np.asarray(spec.center) + spec.radius * radial
        return pos, (spec.radius * w) * tang, -(spec.radius * w * w) * radial
    ch, sh = math.cos(spec.heading), math.sin(spec.heading)
    e = np.array((ch, sh))
    p0 = np.asarray(spec.start)
    pos = p0 + (spec.speed * t)[..., None] * e
    vel = np.broadcast_to(spec.speed * e, pos.shape).copy()
    acc = np.zeros(pos.shape)
    if spec.kind == "sinusoid":
        nrm = np.array((-sh, ch))
        w = 2 * math.pi / spec.period
        A = spec.amplitude
        pos = pos + (A * np.sin(w * t))[..., None] * nrm
        vel = vel + (A * w * np.cos(w * t))[..., None] * nrm
        acc = acc - (A * w * w * np.sin(w * t))[..., None] * nrm
    return pos, vel, acc
