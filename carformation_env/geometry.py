"""Robot bodies as oriented rectangles, and distances, as pure array functions.

Each robot is a ``length x width`` rectangle (Table 1: d = 0.3 m, w = 0.2 m) centred on c and
aligned with its body angle theta. Pairwise overlap uses the separating-axis theorem on the four
edge normals of each pair, in closed form (the projection of a rectangle with half sides (a, b) on
a unit axis u is ``a |u . e| + b |u . n|``); all functions take leading batch axes
``(..., N, ...)``.

Two ways to get the per-robot contact reports (any overlap, nearest centre distance):

* dense, :func:`body_overlap` / :func:`center_distances`: ``(..., N, N)`` tables, for small N;
* by cut-off, :func:`robot_contacts` with ``pairs`` from
  :func:`carformation_env.neighbors.radius_pairs`: only pairs within the search radius are
  evaluated (O(N) at bounded density); the nearest distance of a robot with no neighbour in the
  radius falls back to all robots of its environment, so the result is exact. Both use the same
  per-pair formulas, so they agree bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "body_corners",
    "body_overlap",
    "pair_overlap",
    "center_distances",
    "nearest_robot_distance",
    "obstacle_clearance",
    "nearest_obstacle_clearance",
    "robot_contacts",
    "overlap_radius",
]


def body_corners(positions, headings, length: float, width: float) -> np.ndarray:
    """Corners ``(..., N, 4, 2)`` of the body rectangles, counter-clockwise from front-left."""
    p = np.asarray(positions, dtype=np.float64)
    th = np.asarray(headings, dtype=np.float64)
    c, s = np.cos(th)[..., None], np.sin(th)[..., None]
    lx = 0.5 * length * np.array([1.0, -1.0, -1.0, 1.0])
    ly = 0.5 * width * np.array([1.0, 1.0, -1.0, -1.0])
    x = p[..., None, 0] + c * lx - s * ly
    y = p[..., None, 1] + s * lx + c * ly
    return np.stack((x, y), axis=-1)


def overlap_radius(length: float, width: float) -> float:
    """Centre distance [m] beyond which two bodies cannot overlap (the body diagonal)."""
    return math.hypot(length, width)


def pair_overlap(dx, dy, ci, si, cj, sj, length: float, width: float) -> np.ndarray:
    """Overlap (bool, broadcast shape) of body i and body j with ``(dx, dy) = p_j - p_i``.

    ``ci, si`` (``cj, sj``) are cos and sin of body i's (j's) heading. Separating-axis theorem on
    the two edge normals of each body; touching rectangles (zero gap) count as overlapping. The
    result is symmetric in (i, j) exactly (every term changes at most its sign).
    """
    a, b = 0.5 * length, 0.5 * width
    C = np.abs(ci * cj + si * sj)  # |cos(th_j - th_i)|
    S = np.abs(ci * sj - si * cj)  # |sin(th_j - th_i)|
    ext_e = a + (a * C + b * S)  # on a body's long axis: own a, the other's projection
    ext_n = b + (a * S + b * C)
    sep = np.abs(ci * dx + si * dy) > ext_e
    sep |= np.abs(ci * dy - si * dx) > ext_n
    sep |= np.abs(cj * dx + sj * dy) > ext_e
    sep |= np.abs(cj * dy - sj * dx) > ext_n
    return ~sep


def body_overlap(positions, headings, length: float, width: float) -> np.ndarray:
    """Pairwise body overlap ``(..., N, N)`` bool (separating axis theorem; diagonal False).

    Touching rectangles (zero-width gap) count as overlapping.
    """
    p = np.asarray(positions, dtype=np.float64)
    th = np.asarray(headings, dtype=np.float64)
    n = p.shape[-2]
    c, s = np.cos(th), np.sin(th)
    d = p[..., None, :, :] - p[..., :, None, :]  # [i, j] = p_j - p_i
    out = pair_overlap(d[..., 0], d[..., 1], c[..., :, None], s[..., :, None],
                       c[..., None, :], s[..., None, :], length, width)
    out &= ~np.eye(n, dtype=bool)
    return out


def center_distances(positions) -> np.ndarray:
    """Pairwise centre distances ``(..., N, N)`` [m]; the diagonal is inf."""
    p = np.asarray(positions, dtype=np.float64)
    d = p[..., :, None, :] - p[..., None, :, :]
    R = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    n = p.shape[-2]
    return np.where(np.eye(n, dtype=bool), np.inf, R)


def nearest_robot_distance(positions) -> np.ndarray:
    """Distance ``(..., N)`` [m] from each robot's centre to the nearest other robot's."""
    return center_distances(positions).min(-1)


def robot_contacts(positions, headings, length: float, width: float, pairs=None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per robot: any body overlap ``(..., N)`` bool and nearest centre distance ``(..., N)`` [m].

    Args:
        positions, headings: ``(..., N, 2)``, ``(..., N)``.
        pairs: None (dense ``(N, N)`` tables), or ``(i, j)`` ordered pairs over the flattened
            robots (row-major over ``(..., N)``; only pairs of one environment), e.g. from
            :func:`carformation_env.neighbors.radius_pairs` with a radius of at least
            :func:`overlap_radius`.
    """
    p = np.asarray(positions, dtype=np.float64)
    th = np.asarray(headings, dtype=np.float64)
    return _robot_contacts(p, th, length, width, pairs)


