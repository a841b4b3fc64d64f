"""Obstacles behind one geometry seam: each kind's clearance, outward normal and velocity.

Everything that uses obstacles (the field of eq (21), the world's reports, the observations,
the renderer, the logs and plots) asks this module, and only this module, about their shape.
At query points ``p (..., N, 2)`` and the obstacles of a state (``(..., K)`` arrays),
:func:`surface` gives, for every point and obstacle:

* ``clearance (..., N, K)`` [m]: the signed distance from the point to the obstacle's
  boundary, negative inside;
* ``normal (..., N, K, 2)``: the outward unit normal at the nearest boundary point (from the
  obstacle towards the point; inside, towards the nearest face), so that the nearest boundary
  point is ``p - clearance * normal``;
* ``velocity (..., N, K, 2)`` [m/s]: the obstacle's velocity (obstacles translate without
  turning, so every point of one moves with its centre).

An obstacle's geometry is plain arrays, carried by ``world.WorldState``: a kind code
(``obstacle_kind``, an index into :data:`KINDS`), two shape parameters (``obstacle_shape``),
an orientation (``obstacle_angle`` [rad], of the obstacle's own x axis from the world's) and a
centre position and velocity. The kinds:

=========  ====  =========================================  =====================================
kind       code  shape parameters [m]                       clearance at local point (x, y)
=========  ====  =========================================  =====================================
circle     0     (radius r, 0)                              sqrt(x^2 + y^2) - r
rectangle  1     (half length a, half width b)              |(x, y) - clip((x, y), -(a, b), (a, b))|
                                                            outside; -min(a - |x|, b - |y|) inside
=========  ====  =========================================  =====================================

A wall is a long thin rectangle. (x, y) is the point in the obstacle's frame, R(-angle)(p - o).
A circle's numbers do not depend on its angle (0 for every circle the package builds): with
angle 0 the rotations are exact, so a circle's clearance and normal are those of the centre
distance D = |p - o|: ``D - r`` and ``(p - o) / D`` (``(1, 0)`` at the centre itself).

Besides :func:`surface`, each kind gives its bounding radius (:func:`bounding_radius`, the
farthest boundary point from the centre), an outline polygon for drawing (:func:`outline`) and
an exact overlap test with a robot's body rectangle (:func:`overlaps_box`, for the start
check). Adding a kind touches three modules: here, its row in :data:`KINDS` and
:data:`PARAMETERS` and its branch in :func:`shape_parameters`, :func:`bounding_radius`,
:func:`_local_surface`, :func:`_outline_local` and :func:`overlaps_box`; its branch of
``compiled.equations.obstacle_surface`` (the compiled kernel's copy of the seam); and, if it
has parameters no kind had before, their fields in ``scenario.ObstacleSpec`` (validated from
:data:`PARAMETERS`). The field, the world, the observations, the renderer, the logs and the
plots need no change.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["KINDS", "CIRCLE", "RECTANGLE", "PARAMETERS", "Surface", "surface", "surface_of",
           "boundary_points", "kind_code", "shape_parameters", "bounding_radius", "outline",
           "overlaps_box", "geometry_rows"]

KINDS: tuple[str, ...] = ("circle", "rectangle")
"""Obstacle kinds, indexed by their code (``WorldState.obstacle_kind``)."""
CIRCLE, RECTANGLE = 0, 1
PARAMETERS: dict[str, tuple[str, ...]] = {"circle": ("radius",), "rectangle": ("size", "angle")}
"""The ``ObstacleSpec`` fields that give each kind's shape (the rest is position and motion):
a circle's ``radius`` [m]; a rectangle's ``size`` (length, width) [m] along its own axes and
``angle`` [rad], of its length axis from the world's x axis."""


class Surface(NamedTuple):
    """What an obstacle looks like from query points (:func:`surface`)."""

    clearance: np.ndarray
    """``(..., N, K)`` [m], signed distance from each point to each obstacle's boundary (< 0
    inside)."""
    normal: np.ndarray
    """``(..., N, K, 2)``, outward unit normal at the nearest boundary point (from the obstacle
    towards the point)."""
    velocity: np.ndarray
    """``(..., N, K, 2)`` [m/s], the obstacle's velocity at that point."""


