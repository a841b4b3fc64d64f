"""Local, body-frame observations of every robot, built at once on arrays.

Each robot i sees, in its own body frame (x forward, y to the left), in physical units, clipped to
the documented bounds and cast to float32 (the entries and their order are
:data:`ObservationLayout.entries`; ``docs`` of the env list them):

==================  ====  =============================================================  =========
entry               size  meaning                                                        bound
==================  ====  =============================================================  =========
speed               1     front wheel speed u [m/s]                                      +-3
yaw_rate            1     theta_dot [rad/s]                                              +-10
steering            1     steering angle phi [rad]                                       +-pi/2
last_command        2     applied (tau1/tau1max, tau2/tau2max) of the previous step      +-1
pred_position       2     predecessor's centre relative to own centre [m]                +-10
pred_velocity       2     predecessor's velocity relative to own [m/s]                   +-5
pred_heading        2     (cos, sin) of predecessor heading minus own heading            +-1
slot_position       2     own slot (desired position) relative to own centre [m]         +-10
slot_velocity       2     slot velocity relative to own velocity [m/s]                   +-5
obstacles           6K    K nearest obstacles in range: rel. position [m], rel. velocity  +-10,
                          [m/s], radius [m], mask (1 = present); sorted by clearance     +-5, 0..5,
                                                                                         0..1
robots              6K    K nearest robots in range: rel. position, rel. velocity,        as
                          body radius (half diagonal) [m], mask                          obstacles
mode                M     one-hot formation mode                                          0..1
base_command        2     residual mode only: scripted command / limits (before eq 13;    +-5
                          after it with ``residual_base="saturated"``, then within +-1)
==================  ====  =============================================================  =========

The leader has no predecessor: its ``pred_*`` entries are zero and its slot is its path point.
Padded obstacle/robot rows are all zero (mask 0).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from carformation_env.dynamics import PHI, THETA, U, _trig, center_velocity
from carformation_env.neighbors import radius_pairs

__all__ = ["DENSE_LIMIT", "ObservationLayout", "make_layout", "observe"]

_POS = 10.0
_VEL = 5.0
_RAD = 5.0


class ObservationLayout(NamedTuple):
    """Names, sizes and bounds of the observation vector (built once per env)."""

    entries: tuple[tuple[str, int], ...]
    low: np.ndarray
    high: np.ndarray
    n_obstacles: int
    n_robots: int
    n_modes: int
    base_command: bool

    @property
    def size(self) -> int:
        return int(self.low.shape[0])

    def slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, n in self.entries:
            out[name] = slice(i, i + n)
            i += n
        return out


def make_layout(n_obstacles: int, n_robots: int, n_modes: int, base_command: bool
                ) -> ObservationLayout:
    """Build the layout for K obstacles, K robots, M modes (and the base command if set)."""
    lows: list[np.ndarray] = []
    highs: list[np.ndarray] = []
    entries: list[tuple[str, int]] = []

    def add(name: str, lo, hi) -> None:
        lo = np.atleast_1d(np.asarray(lo, dtype=np.float64))
        hi = np.atleast_1d(np.asarray(hi, dtype=np.float64))
        entries.append((name, lo.size))
        lows.append(lo)
        highs.append(hi)

    add("speed", -3.0, 3.0)
    add("yaw_rate", -10.0, 10.0)
    add("steering", -math.pi / 2, math.pi / 2)
    add("last_command", [-1, -1], [1, 1])
    add("pred_position", [-_POS] * 2, [_POS] * 2)
    add("pred_velocity", [-_VEL] * 2, [_VEL] * 2)
    add("pred_heading", [-1, -1], [1, 1])
    add("slot_position", [-_POS] * 2, [_POS] * 2)
    add("slot_velocity", [-_VEL] * 2, [_VEL] * 2)
    row_lo = [-_POS, -_POS, -_VEL, -_VEL, 0.0, 0.0]
    row_hi = [_POS, _POS, _VEL, _VEL, _RAD, 1.0]
    add("obstacles", row_lo * n_obstacles, row_hi * n_obstacles)
    add("robots", row_lo * n_robots, row_hi * n_robots)
    add("mode", [0.0] * n_modes, [1.0] * n_modes)
    if base_command:
        add("base_command", [-5.0, -5.0], [5.0, 5.0])
    entries = [(n, s) for n, s in entries if s > 0]
    return ObservationLayout(
        tuple(entries),
        np.concatenate(lows).astype(np.float32),
        np.concatenate(highs).astype(np.float32),
        n_obstacles,
        n_robots,
        n_modes,
        base_command,
    )


def _to_body(vec: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray) -> np.ndarray:
    """Rotate world vectors ``(..., 2)`` into body frames; cos/sin broadcast to ``vec[..., 0]``."""
    out = np.empty(np.broadcast_shapes(vec.shape[:-1], np.shape(cos_t)) + (2,))
    _body_into(out, vec, cos_t, sin_t)
    return out


def _nearest_obstacles(obstacles, obstacle_vel, pos, vel, ct2, st2, k: int,
                       obstacle_range: float, out, pv=None):
    """Rows ``(..., N, k, 6)`` of the k obstacles with the smallest clearance within range,
    written into ``out``, sorted by clearance (stable); only the selected rows are rotated into
    the body frame, after one gather of their position, velocity and radius.
    ``pv``: :func:`_pos_vel` of ``pos``, ``vel``, if at hand."""
    lead = pos.shape[:-2]
    n = pos.shape[-2]
    m = obstacles.shape[-2]
    kk = min(k, m)
    out = _rows_buffer(out, lead + (n, k, 6), kk)
    if k == 0 or m == 0:
        return out
    if pv is None:
        pv = _pos_vel(pos, vel)
    # World-frame relative position and velocity of every obstacle, (..., N, M, 4), in one
    # subtraction (the same differences o - p, v_o - v as taken one by one).
    ob = np.concatenate((obstacles[..., :2], obstacle_vel), axis=-1)
    rows = ob[..., None, :, :] - pv[..., :, None, :]
    rad = obstacles[..., 2]
    gap = np.hypot(rows[..., 0], rows[..., 1]) - rad[..., None, :]
    key = np.where(gap <= obstacle_range, gap, np.inf)
    nl = len(lead) + 1  # gather along the obstacles axis, per (..., N)
    if m == 1:
        sel, ksel, rsel = rows, key, rad[..., None, :]
    else:
        order = np.argsort(key, axis=-1, kind="stable")[..., :kk]
        sel = _take(rows, order, nl)
        ksel = _take(key, order, nl)
        rsel = _take(rad, order, nl - 1)
    _pairs_into(out[..., :kk, :], sel, ct2, st2)
    out[..., :kk, 4] = rsel
    out[..., :kk, 5] = 1.0
    mask = np.isfinite(ksel)
    if not mask.all():
        out[..., :kk, :] *= mask[..., None].astype(np.float32)
    return out


def _pos_vel(pos, vel) -> np.ndarray:
    """``(..., N, 4)``: position and velocity side by side (for one gather / one subtraction)."""
    pv = np.empty(pos.shape[:-1] + (4,))
    pv[..., 0:2] = pos
    pv[..., 2:4] = vel
    return pv


def _nearest_robots_sparse(pos, vel, ct, st, body_radius, k: int, robot_range: float,
                           pairs=None):
    """Rows ``(..., N, k, 6)`` of the k nearest robots within range, by cell lists (large N)."""
    lead = pos.shape[:-2]
    n = pos.shape[-2]
    flat_pos = pos.reshape(-1, 2)
    flat_vel = vel.reshape(-1, 2)
    if pairs is None:
        groups = np.repeat(np.arange(flat_pos.shape[0] // n), n)
        i, j = radius_pairs(flat_pos, robot_range, groups=groups)
    else:
        i, j = pairs
    out = np.zeros((flat_pos.shape[0], k, 6))
    if i.size and k:
        rel = flat_pos[j] - flat_pos[i]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        if pairs is not None:  # a wider search: keep the pairs within the sensing range
            near = dist <= robot_range
            i, j, rel, dist = i[near], j[near], rel[near], dist[near]
        order = np.lexsort((j, dist, i))  # by owner, then distance (ties by index)
        i, j, rel, dist = i[order], j[order], rel[order], dist[order]
        first = np.searchsorted(i, i, side="left")
        rank = np.arange(i.size) - first
        keep = rank < k
        i, j, rel, rank = i[keep], j[keep], rel[keep], rank[keep]
        c = ct.reshape(-1)[i]
        s = st.reshape(-1)[i]
        out[i, rank, 0:2] = _to_body(rel, c, s)
        out[i, rank, 2:4] = _to_body(flat_vel[j] - flat_vel[i], c, s)
        out[i, rank, 4] = body_radius
        out[i, rank, 5] = 1.0
    return out.reshape(lead + (n, k, 6))


def _slices(layout: ObservationLayout) -> dict[str, slice]:
    hit = _SLICES.get(layout.entries)
    if hit is None:
        hit = _SLICES[layout.entries] = layout.slices()
    return hit


_SLICES: dict[tuple, dict[str, slice]] = {}


def _take(arr: np.ndarray, idx: np.ndarray, nlead: int) -> np.ndarray:
    """``arr[l, idx[l, ...]]`` per leading index l along the robot axis: ``arr (L..., N, T...)``
    with ``nlead = len(L)`` and ``idx (L..., S...)`` indices into N; returns ``(L..., S...,
    T...)``. One flat gather (``take_along_axis`` builds broadcast index grids)."""
    if nlead == 0:
        return arr.take(idx, axis=0)
    lead = arr.shape[:nlead]
    key = (lead, arr.shape[nlead], idx.ndim)
    off = _OFFSETS.get(key)
    if off is None:
        off = (np.arange(math.prod(lead)) * arr.shape[nlead]).reshape(
            lead + (1,) * (idx.ndim - nlead))
        off.setflags(write=False)
        if len(_OFFSETS) > 64:
            _OFFSETS.clear()
        _OFFSETS[key] = off
    flat = np.ascontiguousarray(arr).reshape((-1,) + arr.shape[nlead + 1:])
    # ``take`` along axis 0 is the same gather as ``flat[idx + off]``, without fancy indexing's
    # per-index overhead (about 15x faster for (B, N, k) indices into rows).
    return flat.take(idx + off, axis=0)


_OFFSETS: dict[tuple, np.ndarray] = {}

def _body_into(dst: np.ndarray, vec: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray) -> None:
    """``dst[..., 0:2] = _to_body(vec, cos_t, sin_t)`` without the temporary stack."""
    x = vec[..., 0]
    y = vec[..., 1]
    dst[..., 0] = cos_t * x + sin_t * y
    dst[..., 1] = -sin_t * x + cos_t * y


def _pairs_into(dst, rel, ct2, st2) -> None:
    """``dst[..., 0:4]`` = the relative position and velocity ``rel (..., N, k, 4)`` rotated into
    the body frames (``ct2, st2 (..., N, 1)``): both vectors of every row in one
    :func:`_body_into` call (the same products and sums)."""
    shape = rel.shape[:-1] + (2, 2)  # splitting the last axis: reshape is a view (writes land)
    _body_into(dst[..., 0:4].reshape(shape), rel.reshape(shape), ct2[..., None], st2[..., None])


def _rows_buffer(out, shape, kk: int):
    """``out`` (or new zeros) of ``shape (..., k, 6)``, rows ``kk:`` (padding) set to 0."""
    if out is None:
        return np.zeros(shape)
    out[..., kk:, :] = 0.0
    return out


def _nearest_robots_dense(pos, vel, ct, st, body_radius, k: int, robot_range: float,
                          out=None, pv=None):
    """Rows ``(..., N, k, 6)`` of the k nearest robots within range, from ``(N, N)`` tables
    (written into ``out`` if given).

    Only the k selected neighbours are rotated into the body frame (same values as rotating
    every pair and selecting after)."""
    n = pos.shape[-2]
    lead = pos.shape[:-2]
    out = _rows_buffer(out, lead + (n, k, 6), min(k, n))
    if k == 0 or n == 0:
        return out
    x, y = pos[..., 0], pos[..., 1]
    # The (N, N) table of hypot(p_j - p_i), from its upper triangle only: p_i - p_j is exactly
    # -(p_j - p_i) and hypot ignores the signs, so the table is symmetric bit for bit.
    iu, ju, up, lo = _triangle(n)
    d = np.hypot(x[..., ju] - x[..., iu], y[..., ju] - y[..., iu])
    d = np.where(d <= robot_range, d, np.inf)
    key = np.full(lead + (n * n,), np.inf)
    key[..., up] = d
    key[..., lo] = d
    key = key.reshape(lead + (n, n))
    kk = min(k, n)
    order = np.argsort(key, axis=-1, kind="stable")[..., :kk]  # (..., N, kk)
    if pv is None:
        pv = _pos_vel(pos, vel)
    rel = _take(pv, order, len(lead))  # (..., N, kk, 4): neighbour's position and velocity
    rel -= pv[..., :, None, :]
    mask = np.isfinite(_take(key, order, len(lead) + 1))
    _pairs_into(out[..., :kk, :], rel, ct[..., None], st[..., None])
    out[..., :kk, 4] = body_radius
    out[..., :kk, 5] = 1.0
    if not mask.all():
        out[..., :kk, :] *= mask[..., None].astype(np.float32)
    return out


_TRIANGLES: dict[int, tuple] = {}


def _triangle(n: int):
    """``(i, j)`` of the pairs i < j, and their flat indices into (N, N) at [i, j] and [j, i]."""
    hit = _TRIANGLES.get(n)
    if hit is None:
        iu, ju = np.triu_indices(n, 1)
        hit = _TRIANGLES[n] = (iu, ju, iu * n + ju, ju * n + iu)
    return hit


DENSE_LIMIT = 64
"""Above this many robots per env, robot neighbours are found by cell lists, not all pairs."""


def observe(
    layout: ObservationLayout,
    robots: np.ndarray,
    last_applied_norm: np.ndarray,
    predecessor: np.ndarray,
    slot_pos: np.ndarray,
    slot_vel: np.ndarray,
    obstacles: np.ndarray,
    obstacle_vel: np.ndarray,
    mode,
    *,
    body_radius: float,
    wheelbase: float,
    obstacle_range: float,
    robot_range: float,
    base_command_norm: np.ndarray | None = None,
    pairs=None,
    velocity: np.ndarray | None = None,
    measured_predecessor: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | int]:
    """All robots' observations, ``(..., N, layout.size)`` float32, and the clipped-entry count.

    Leading batch axes ``...`` (e.g. B environments) broadcast through every argument.

    Args:
        robots: ``(..., N, 5)`` reduced states.
        last_applied_norm: ``(..., N, 2)`` applied commands divided by the limits.
        predecessor: ``(..., N)`` predecessor index per robot, -1 for the leader.
        slot_pos, slot_vel: ``(..., N, 2)`` desired position and velocity (world frame).
        obstacles: ``(..., K, 3)`` [x, y, radius]; obstacle_vel ``(..., K, 2)``.
        mode: ``(...)`` formation mode index.
        pairs: optional ordered robot pairs ``(i, j)`` over the flattened ``(..., N)`` robots
            containing every pair within ``robot_range`` (e.g. ``world.StepInfo.neighbors``);
            used above :data:`DENSE_LIMIT` robots instead of a new search.
        velocity: optional ``(..., N, 2)`` centre velocities of ``robots``
            (``center_velocity(robots)``, e.g. ``ControlInfo.velocity``), to save recomputing.
        measured_predecessor: optional ``(..., N, 7)`` each robot's measurement of its
            predecessor [x, y, theta, vx, vy, ax, ay] (``ControlInfo.measured_predecessor``,
            noisy with sensor noise); the ``pred_*`` entries then use it instead of the exact
            state.

    Returns:
        ``(obs, n_clipped)``; ``n_clipped`` is an int, or ``(...)`` ints with batch axes.
    """
    robots = np.asarray(robots, dtype=np.float64)
    n = robots.shape[-2]
    lead = robots.shape[:-2]
    sl = _slices(layout)
    # Entries are computed in float64 and rounded once, on assignment, into the float32 buffer.
    out = np.empty(lead + (n, layout.size), dtype=np.float32)
    pos = robots[..., :2]
    vel = center_velocity(robots) if velocity is None else velocity
    th = robots[..., THETA]
    ct, st, _, sp = _trig(robots)
    out[..., 0] = robots[..., U]
    out[..., 1] = robots[..., U] * sp / wheelbase  # theta_dot
    out[..., 2] = robots[..., PHI]
    out[..., 3:5] = last_applied_norm
    predecessor = np.asarray(predecessor)
    has_pred = np.broadcast_to(predecessor >= 0, lead + (n,))
    pidx = np.broadcast_to(np.where(predecessor >= 0, predecessor, 0), lead + (n,))
    hp = has_pred[..., None]
    nl = len(lead)
    if measured_predecessor is None:
        p_pos = _take(pos, pidx, nl)
        p_vel = _take(vel, pidx, nl)
        p_th = _take(th, pidx, nl)
    else:
        m = np.asarray(measured_predecessor, dtype=np.float64)
        p_pos, p_th, p_vel = m[..., 0:2], m[..., 2], m[..., 3:5]
    _body_into(out[..., sl["pred_position"]], p_pos - pos, ct, st)
    _body_into(out[..., sl["pred_velocity"]], p_vel - vel, ct, st)
    dth = p_th - th
    out[..., sl["pred_heading"].start] = np.cos(dth)
    out[..., sl["pred_heading"].start + 1] = np.sin(dth)
    if not has_pred.all():
        out[..., 5:11] *= hp  # no predecessor: zeros (as 0 * value)
    _body_into(out[..., sl["slot_position"]], slot_pos - pos, ct, st)
    _body_into(out[..., sl["slot_velocity"]], slot_vel - vel, ct, st)
    ct2, st2 = ct[..., None], st[..., None]
    pv = _pos_vel(pos, vel) if layout.n_obstacles or (layout.n_robots and n <= DENSE_LIMIT) \
        else None
    if layout.n_obstacles:
        dst = out[..., sl["obstacles"]].reshape(lead + (n, layout.n_obstacles, 6))
        rows = _nearest_obstacles(np.asarray(obstacles, dtype=np.float64),
                                  np.asarray(obstacle_vel, dtype=np.float64), pos, vel, ct2, st2,
                                  layout.n_obstacles, obstacle_range, dst, pv)
        if not np.shares_memory(rows, out):
            out[..., sl["obstacles"]] = rows.reshape(lead + (n, -1))
    if layout.n_robots:
        if n > DENSE_LIMIT:
            rows = _nearest_robots_sparse(pos, vel, ct, st, body_radius, layout.n_robots,
                                          robot_range, pairs)
        else:
            dst = out[..., sl["robots"]].reshape(lead + (n, layout.n_robots, 6))
            rows = _nearest_robots_dense(pos, vel, ct, st, body_radius, layout.n_robots,
                                         robot_range, dst, pv)
        if not np.shares_memory(rows, out):
            out[..., sl["robots"]] = rows.reshape(lead + (n, -1))
    if layout.n_modes:
        out[..., sl["mode"]] = np.arange(layout.n_modes) == np.asarray(mode)[..., None, None]
    if layout.base_command:
        out[..., sl["base_command"]] = base_command_norm
    # NaN never reaches an observation: it is counted as clipped and reported (set to 0).
    # Clipping the rounded values gives the same observation as rounding the clipped ones (the
    # bounds are float32 numbers); an entry is counted as clipped if its float32 value is out.
    # np.clip by its definition, min(max(x, lo), hi) (NaN stays NaN), without the wrapper and
    # its slower float32 loop.
    clipped = np.maximum(out, layout.low)
    np.minimum(clipped, layout.high, out=clipped)
    changed = clipped != out
    if changed.any():
        n_clipped = np.count_nonzero(changed.reshape(lead + (-1,)), axis=-1)
        clipped[np.isnan(clipped)] = 0.0
    else:
        n_clipped = np.zeros(lead, dtype=np.intp)
    if not lead:
        n_clipped = int(n_clipped)
    return clipped, n_clipped
