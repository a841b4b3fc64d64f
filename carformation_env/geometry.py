"""Robot bodies as oriented rectangles, and distances, as pure array functions.

Each robot is a ``length x width`` rectangle (Table 1: d = 0.3 m, w = 0.2 m) centred on c and
aligned with its body angle theta. Pairwise overlap uses the separating-axis theorem on the four
edge normals of each pair; all functions take leading batch axes ``(..., N, ...)``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "body_corners",
    "body_overlap",
    "center_distances",
    "nearest_robot_distance",
    "obstacle_clearance",
    "nearest_obstacle_clearance",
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


def body_overlap(positions, headings, length: float, width: float) -> np.ndarray:
    """Pairwise body overlap ``(..., N, N)`` bool (separating axis theorem; diagonal False).

    Touching rectangles (zero-width gap) count as overlapping.
    """
    p = np.asarray(positions, dtype=np.float64)
    th = np.asarray(headings, dtype=np.float64)
    n = p.shape[-2]
    corners = body_corners(p, th, length, width)  # (..., N, 4, 2)
    c, s = np.cos(th), np.sin(th)
    axes = np.stack((np.stack((c, s), -1), np.stack((-s, c), -1)), axis=-2)  # (..., N, 2, 2)
    half = np.array([0.5 * length, 0.5 * width])
    # Projections of robot j's corners on robot i's axes: (..., i, a, j, 4).
    proj = np.einsum("...iad,...jcd->...iajc", axes, corners)
    centre = np.einsum("...iad,...id->...ia", axes, p)  # (..., i, a)
    lo_i = centre - half
    hi_i = centre + half
    lo_j = proj.min(-1)
    hi_j = proj.max(-1)
    sep_on_i = (lo_j > hi_i[..., None]) | (hi_j < lo_i[..., None])  # (..., i, a, j)
    sep_i = sep_on_i.any(axis=-2)  # (..., i, j): separated along one of i's axes
    separated = sep_i | np.swapaxes(sep_i, -1, -2)
    out = ~separated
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