class PairTable(NamedTuple):
    """Robot-robot tables of :func:`_pair_table`: ``dx``, ``dy`` (p_i - p_j) and ``R`` (the
    centre distances, diagonal 0), either ``(..., N, N)`` (natural) or, with ``batch_last``,
    ``(N, N, ...)`` with the batch axes last (the same values; see :class:`ObstacleTable`)."""

    dx: np.ndarray
    dy: np.ndarray
    R: np.ndarray
    batch_last: bool = False


def _pair_table(p: np.ndarray) -> PairTable:
    """p_i - p_j and the centre distances (diagonal 0) of robots ``p (..., N, 2)``, as the dense
    contacts and the dense potential field both compute them; batch-last from
    :data:`BATCH_LAST_ABOVE` robots in a batch."""
    x, y = p[..., 0], p[..., 1]
    if p.ndim < 3 or p.shape[-2] * math.prod(p.shape[:-2]) < BATCH_LAST_ABOVE:
        dx = x[..., :, None] - x[..., None, :]
        dy = y[..., :, None] - y[..., None, :]
        return PairTable(dx, dy, np.sqrt(dx ** 2 + dy ** 2))
    xt = np.ascontiguousarray(_batch_last(x))  # (N, ...)
    yt = np.ascontiguousarray(_batch_last(y))
    dx = xt[:, None] - xt[None]  # [i, j, ...] = x_i - x_j
    dy = yt[:, None] - yt[None]
    R = np.square(dx)  # sqrt(dx ** 2 + dy ** 2) in place (x ** 2 is np.square(x))
    R += np.square(dy)
    return PairTable(dx, dy, np.sqrt(R, out=R), True)


_EYES: dict[tuple, np.ndarray] = {}


def _eye(n: int, batch_dims: int = 0) -> np.ndarray:
    """``np.eye(n, dtype=bool)`` (read-only), shaped ``(n, n, 1, ...)`` with ``batch_dims``
    trailing unit axes."""
    key = (n, batch_dims)
    e = _EYES.get(key)
    if e is None:
        e = np.eye(n, dtype=bool).reshape((n, n) + (1,) * batch_dims)
        e.setflags(write=False)
        if len(_EYES) >= 64:
            _EYES.clear()
        _EYES[key] = e
    return e


def _to_natural(a: np.ndarray, k: int) -> np.ndarray:
    """A batch-last ``(M_1..M_k, ...)`` array as a ``(..., M_1..M_k)`` view."""
    return a.transpose(tuple(range(k, a.ndim)) + tuple(range(k)))


BATCH_LAST_ABOVE = 128
"""Robots in a batch from which the robot-obstacle tables are built batch-last (below: the
natural ``(..., N, K, 2)`` layout, fewer numpy calls)."""


class ObstacleTable(NamedTuple):
    """Robot-obstacle distances of :func:`_obstacle_distances`, in one of two layouts.

    Natural (small batches): ``d`` = p - o ``(..., N, K, 2)``, ``D`` its norm ``(..., N, K)``,
    ``clear`` = D - radius ``(..., N, K)``, ``dx = dy = None``. Batch-last (at least
    :data:`BATCH_LAST_ABOVE` robots in the batch): ``dx``, ``dy`` (components of p - o), ``D``
    and ``clear``, each ``(N, K, ...)`` with the batch axes last (so that every element-wise
    operation runs over the long batch axis, not over the short K and 2), ``d = None``. The
    values are the same in both: the same operations on the same numbers."""

    d: np.ndarray | None
    D: np.ndarray
    clear: np.ndarray
    dx: np.ndarray | None = None
    dy: np.ndarray | None = None


def _batch_last(a: np.ndarray) -> np.ndarray:
    """``(..., M)`` as an ``(M, ...)`` view."""
    if a.ndim <= 1:
        return a
    return a.transpose((a.ndim - 1,) + tuple(range(a.ndim - 1)))


def _obstacle_distances(p: np.ndarray, o: np.ndarray, radii: np.ndarray) -> ObstacleTable:
    """p - o, its norm and the clearance (norm - radius) of robots ``p (..., N, 2)`` to
    obstacles ``o (..., K, 2)`` of radii ``(..., K)``, as :func:`obstacle_clearance` and the
    field's obstacle term compute them (see :class:`ObstacleTable` for the two layouts)."""
    radii = np.asarray(radii, dtype=np.float64)
    lead = p.shape[:-2]
    if (p.ndim < 3 or o.shape[:-2] != lead or radii.shape != o.shape[:-1]
            or p.shape[-2] * math.prod(lead) < BATCH_LAST_ABOVE):
        d = p[..., :, None, :] - o[..., None, :, :]
        D = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
        return ObstacleTable(d, D, D - radii[..., None, :])
    # Batch-last: [n, k, ...] = robot n, obstacle k (x p[..., n, :] - o[..., k, :]).
    def bl(a):  # (..., M) -> C-contiguous (M, ...)
        return np.ascontiguousarray(_batch_last(a))

    dx = bl(p[..., 0])[:, None] - bl(o[..., 0])[None]
    dy = bl(p[..., 1])[:, None] - bl(o[..., 1])[None]
    D = np.square(dx)  # sqrt(dx ** 2 + dy ** 2) in place
    D += np.square(dy)
    np.sqrt(D, out=D)
    return ObstacleTable(None, D, D - bl(radii)[None], dx, dy)


