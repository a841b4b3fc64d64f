"""Artificial potential field, eq (21), corrected (erratum 21), as pure array functions.

For robot i, the desired acceleration from the field is ``Lambda_dd_i = (F_agents + F_obstacles)/M``
with, for every other robot j within the robot cut-off (centre distance R)::

    F_ij = k_p g(R - R_R, robot_cutoff - R_R) (p_i - p_j)/R + k_d w(R) (v_j - v_i)

and for every obstacle k (circle of radius r_k) within the obstacle cut-off (clearance
c = |p_i - o_k| - r_k)::

    F_ik = k_po g(c - R_o, obstacle_cutoff - R_o) (p_i - o_k)/|p_i - o_k| + k_do w_o(c) (v_k - v_i)

where ``g(s, s_c) = 1/max(s, delta) - 1/s_c`` for s < s_c and 0 beyond: repulsive (erratum 21:
the printed (x_j - x_i) attracts), bounded by 1/delta near and below the equilibrium distance,
and continuous (zero) at the cut-off. The damping weight ``w = clip((cut - R)/(cut - R_eq), 0, 1)``
tapers it linearly to zero at the cut-off (the printed damping acts at any range). All pairs
j != i are summed (the printed j > i leaves the last robot with no avoidance), divided by M (the
printed 1/m is the obstacle count). The paper's Lambda_dd_leader is not added: the predecessor's
acceleration is already fed forward by eq (19)/(20).

The switching signal of section 7 is ``sum_i sum_k |F_ik spring| / k_po`` [1/m].

Cost: the robot-robot term is O(N^2) per environment with dense ``(N, N)`` tables; given
``pairs`` (ordered neighbour pairs within at least the robot cut-off, from
:func:`carformation_env.neighbors.radius_pairs`) it is O(number of pairs), i.e. O(N) at bounded
density, with the same per-pair formulas (sums over neighbours in another order: equal to the
dense result to rounding). The obstacle term is O(N K).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from carformation_env import geometry
from carformation_env.presets import FieldParams

__all__ = ["FieldResult", "field_acceleration", "obstacle_signal", "repulsion_profile"]


class FieldResult(NamedTuple):
    """Output of :func:`field_acceleration`."""

    acc: np.ndarray
    """``(..., N, 2)`` [m/s^2], total field acceleration Lambda_dd of eq (21), /M."""
    robot_acc: np.ndarray
    """``(..., N, 2)`` [m/s^2], the agent part."""
    obstacle_acc: np.ndarray
    """``(..., N, 2)`` [m/s^2], the obstacle part."""
    obstacle_force: np.ndarray
    """``(..., N)`` [1/m], per robot sum over obstacles of |spring force| / k_po."""
    obstacle_force_sum: np.ndarray
    """``(...)`` [1/m], the switching signal: ``obstacle_force`` summed over robots."""


def repulsion_profile(gap, cutoff_gap, delta: float):
    """g(s, s_c) = 1/max(s, delta) - 1/s_c for s < s_c, else 0 (s_c may be inf)."""
    gap = np.asarray(gap, dtype=np.float64)
    g = 1.0 / np.maximum(gap, delta) - 1.0 / cutoff_gap
    return np.where(gap < cutoff_gap, np.maximum(g, 0.0), 0.0)


def _taper(gap, cutoff_gap):
    if np.isinf(cutoff_gap):
        return np.ones_like(gap)
    w = np.divide(gap, cutoff_gap, out=np.empty(np.shape(gap)))
    np.subtract(1.0, w, out=w)
    # np.clip(w, 0, 1) as min(max(w, 0), 1): the two differ only for w = -0.0 (np.clip keeps
    # it), and 1.0 - x is never -0.0 in round-to-nearest.
    np.maximum(w, 0.0, out=w)
    return np.minimum(w, 1.0, out=w)


def _robot_forces_dense(p, v, params: FieldParams, table=None):
    """Agent forces ``(..., N, 2)`` [N]: the pairs in range found from ``(N, N)`` distance
    tables, then summed as :func:`_robot_forces_pairs` (the same pairs as a cell-list search
    gives, each robot's in increasing j, so both agree bit for bit: the sums are per robot).
    ``table``: ``geometry._pair_table(p)``, if at hand."""
    n = p.shape[-2]
    if table is None:
        x, y = p[..., 0], p[..., 1]
        dx = x[..., :, None] - x[..., None, :]  # p_i - p_j
        dy = y[..., :, None] - y[..., None, :]
        table = geometry.PairTable(dx, dy, np.sqrt(dx ** 2 + dy ** 2))
    R = table.R
    inrange = R < params.robot_cutoff
    if not table.batch_last:
        inrange &= ~geometry._eye(n)
        idx = np.nonzero(inrange.reshape(-1, n, n))
        i = idx[0] * n + idx[1]
        j = idx[0] * n + idx[2]
        return _robot_forces_pairs(p, v, (i, j), params)
    # (N, N, ...): the in-range pairs in the table's order, f = (i * n + j) * envs + env over
    # its flat entries. The sums are per robot (np.bincount over env * n + i, in the pairs'
    # order), and for one robot i of one environment its pairs come in increasing j in this
    # order as in the natural (env, i, j) one: each robot's sum is the same, bit for bit.
    inrange &= ~geometry._eye(n, R.ndim - 2)
    f = np.flatnonzero(inrange)
    envs = inrange[0, 0].size
    env = f % envs
    ij = f // envs
    base = env * n
    return _robot_forces_pairs(p, v, (base + ij // n, base + ij % n), params)


def _robot_forces_pairs(p, v, pairs, params: FieldParams):
    """Agent forces ``(..., N, 2)`` [N] summed over the given neighbour pairs only."""
    shape = p.shape
    m = p.size // 2
    # by component (the same values as the rows of p.reshape(-1, 2) and v.reshape(-1, 2))
    px, py = p[..., 0].reshape(-1), p[..., 1].reshape(-1)
    vx, vy = v[..., 0].reshape(-1), v[..., 1].reshape(-1)
    i, j = pairs
    if i.size == 0:  # no pair: every bincount below is +0.0, so fx = (0 + 0) - 0 * v_x
        out = np.zeros((m, 2))
        if params.k_d > 0:
            out[:, 0] = 0.0 - 0.0 * vx
            out[:, 1] = 0.0 - 0.0 * vy
        return out.reshape(shape)
    dx = px[i] - px[j]  # p_i - p_j
    dy = py[i] - py[j]
    R = np.sqrt(dx ** 2 + dy ** 2)
    gap = R - params.R_R
    cut = params.robot_cutoff - params.R_R
    inrange = R < params.robot_cutoff
    spring = params.k_p * repulsion_profile(gap, cut, params.delta)
    Rs = np.where(R > 1e-12, R, 1.0)
    coef = np.where(inrange, spring / Rs, 0.0)
    fx = np.bincount(i, coef * dx, minlength=m)
    fy = np.bincount(i, coef * dy, minlength=m)
    if params.k_d > 0:
        w = np.where(inrange, params.k_d * _taper(np.maximum(gap, 0.0), cut), 0.0)
        ws = np.bincount(i, w, minlength=m)
        fx = fx + np.bincount(i, w * vx[j], minlength=m) - ws * vx
        fy = fy + np.bincount(i, w * vy[j], minlength=m) - ws * vy
    out = np.empty(fx.shape + (2,))  # np.stack((fx, fy), axis=-1)
    out[:, 0] = fx
    out[:, 1] = fy
    return out.reshape(shape)


def _obstacle_terms(p, obstacle_positions, obstacle_radii, params: FieldParams, dist=None):
    """``(table, ogap, ocut, oin, g)``: the :class:`geometry.ObstacleTable` of the robots and
    obstacles (``dist``, if at hand), the gaps c - R_o, the cut-off gap, the in-range mask and
    the profile g of eq (21), element-wise in the table's layout."""
    if dist is None:
        dist = geometry._obstacle_distances(p, np.asarray(obstacle_positions, dtype=np.float64),
                                            obstacle_radii)
    clear = dist.clear
    ogap = clear - params.R_o
    ocut = params.obstacle_cutoff - params.R_o
    oin = clear < params.obstacle_cutoff
    g = np.where(oin, repulsion_profile(ogap, ocut, params.delta), 0.0)
    return dist, ogap, ocut, oin, g


# Sums over the K obstacles of batch-last ``(N, K, ...)`` tables, bit for bit as numpy sums
# the natural ``(..., N, K)`` layout: ``a.sum(-1)`` of a C-contiguous array over a last axis
# shorter than 8 adds in order from 0 ((0 + a_0) + a_1) + ... (longer axes: pairwise, by
# copying to that layout); ``np.einsum`` accumulates its products in order from 0 for any K.
# tests/control/test_field.py checks both against numpy on signed zeros and cancellations.
_SEQUENTIAL_SUM_BELOW = 8


def _to_natural(a):
    """``(N, K, ...)`` batch-last as a C-contiguous ``(..., N, K)`` array."""
    return np.ascontiguousarray(geometry._to_natural(a, 2))


def _to_batch_last(a):
    """``(..., N)`` as ``(N, ...)`` (a view)."""
    return geometry._batch_last(a)


def _robots_last(a):
    """``(N, ...)`` batch-last as a C-contiguous ``(..., N)`` array."""
    return np.ascontiguousarray(a.transpose(tuple(range(1, a.ndim)) + (0,)))


def _sum_k(a):
    """``(N, K, ...)`` -> ``(N, ...)``, equal to the natural layout's ``.sum(-1)``."""
    n_k = a.shape[1]
    if n_k >= _SEQUENTIAL_SUM_BELOW:
        return _to_batch_last(_to_natural(a).sum(-1))
    t = a[:, 0] + 0.0 if n_k else np.zeros(a.shape[:1] + a.shape[2:])
    for k in range(1, n_k):
        t += a[:, k]
    return t


def _obstacle_forces_in_range(dist, ov, v, params: FieldParams):
    """The obstacle forces ``(..., N, 2)`` and per-robot signal ``(..., N)`` of a batch-last
    table (K < 8, finite distances and obstacle velocities) from its in-range entries only.

    Out of range g = w_o = 0, so every term c d and w_o v_k of an out-of-range entry is +-0.0
    (finite factors), and the in-order sums from 0 that numpy computes (``.sum(-1)`` over a
    short axis, see _sum_k, and np.einsum) add those zeros to a running sum that is never -0.0:
    dropping them changes no bit. The in-range terms are summed per robot with np.bincount in
    the table's (n, k, env) order, i.e. in increasing k for each robot, as the dense sums do."""
    clear = dist.clear
    n, n_k = clear.shape[:2]
    lead = clear.shape[2:]
    envs = math.prod(lead)
    m = n * envs
    t = np.flatnonzero(clear < params.obstacle_cutoff)  # (n * K + k) * envs + env
    env = t % envs
    nk = t // envs
    robot = (nk // n_k) * envs + env  # n * envs + env: the (N, ...) flat robot index
    ogap = clear.reshape(-1)[t] - params.R_o
    ocut = params.obstacle_cutoff - params.R_o
    g = repulsion_profile(ogap, ocut, params.delta)
    D = dist.D.reshape(-1)[t]
    c = params.k_po * g / np.where(D > 1e-12, D, 1.0)

    def per_robot_sum(w):  # float even for no entry (np.bincount then returns int zeros)
        return np.bincount(robot, w, minlength=m) if t.size else np.zeros(m)

    fx = per_robot_sum(c * dist.dx.reshape(-1)[t])
    fy = per_robot_sum(c * dist.dy.reshape(-1)[t])
    if params.k_do > 0:
        wo = params.k_do * _taper(np.maximum(ogap, 0.0), ocut)
        ws = per_robot_sum(wo)
        ok = env * n_k + nk % n_k  # (env, k) flat index of the natural (..., K) obstacles
        fx += per_robot_sum(wo * ov[..., 0].reshape(-1)[ok])
        fy += per_robot_sum(wo * ov[..., 1].reshape(-1)[ok])
        fx -= ws * np.ascontiguousarray(_to_batch_last(v[..., 0])).reshape(-1)
        fy -= ws * np.ascontiguousarray(_to_batch_last(v[..., 1])).reshape(-1)
    f_obs = np.empty(lead + (n, 2))
    back = tuple(range(1, len(lead) + 1)) + (0,)  # (N, ...) -> (..., N)
    f_obs[..., 0] = fx.reshape((n,) + lead).transpose(back)
    f_obs[..., 1] = fy.reshape((n,) + lead).transpose(back)
    per_robot = _robots_last(per_robot_sum(g).reshape((n,) + lead))
    return f_obs, per_robot


def _natural_table(dist):
    """A batch-last :class:`geometry.ObstacleTable` in the natural layout (the same values)."""
    d = np.stack((_to_natural(dist.dx), _to_natural(dist.dy)), axis=-1)
    return geometry.ObstacleTable(d, _to_natural(dist.D), _to_natural(dist.clear))


def _per_robot(g, dist):
    """``g.sum(-1)`` ``(..., N)`` in the natural layout (C-contiguous) for either layout."""
    if dist.d is not None:
        return g.sum(-1)
    return _robots_last(_sum_k(g))


def obstacle_signal(positions, obstacle_positions, obstacle_radii, params: FieldParams):
    """The switching signal ``(...)`` [1/m] alone: sum over robots and obstacles of |F|/k_po.

    Bit-identical to ``field_acceleration(...).obstacle_force_sum`` on the same inputs.
    """
    p = np.asarray(positions, dtype=np.float64)
    dist, *_, g = _obstacle_terms(p, obstacle_positions, obstacle_radii, params)
    return _per_robot(g, dist).sum(-1)


def field_acceleration(
    positions,
    velocities,
    obstacle_positions,
    obstacle_velocities,
    obstacle_radii,
    params: FieldParams,
    mass: float,
    pairs=None,
) -> FieldResult:
    """Eq (21) corrected, for all robots at once.

    Args:
        positions, velocities: ``(..., N, 2)`` robot centres [m] and their velocities [m/s].
        obstacle_positions, obstacle_velocities: ``(..., K, 2)``; K may be 0.
        obstacle_radii: ``(..., K)`` [m].
        params: field parameters.
        mass: M [kg], force to acceleration.
        pairs: None (dense), or ordered pairs ``(i, j)`` over the flattened robots (row-major
            over ``(..., N)``, only pairs of one environment) containing every pair closer than
            ``params.robot_cutoff`` (finite); pairs beyond it are ignored.
    """
    p = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    return _field_acceleration(p, v, obstacle_positions, obstacle_velocities, obstacle_radii,
                               params, mass, pairs)


def _field_acceleration(p, v, obstacle_positions, obstacle_velocities, obstacle_radii,
                        params: FieldParams, mass: float, pairs=None, table=None,
                        obstacle_dist=None) -> FieldResult:
    """:func:`field_acceleration` on float arrays, with the robots' ``geometry._pair_table``
    ``table`` (dense only) and ``obstacle_dist`` (``geometry._obstacle_distances``) if at hand."""
    if pairs is not None:
        f_robot = _robot_forces_pairs(p, v, pairs, params)
    else:
        f_robot = _robot_forces_dense(p, v, params, table)
    # Robot-obstacle.
    ov = np.asarray(obstacle_velocities, dtype=np.float64)
    if obstacle_dist is None:
        obstacle_dist = geometry._obstacle_distances(
            p, np.asarray(obstacle_positions, dtype=np.float64), obstacle_radii)
    if (obstacle_dist.d is None and ov.shape == p.shape[:-2] + (obstacle_dist.D.shape[1], 2)
            and v.shape == p.shape and obstacle_dist.D.shape[1] < _SEQUENTIAL_SUM_BELOW
            and np.isfinite(obstacle_dist.D).all() and np.isfinite(ov).all()):
        f_obs, per_robot = _obstacle_forces_in_range(obstacle_dist, ov, v, params)
        inv_m = 1.0 / mass
        ra = f_robot * inv_m
        oa = f_obs * inv_m
        return FieldResult(ra + oa, ra, oa, per_robot, per_robot.sum(-1))
    dist, ogap, ocut, oin, g = _obstacle_terms(p, obstacle_positions, obstacle_radii, params,
                                               obstacle_dist)
    if dist.d is None:  # batch-last, but K >= 8, not finite or broadcasting: natural layout
        dist = _natural_table(dist)
        ogap, oin, g = _to_natural(ogap), _to_natural(oin), _to_natural(g)
    D = dist.D
    Ds = np.where(D > 1e-12, D, 1.0)
    f_obs = np.einsum("...ik,...ikj->...ij", params.k_po * g / Ds, dist.d)
    if params.k_do > 0:
        wo = np.where(oin, params.k_do * _taper(np.maximum(ogap, 0.0), ocut), 0.0)
        f_obs = f_obs + np.einsum("...ik,...kj->...ij", wo, ov) - wo.sum(-1)[..., None] * v
    per_robot = g.sum(-1)
    inv_m = 1.0 / mass
    ra = f_robot * inv_m
    oa = f_obs * inv_m
    return FieldResult(ra + oa, ra, oa, per_robot, per_robot.sum(-1))
