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


def _pair_table(p: np.ndarray):
    """``(dx, dy, R)`` ``(..., N, N)``: p_i - p_j and the centre distances (diagonal 0), as the
    dense contacts and the dense potential field both compute them."""
    x, y = p[..., 0], p[..., 1]
    dx = x[..., :, None] - x[..., None, :]
    dy = y[..., :, None] - y[..., None, :]
    return dx, dy, np.sqrt(dx ** 2 + dy ** 2)


def _obstacle_distances(p: np.ndarray, o: np.ndarray):
    """``(d, D)``: p - o ``(..., N, K, 2)`` and its norm ``(..., N, K)``, as
    :func:`obstacle_clearance` and the field's obstacle term compute them."""
    d = p[..., :, None, :] - o[..., None, :, :]
    return d, np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)


def _robot_contacts(p: np.ndarray, th: np.ndarray, length: float, width: float, pairs=None,
                    table=None):
    """Unchecked :func:`robot_contacts` (float arrays); ``table``: :func:`_pair_table` of ``p``."""
    if pairs is None:
        n = p.shape[-2]
        dx, dy, R0 = _pair_table(p) if table is None else table  # p_i - p_j
        eye = np.eye(n, dtype=bool)
        R = np.where(eye, np.inf, R0)
        # Only pairs within the body diagonal can overlap; pair_overlap only uses |u . d|, so
        # d = p_i - p_j gives body_overlap's result exactly.
        cand = R <= overlap_radius(length, width)
        overlap = np.zeros(R.shape[:-1], dtype=bool)
        if cand.any():
            c, s = np.cos(th), np.sin(th)
            shape = R.shape

            def sel(a):  # the candidate entries of a broadcast (..., N, N) table
                return np.broadcast_to(a, shape)[cand]

            ov = np.zeros(shape, dtype=bool)
            ov[cand] = pair_overlap(dx[cand], dy[cand], sel(c[..., :, None]), sel(s[..., :, None]),
                                    sel(c[..., None, :]), sel(s[..., None, :]), length, width)
            overlap = ov.any(-1)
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