def _nearest_clearance(table: ObstacleTable) -> np.ndarray:
    """Clearance ``(..., N)`` to the nearest obstacle from :func:`_obstacle_distances` (K >= 1),
    as :func:`nearest_obstacle_clearance` (a minimum: exact in any order)."""
    if table.d is not None:
        return table.clear.min(-1)
    m = np.minimum.reduce(table.clear, axis=1)  # (N, ...): over k, along the batch axes
    return np.ascontiguousarray(_to_natural(m, 1))


def _robot_contacts(p: np.ndarray, th: np.ndarray, length: float, width: float, pairs=None,
                    table=None):
    """Unchecked :func:`robot_contacts` (float arrays); ``table``: :func:`_pair_table` of ``p``."""
    if pairs is None:
        n = p.shape[-2]
        dx, dy, R0, batch_last = _pair_table(p) if table is None else table  # p_i - p_j
        eye = _eye(n, R0.ndim - 2 if batch_last else 0)
        R = np.where(eye, np.inf, R0)
        # Only pairs within the body diagonal can overlap; pair_overlap only uses |u . d|, so
        # d = p_i - p_j gives body_overlap's result exactly.
        cand = R <= overlap_radius(length, width)
        lead = p.shape[:-2]
        overlap = np.zeros(lead + (n,), dtype=bool)
        if batch_last:  # (N, N, ...): to (..., N, N) views
            dx, dy, cand = _to_natural(dx, 2), _to_natural(dy, 2), _to_natural(cand, 2)
        if cand.any():
            c, s = np.cos(th), np.sin(th)
            idx = np.nonzero(cand)  # (..., i, j) of the candidates
            row, col = idx[:-1], idx[:-2] + idx[-1:]  # robot i's and robot j's (..., n)
            ov = pair_overlap(dx[idx], dy[idx], c[row], s[row], c[col], s[col], length, width)
            overlap[tuple(a[ov] for a in row)] = True  # any over j
        if batch_last:  # the minimum over j (exact in any order), along the batch axes
            return overlap, np.ascontiguousarray(_to_natural(np.minimum.reduce(R, axis=1), 1))
        return overlap, R.min(-1)
    lead, n = p.shape[:-2], p.shape[-2]
    fp = p.reshape(-1, 2)
    m = fp.shape[0]
    i, j = pairs
    d = fp[i] - fp[j]
    R = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    near = np.full(m, np.inf)
    if i.size:
        np.minimum.at(near, i, R)
    cand = R <= overlap_radius(length, width)
    ci_, cj_ = i[cand], j[cand]
    fth = th.reshape(-1)
    c, s = np.cos(fth), np.sin(fth)
    dd = fp[cj_] - fp[ci_]
    ov = pair_overlap(dd[:, 0], dd[:, 1], c[ci_], s[ci_], c[cj_], s[cj_], length, width)
    overlap = np.zeros(m, dtype=bool)
    overlap[ci_[ov]] = True
    missing = np.flatnonzero(np.isinf(near))
    if missing.size and n > 1:
        env = missing // n
        for lo in range(0, missing.size, 512):  # chunks bound the (chunk, N) temporaries
            mi, eb = missing[lo:lo + 512], env[lo:lo + 512]
            others = fp.reshape(-1, n, 2)[eb]  # (chunk, N, 2)
            dm = fp[mi][:, None, :] - others
            Rm = np.sqrt(dm[..., 0] ** 2 + dm[..., 1] ** 2)
            Rm[np.arange(mi.size), mi - eb * n] = np.inf
            near[mi] = Rm.min(-1)
    return overlap.reshape(lead + (n,)), near.reshape(lead + (n,))


def obstacle_clearance(positions, obstacle_positions, obstacle_radii) -> np.ndarray:
    """Clearance ``(..., N, K)`` [m]: centre distance to each obstacle minus its radius."""
    p = np.asarray(positions, dtype=np.float64)
    o = np.asarray(obstacle_positions, dtype=np.float64)
    d = p[..., :, None, :] - o[..., None, :, :]
    return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2) - np.asarray(obstacle_radii)[..., None, :]


def nearest_obstacle_clearance(positions, obstacle_positions, obstacle_radii) -> np.ndarray:
    """Clearance ``(..., N)`` [m] to the nearest obstacle (inf with no obstacles)."""
    c = obstacle_clearance(positions, obstacle_positions, obstacle_radii)
    if c.shape[-1] == 0:
        return np.full(c.shape[:-1], np.inf)
    return c.min(-1)