def kind_code(name) -> int:
    """The code of kind ``name``; ``ValueError`` naming the allowed kinds otherwise."""
    if not isinstance(name, str) or name not in KINDS:
        raise ValueError(f"ObstacleSpec.shape must be one of {list(KINDS)}, got {name!r}")
    return KINDS.index(name)


def shape_parameters(kind: str, radius: float, size, angle: float) -> tuple[float, float, float]:
    """``(p0, p1, angle)``, the state's shape parameters and orientation of one obstacle of
    ``kind`` from its spec's fields (validated there): circle (r, 0), angle 0; rectangle
    (length / 2, width / 2), its angle."""
    if kind_code(kind) == CIRCLE:
        return float(radius), 0.0, 0.0
    return 0.5 * float(size[0]), 0.5 * float(size[1]), float(angle)


def bounding_radius(kind, shape) -> np.ndarray:
    """``(...)`` [m], the distance from each obstacle's centre to its farthest boundary point
    (circle: r; rectangle: the half diagonal)."""
    kind = np.asarray(kind)
    p = np.asarray(shape, dtype=np.float64)
    return np.where(kind == RECTANGLE, np.hypot(p[..., 0], p[..., 1]), p[..., 0])


def geometry_rows(specs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(kind (K,), shape (K, 2), angle (K,))`` of ``ObstacleSpec``-like objects (``shape``,
    ``radius``, ``size``, ``angle`` fields)."""
    rows = [shape_parameters(ob.shape, ob.radius, ob.size, ob.angle) for ob in specs]
    k = len(rows)
    kind = np.array([kind_code(ob.shape) for ob in specs], dtype=np.intp).reshape(k)
    par = np.array([r[:2] for r in rows], dtype=np.float64).reshape(k, 2)
    ang = np.array([r[2] for r in rows], dtype=np.float64).reshape(k)
    return kind, par, ang


def _local_surface(kind, x, y, p0, p1):
    """``(clearance, nx, ny)`` of every kind at local points ``(x, y)`` (the obstacle's frame),
    each kind's formula where ``kind`` is its code (arrays broadcast together)."""
    # circle: centre distance minus the radius, along the centre offset
    D = np.sqrt(x ** 2 + y ** 2)
    safe = np.where(D > 1e-12, D, 1.0)
    c_clear = D - p0
    c_nx = np.where(D > 1e-12, x / safe, 1.0)
    c_ny = np.where(D > 1e-12, y / safe, 0.0)
    # rectangle: outside, distance to the nearest point of the box along the offset to it;
    # inside (or on the boundary), minus the distance to the nearest face, along its normal
    ex = x - np.clip(x, -p0, p0)
    ey = y - np.clip(y, -p1, p1)
    out = np.sqrt(ex ** 2 + ey ** 2)
    fx, fy = p0 - np.abs(x), p1 - np.abs(y)  # >= 0 inside: the distances to the faces
    x_face = fx <= fy
    outside = out > 0
    osafe = np.where(outside, out, 1.0)
    r_clear = np.where(outside, out, -np.minimum(fx, fy))
    r_nx = np.where(outside, ex / osafe, np.where(x_face, np.where(x < 0, -1.0, 1.0), 0.0))
    r_ny = np.where(outside, ey / osafe, np.where(x_face, 0.0, np.where(y < 0, -1.0, 1.0)))
    rect = kind == RECTANGLE
    return (np.where(rect, r_clear, c_clear), np.where(rect, r_nx, c_nx),
            np.where(rect, r_ny, c_ny))


def surface(points, kind, shape, angle, position, velocity, shift=None) -> Surface:
    """The :class:`Surface` of K obstacles at the query points.

    Args:
        points: ``(..., N, 2)`` [m].
        kind: ``(..., K)`` int codes (:data:`KINDS`).
        shape: ``(..., K, 2)`` [m], the kinds' shape parameters.
        angle: ``(..., K)`` [rad], orientations.
        position, velocity: ``(..., K, 2)`` centres [m] and velocities [m/s].
        shift: None, or ``(..., N, K, 2)`` [m]: obstacle k seen from point i as if its centre
            were moved by ``shift[..., i, k, :]`` (a predicted position; translation only).
    """
    p = np.asarray(points, dtype=np.float64)
    o = np.asarray(position, dtype=np.float64)
    par = np.asarray(shape, dtype=np.float64)[..., None, :, :]
    ang = np.asarray(angle, dtype=np.float64)[..., None, :]
    ca, sa = np.cos(ang), np.sin(ang)
    d = p[..., :, None, :] - o[..., None, :, :]  # (..., N, K, 2): p - o
    if shift is not None:
        d = d - np.asarray(shift, dtype=np.float64)
    x = ca * d[..., 0] + sa * d[..., 1]  # R(-angle)(p - o)
    y = ca * d[..., 1] - sa * d[..., 0]
    clear, nx, ny = _local_surface(np.asarray(kind)[..., None, :], x, y, par[..., 0],
                                   par[..., 1])
    normal = np.stack((ca * nx - sa * ny, sa * nx + ca * ny), axis=-1)  # R(angle) n
    v = np.asarray(velocity, dtype=np.float64)[..., None, :, :]
    return Surface(clear, normal, np.broadcast_to(v, normal.shape))


def surface_of(state, points, shift=None) -> Surface:
    """:func:`surface` of the obstacles of ``state`` (a ``world.WorldState``, single or
    batched) at ``points (..., N, 2)`` (``shift``: as in :func:`surface`)."""
    return surface(points, state.obstacle_kind, state.obstacle_shape, state.obstacle_angle,
                   state.obstacle_positions, state.obstacle_velocities, shift)


def boundary_points(points, surf: Surface) -> np.ndarray:
    """``(..., N, K, 2)`` [m], each obstacle's boundary point nearest to each query point:
    ``p - clearance * normal``."""
    p = np.asarray(points, dtype=np.float64)[..., :, None, :]
    return p - surf.clearance[..., None] * surf.normal


def _outline_local(kind: int, p0: float, p1: float, n: int) -> np.ndarray:
    """``(P, 2)`` outline vertices of one obstacle in its own frame, counter-clockwise."""
    if kind == RECTANGLE:
        return np.array([[p0, p1], [-p0, p1], [-p0, -p1], [p0, -p1]])
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return p0 * np.stack((np.cos(a), np.sin(a)), axis=-1)


def outline(kind, shape, angle, position, n: int = 48) -> np.ndarray:
    """``(P, 2)`` [m] world-frame outline polygon of one obstacle (a circle as an n-gon), for
    drawing."""
    k = int(kind)
    loc = _outline_local(k, float(shape[0]), float(shape[1]), n)
    c, s = math.cos(float(angle)), math.sin(float(angle))
    rot = np.array([[c, -s], [s, c]])
    return loc @ rot.T + np.asarray(position, dtype=np.float64)


def overlaps_box(kind, shape, angle, position, centres, heading: float,
                 half_length: float, half_width: float) -> np.ndarray:
    """``(N,)`` bool: one obstacle overlaps (touching does not count) the rectangles of half sides
    ``(half_length, half_width)`` centred at ``centres (N, 2)``, turned by ``heading``.

    Circle: the centre's distance to the nearest point of each box is below r. Rectangle: no
    separating axis among the four edge normals (separating-axis theorem)."""
    k = int(kind)
    p = np.asarray(centres, dtype=np.float64)
    c, s = math.cos(heading), math.sin(heading)
    d = np.asarray(position, dtype=np.float64) - p  # obstacle centre from each box centre
    half = np.array([half_length, half_width])
    if k == CIRCLE:
        local = np.stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]), axis=1)
        gap = np.hypot(*(local - np.clip(local, -half, half)).T)
        return gap < float(shape[0])
    a, b = float(shape[0]), float(shape[1])
    ca, sa = math.cos(float(angle)), math.sin(float(angle))
    sep = np.zeros(p.shape[0], dtype=bool)
    for ux, uy in ((c, s), (-s, c), (ca, sa), (-sa, ca)):  # the four edge normals
        reach = (half_length * abs(ux * c + uy * s) + half_width * abs(-ux * s + uy * c)
                 + a * abs(ux * ca + uy * sa) + b * abs(-ux * sa + uy * ca))
        sep |= np.abs(ux * d[:, 0] + uy * d[:, 1]) >= reach
    return ~sep
