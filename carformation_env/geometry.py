"""Robot bodies as oriented rectangles, and distances, as pure array functions.

(Obstacles' shapes are :mod:`carformation_env.obstacles`'s: this module only reduces their
clearance table to the nearest obstacle.)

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
  per-pair formula (:func:`pair_overlap`).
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
    "nearest_obstacle_clearance",
    "robot_contacts",
    "overlap_radius",
    "pair_offsets",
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


def pair_offsets(positions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(dx, dy, R)``, each ``(..., N, N)``: ``[..., i, j]`` is p_i - p_j and its norm (the
    centre distance; 0 on the diagonal)."""
    p = np.asarray(positions, dtype=np.float64)
    dx = p[..., :, None, 0] - p[..., None, :, 0]
    dy = p[..., :, None, 1] - p[..., None, :, 1]
    return dx, dy, np.sqrt(dx ** 2 + dy ** 2)


def center_distances(positions) -> np.ndarray:
    """Pairwise centre distances ``(..., N, N)`` [m]; the diagonal is inf."""
    R = pair_offsets(positions)[2]
    return np.where(np.eye(R.shape[-1], dtype=bool), np.inf, R)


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
    if pairs is None:
        return _dense_contacts(p, th, length, width)
    return _sparse_contacts(p, th, length, width, pairs)


def _dense_contacts(p: np.ndarray, th: np.ndarray, length: float, width: float):
    """:func:`robot_contacts` from the ``(..., N, N)`` tables."""
    n = p.shape[-2]
    dx, dy, R = pair_offsets(p)  # p_i - p_j
    R = np.where(np.eye(n, dtype=bool), np.inf, R)
    # Only pairs within the body diagonal can overlap; pair_overlap only uses |u . d|, so
    # d = p_i - p_j gives body_overlap's result.
    cand = R <= overlap_radius(length, width)
    overlap = np.zeros(p.shape[:-1], dtype=bool)
    if cand.any():
        c, s = np.cos(th), np.sin(th)
        idx = np.nonzero(cand)  # (..., i, j) of the candidates
        row, col = idx[:-1], idx[:-2] + idx[-1:]  # robot i's and robot j's (..., n)
        ov = pair_overlap(dx[idx], dy[idx], c[row], s[row], c[col], s[col], length, width)
        overlap[tuple(a[ov] for a in row)] = True  # any over j
    return overlap, R.min(-1)


def _sparse_contacts(p: np.ndarray, th: np.ndarray, length: float, width: float, pairs):
    """:func:`robot_contacts` from the neighbour pairs (the nearest distance of a robot with
    no pair falls back to all robots of its environment)."""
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


def nearest_obstacle_clearance(clearance) -> np.ndarray:
    """Clearance ``(..., N)`` [m] to the nearest obstacle from the clearance table ``(..., N,
    K)`` of :func:`carformation_env.obstacles.surface` (inf with no obstacles)."""
    c = np.asarray(clearance, dtype=np.float64)
    if c.shape[-1] == 0:
        return np.full(c.shape[:-1], np.inf)
    return c.min(-1)
