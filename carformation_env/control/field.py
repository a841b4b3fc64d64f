"""Artificial potential field, eq (21), corrected (erratum 21), as pure array functions.

For robot i, the desired acceleration from the field is ``Lambda_dd_i = (F_agents + F_obstacles)/M``
with, for every other robot j within the robot cut-off (centre distance R)::

    F_ij = k_p g(R - R_R, robot_cutoff - R_R) (p_i - p_j)/R + k_d w(R) (v_j - v_i)

and for every obstacle k within the obstacle cut-off, at clearance c (the signed distance from
p_i to the obstacle's boundary) with outward unit normal n (from the obstacle towards p_i)::

    F_ik = k_po g(c - R_o, obstacle_cutoff - R_o) n + k_do w_o(c) (v_k - v_i)

The obstacle term needs nothing but (c, n, v_k): it takes them from the geometry seam
(:func:`carformation_env.obstacles.surface`), so it is the same for every obstacle kind. For a
circle of radius r_k, c = |p_i - o_k| - r_k and n = (p_i - o_k)/|p_i - o_k|: the printed
direction (x_i - x_k) of eq (21), normalised (its 1/R_k), measured from the surface (the printed
R_k - R_o is from the centre; deviation 24).

where ``g(s, s_c) = 1/max(s, delta) - 1/s_c`` for s < s_c and 0 beyond: repulsive (erratum 21:
the printed (x_j - x_i) attracts), bounded by 1/delta near and below the equilibrium distance,
and continuous (zero) at the cut-off. The damping weight ``w = clip((cut - R)/(cut - R_eq), 0, 1)``
tapers it linearly to zero at the cut-off (the printed damping acts at any range). All pairs
j != i are summed (the printed j > i leaves the last robot with no avoidance), divided by M (the
printed 1/m is the obstacle count). The paper's Lambda_dd_leader is not added: the predecessor's
acceleration is already fed forward by eq (19)/(20).

The switching signal of section 7 is ``sum_i sum_k |F_ik spring| / k_po`` [1/m].

Cost: the robot-robot term finds the pairs in range either from dense ``(N, N)`` distance
tables (O(N^2) per environment) or, given ``pairs`` (ordered neighbour pairs within at least the
robot cut-off, from :func:`carformation_env.neighbors.radius_pairs`), in O(number of pairs), i.e.
O(N) at bounded density; both then evaluate the same per-pair expression and sum it per robot
(the sums may add the neighbours in another order: equal to rounding). The obstacle term is
O(N K).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from carformation_env import geometry
from carformation_env.obstacles import Surface
from carformation_env.presets import FieldParams

__all__ = ["FieldResult", "field_acceleration", "lookahead_shift", "obstacle_signal",
           "repulsion_profile"]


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
    switch_signal: np.ndarray
    """``(...)`` [1/m], the switching signal: ``obstacle_force`` summed over robots."""


def repulsion_profile(gap, cutoff_gap, delta: float):
    """g(s, s_c) = 1/max(s, delta) - 1/s_c for s < s_c, else 0 (s_c may be inf)."""
    gap = np.asarray(gap, dtype=np.float64)
    g = 1.0 / np.maximum(gap, delta) - 1.0 / cutoff_gap
    return np.where(gap < cutoff_gap, np.maximum(g, 0.0), 0.0)


def _taper(gap, cutoff_gap):
    """The damping weight w = clip(1 - gap / cutoff_gap, 0, 1) (1 for an infinite cut-off)."""
    if np.isinf(cutoff_gap):
        return np.ones_like(gap)
    return np.clip(1.0 - gap / cutoff_gap, 0.0, 1.0)


def _dense_pairs(p, cutoff: float):
    """Ordered pairs ``(i, j)`` over the flattened ``(..., N)`` robots with centre distance
    below ``cutoff``, found from the ``(..., N, N)`` distance tables (row-major order)."""
    n = p.shape[-2]
    R = geometry.pair_offsets(p)[2]
    inrange = (R < cutoff) & ~np.eye(n, dtype=bool)
    env, i, j = np.nonzero(inrange.reshape(-1, n, n))
    return env * n + i, env * n + j


def _robot_forces(p, v, pairs, params: FieldParams):
    """Agent forces ``(..., N, 2)`` [N] of eq (21), summed over the given ordered pairs
    ``(i, j)`` (pairs beyond the robot cut-off contribute nothing)."""
    m = p.size // 2
    fp, fv = p.reshape(-1, 2), v.reshape(-1, 2)
    i, j = pairs
    d = fp[i] - fp[j]  # p_i - p_j
    R = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    gap = R - params.R_R
    cut = params.robot_cutoff - params.R_R
    inrange = R < params.robot_cutoff
    spring = np.where(inrange, params.k_p * repulsion_profile(gap, cut, params.delta), 0.0)
    force = (spring / np.where(R > 1e-12, R, 1.0))[:, None] * d
    if params.k_d > 0:
        w = np.where(inrange, params.k_d * _taper(np.maximum(gap, 0.0), cut), 0.0)
        force = force + w[:, None] * (fv[j] - fv[i])
    out = np.zeros((m, 2))
    np.add.at(out, i, force)  # sum over j, per robot i
    return out.reshape(p.shape)


def _obstacle_profile(clearance, params: FieldParams):
    """``(ogap, oin, g)``, each ``(..., N, K)``: the gap c - R_o of the clearance c, the
    in-range mask and the profile g of eq (21)."""
    clear = np.asarray(clearance, dtype=np.float64)
    ogap = clear - params.R_o
    oin = clear < params.obstacle_cutoff
    g = np.where(oin, repulsion_profile(ogap, params.obstacle_cutoff - params.R_o,
                                        params.delta), 0.0)
    return ogap, oin, g


def lookahead_shift(surface: Surface, velocities, horizon: float):
    """``(..., N, K, 2)`` [m], how far each moving obstacle is moved on, relative to each robot,
    before eq (21)'s spring is evaluated (``FieldParams.obstacle_lookahead``, deviation 38):
    ``w tau`` with ``w = v_k - v_i`` the obstacle's velocity relative to the robot and
    ``tau = clip(c (n . w) / |w|^2, 0, horizon)`` the time at which the obstacle's nearest
    boundary point (``p_i - c n``), moving at w, is closest to the robot. The spring then
    acts on the relative geometry of that moment (an obstacle about to pass close pushes the
    robot sideways out of its way, early); 0 for a static obstacle (its term is unchanged) and
    for one moving away (tau = 0)."""
    c, n, vk = surface.clearance, surface.normal, surface.velocity
    w = vk - np.asarray(velocities, dtype=np.float64)[..., :, None, :]
    w2 = w[..., 0] ** 2 + w[..., 1] ** 2
    moving = (vk[..., 0] ** 2 + vk[..., 1] ** 2 > 0) & (w2 > 1e-12)
    closest = c * (n[..., 0] * w[..., 0] + n[..., 1] * w[..., 1]) / np.where(moving, w2, 1.0)
    tau = np.where(moving, np.clip(closest, 0.0, horizon), 0.0)
    return w * tau[..., None]


def _obstacle_forces(v, surface: Surface, params: FieldParams, ahead: Surface | None = None):
    """Obstacle forces ``(..., N, 2)`` [N] of eq (21) on robots of velocity ``v (..., N, 2)``
    from the obstacles' ``surface`` at them, and the per-robot switching signal ``(..., N)``
    [1/m] (the summed profile g, i.e. |spring force| / k_po). ``ahead``: the surface of the
    obstacles moved on by :func:`lookahead_shift`, where the spring (and so the signal) is
    evaluated; the damping stays on ``surface``."""
    ogap, oin, g = _obstacle_profile(surface.clearance, params)
    spring = surface if ahead is None else ahead
    if ahead is not None:
        g = _obstacle_profile(ahead.clearance, params)[-1]
    force = (params.k_po * g)[..., None] * spring.normal
    if params.k_do > 0:
        ocut = params.obstacle_cutoff - params.R_o
        wo = np.where(oin, params.k_do * _taper(np.maximum(ogap, 0.0), ocut), 0.0)
        force = force + wo[..., None] * (surface.velocity - v[..., :, None, :])
    return force.sum(-2), g.sum(-1)


def obstacle_signal(clearance, params: FieldParams):
    """The switching signal ``(...)`` [1/m] alone, from the clearances ``(..., N, K)`` of the
    robots from the obstacles: sum over robots and obstacles of |F|/k_po
    (``field_acceleration(...).switch_signal`` on the same state)."""
    g = _obstacle_profile(clearance, params)[-1]
    return g.sum(-1).sum(-1)


def field_acceleration(
    positions,
    velocities,
    obstacle_surface: Surface,
    params: FieldParams,
    mass: float,
    pairs=None,
    ahead: Surface | None = None,
) -> FieldResult:
    """Eq (21) corrected, for all robots at once.

    Args:
        positions, velocities: ``(..., N, 2)`` robot centres [m] and their velocities [m/s].
        obstacle_surface: the obstacles seen from the robots, ``(..., N, K)`` clearances and
            ``(..., N, K, 2)`` normals and velocities (:func:`carformation_env.obstacles.surface`
            at ``positions``); K may be 0.
        params: field parameters.
        mass: M [kg], force to acceleration.
        pairs: None (dense: the pairs in range are found from ``(N, N)`` tables), or ordered
            pairs ``(i, j)`` over the flattened robots (row-major over ``(..., N)``, only pairs
            of one environment) containing every pair closer than ``params.robot_cutoff``
            (finite); pairs beyond it are ignored.
        ahead: None, or the obstacles seen from the robots moved on by
            :func:`lookahead_shift` (``FieldParams.obstacle_lookahead``): the obstacle spring
            and the switching signal are evaluated there, the damping on ``obstacle_surface``.
    """
    p = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    if pairs is None:
        pairs = _dense_pairs(p, params.robot_cutoff)
    f_robot = _robot_forces(p, v, pairs, params)
    f_obs, per_robot = _obstacle_forces(v, obstacle_surface, params, ahead)
    ra = f_robot / mass
    oa = f_obs / mass
    return FieldResult(ra + oa, ra, oa, per_robot, per_robot.sum(-1))
