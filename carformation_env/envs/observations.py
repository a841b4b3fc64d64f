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
obstacles           6K    K nearest obstacles in range, from the geometry seam            +-10,
                          (``obstacles.surface`` at the own centre): the nearest          +-5, +-5,
                          boundary point relative to own centre [m], the obstacle's       0..1
                          velocity relative to own [m/s], clearance c [m] (signed
                          distance to the boundary, < 0 inside), mask (1 = present);
                          sorted by clearance, in range if c <= obstacle_range
robots              6K    K nearest robots in range: rel. position, rel. velocity,        +-10,
                          body radius (half diagonal) [m], mask                          +-5, 0..5,
                                                                                         0..1
mode                M     one-hot formation mode                                          0..1
base_command        2     residual mode only: the command the residual is added to,      +-5
                          / limits (``residual_base``: "raw" the scripted command before
                          eq 13; "saturated" after it, within +-1; "lagcomp" after it
                          plus the lag compensation, within +-2)
lag_input           2     the actuator state: the lag's input over the last step (the     +-1
                          command after eq 13, before the lag) / limits
acceleration        2     own measured centre acceleration [m/s^2], body frame            +-5
plant               1     ``observe_plant`` only: the lag's pole exp(-dt/tau_f), 0        0..1
                          without lag
history             4H    ``history_length`` H > 0 only: (lag_input, last_command) of     +-1
                          the H steps before, newest first; zeros before the start
==================  ====  =============================================================  =========

What a residual needs: ``last_command`` (the input the plant got), ``lag_input`` (what the lag
is driving it towards), ``base_command`` (what the residual is added to) and ``acceleration``
(the plant's response) are the actuator chain's state and its effect; ``plant`` and ``history``
let a policy tell lag apart from mass or noise, which a memoryless policy otherwise cannot
(issue 16). ``ObservationLayout.slices()`` maps every entry's name to its slice.

The leader has no predecessor: its ``pred_*`` entries are zero and its slot is its path point.
Padded obstacle/robot rows are all zero (mask 0).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from carformation_env import world
from carformation_env.dynamics import PHI, THETA, U, center_velocity, trig
from carformation_env.neighbors import radius_pairs
from carformation_env.obstacles import Surface

__all__ = ["ObservationLayout", "make_layout", "observe"]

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
    plant: bool = False
    history: int = 0

    @property
    def size(self) -> int:
        return int(self.low.shape[0])

    def slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, n in self.entries:
            out[name] = slice(i, i + n)
            i += n
        return out


def make_layout(n_obstacles: int, n_robots: int, n_modes: int, base_command: bool, *,
                plant: bool = False, history: int = 0) -> ObservationLayout:
    """Build the layout for K obstacles, K robots, M modes (and the base command, the plant's
    lag pole and H steps of actuator history if set)."""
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
    obstacle_lo = [-_POS, -_POS, -_VEL, -_VEL, -_RAD, 0.0]  # a clearance is < 0 inside
    add("obstacles", obstacle_lo * n_obstacles, row_hi * n_obstacles)
    add("robots", row_lo * n_robots, row_hi * n_robots)
    add("mode", [0.0] * n_modes, [1.0] * n_modes)
    if base_command:
        add("base_command", [-5.0, -5.0], [5.0, 5.0])
    add("lag_input", [-1, -1], [1, 1])
    add("acceleration", [-_VEL] * 2, [_VEL] * 2)
    if plant:
        add("plant", 0.0, 1.0)
    add("history", [-1.0] * (4 * history), [1.0] * (4 * history))
    entries = [(n, s) for n, s in entries if s > 0]
    return ObservationLayout(
        tuple(entries),
        np.concatenate(lows).astype(np.float32),
        np.concatenate(highs).astype(np.float32),
        n_obstacles,
        n_robots,
        n_modes,
        base_command,
        plant,
        history,
    )


def _to_body(vec: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray) -> np.ndarray:
    """Rotate world vectors ``(..., 2)`` into body frames; cos/sin broadcast to ``vec[..., 0]``."""
    out = np.empty(np.broadcast_shapes(vec.shape[:-1], np.shape(cos_t)) + (2,))
    _rotate_into(out[..., 0], out[..., 1], vec[..., 0], vec[..., 1], cos_t, sin_t)
    return out


def _rotate_into(dst_x, dst_y, x, y, cos_t, sin_t) -> None:
    """``(dst_x, dst_y)`` = the world vector ``(x, y)`` in the body frame of heading theta
    (``cos_t``, ``sin_t``), written in place (rounded on assignment to the destination)."""
    dst_x[...] = cos_t * x + sin_t * y
    dst_y[...] = -sin_t * x + cos_t * y


def _front(a: np.ndarray) -> np.ndarray:
    """``(..., X)`` as an ``(X, ...)`` view (``np.moveaxis(a, -1, 0)`` without its wrapper)."""
    return a.transpose((a.ndim - 1,) + tuple(range(a.ndim - 1)))


_OFFSETS: dict[tuple, np.ndarray] = {}


def _flat_offsets(shape: tuple, m: int) -> np.ndarray:
    """``(arange(prod(shape)) * m).reshape(shape)`` (read-only, cached): the flat offsets of the
    rows of ``m`` entries of an array whose leading shape is ``shape``."""
    key = (shape, m)
    off = _OFFSETS.get(key)
    if off is None:
        off = (np.arange(math.prod(shape)) * m).reshape(shape)
        off.setflags(write=False)
        if len(_OFFSETS) > 64:
            _OFFSETS.clear()
        _OFFSETS[key] = off
    return off


def _selected_rows_into(rows, key, kk: int, px, py, vx, vy, tx, ty, tvx, tvy, ct, st):
    """Write rows ``(k, 6, ..., N)`` (entry-major) of the ``kk`` targets with the smallest
    ``key (..., N, M)`` (stable: ties by index): the targets' position ``(tx, ty) (..., M)`` and
    velocity ``(tvx, tvy)`` relative to the robots' ``(px, py)``, ``(vx, vy) (..., N)``, in the
    body frames; entries 4 and 5 (size, mask) are left to the caller. Returns the selected keys
    ``(kk, ..., N)`` and the flat indices ``(kk, ..., N)`` of the targets into ``(..., M)``.
    Only the selected targets are gathered and rotated (the same values as rotating all)."""
    lead = px.shape[:-1]
    m = key.shape[-1]
    order = np.argsort(key, axis=-1, kind="stable")[..., :kk]  # (..., N, kk)
    order = np.ascontiguousarray(_front(order))  # (kk, ..., N)
    idx = order + _flat_offsets(lead + (1,), m) if lead else order

    def gather(a):  # a (..., M) at the selected targets: (kk, ..., N)
        return np.ascontiguousarray(a).reshape(-1).take(idx)

    sel_key = np.ascontiguousarray(key).reshape(-1).take(
        order + _flat_offsets(lead + (key.shape[-2],), m))
    # target minus robot, as the world-frame differences o - p (the same numbers as gathered
    # after subtracting every target)
    _rotate_into(rows[:kk, 0], rows[:kk, 1], gather(tx) - px, gather(ty) - py, ct, st)
    _rotate_into(rows[:kk, 2], rows[:kk, 3], gather(tvx) - vx, gather(tvy) - vy, ct, st)
    return sel_key, idx


def _mask_rows(rows, sel_key, kk: int) -> None:
    """Rows whose selected key is infinite (out of range) become zeros (as 0 * value)."""
    mask = np.isfinite(sel_key)
    if not mask.all():
        rows[:kk] *= mask[:, None].astype(np.float32)


def _nearest_obstacles_into(rows, surface: Surface, vx, vy, ct, st,
                            obstacle_range: float) -> None:
    """Rows ``(k, 6, ..., N)`` (entry-major) of the k obstacles with the smallest clearance
    within range, sorted by clearance (stable: ties by index), padded with zero rows, from the
    obstacles' ``surface`` at the robots' centres (``(..., N, K)``): the nearest boundary point
    ``-c n`` and the velocity relative to the robot's, in its body frame, and the clearance c."""
    clear = surface.clearance
    m = clear.shape[-1]
    kk = min(rows.shape[0], m)
    rows[kk:] = 0.0
    if kk == 0:
        return
    key = np.where(clear <= obstacle_range, clear, np.inf)
    order = np.argsort(key, axis=-1, kind="stable")[..., :kk]  # (..., N, kk)

    def pick(a):  # a (..., N, K) at the selected obstacles: (kk, ..., N)
        return _front(np.take_along_axis(a, order, axis=-1))

    c = pick(clear)
    _rotate_into(rows[:kk, 0], rows[:kk, 1], -c * pick(surface.normal[..., 0]),
                 -c * pick(surface.normal[..., 1]), ct, st)
    _rotate_into(rows[:kk, 2], rows[:kk, 3], pick(surface.velocity[..., 0]) - vx,
                 pick(surface.velocity[..., 1]) - vy, ct, st)
    rows[:kk, 4] = c
    rows[:kk, 5] = 1.0
    _mask_rows(rows, pick(key), kk)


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
    off = _flat_offsets(arr.shape[:nlead] + (1,) * (idx.ndim - nlead), arr.shape[nlead])
    flat = np.ascontiguousarray(arr).reshape((-1,) + arr.shape[nlead + 1:])
    # ``take`` along axis 0 is the same gather as ``flat[idx + off]``, without fancy indexing's
    # per-index overhead (about 15x faster for (B, N, k) indices into rows).
    return flat.take(idx + off, axis=0)


def _nearest_robots_dense_into(rows, px, py, vx, vy, ct, st, body_radius,
                               robot_range: float) -> None:
    """Rows ``(k, 6, ..., N)`` (entry-major) of the k nearest robots within range, from
    ``(N, N)`` tables, padded with zero rows."""
    n = px.shape[-1]
    lead = px.shape[:-1]
    kk = min(rows.shape[0], n)
    rows[kk:] = 0.0
    if kk == 0:
        return
    # The (N, N) table of hypot(p_j - p_i), from its upper triangle only: p_i - p_j is exactly
    # -(p_j - p_i) and hypot ignores the signs, so the table is symmetric bit for bit.
    iu, ju, up, lo = _triangle(n)
    d = np.hypot(px[..., ju] - px[..., iu], py[..., ju] - py[..., iu])
    d = np.where(d <= robot_range, d, np.inf)
    key = np.full(lead + (n * n,), np.inf)
    key[..., up] = d
    key[..., lo] = d
    key = key.reshape(lead + (n, n))
    sel_key, _ = _selected_rows_into(rows, key, kk, px, py, vx, vy, px, py, vx, vy, ct, st)
    rows[:kk, 4] = body_radius
    rows[:kk, 5] = 1.0
    _mask_rows(rows, sel_key, kk)


_TRIANGLES: dict[int, tuple] = {}


def _triangle(n: int):
    """``(i, j)`` of the pairs i < j, and their flat indices into (N, N) at [i, j] and [j, i]."""
    hit = _TRIANGLES.get(n)
    if hit is None:
        iu, ju = np.triu_indices(n, 1)
        hit = _TRIANGLES[n] = (iu, ju, iu * n + ju, ju * n + iu)
    return hit


def observe(
    layout: ObservationLayout,
    robots: np.ndarray,
    last_applied_norm: np.ndarray,
    predecessor: np.ndarray,
    slot_pos: np.ndarray,
    slot_vel: np.ndarray,
    obstacle_surface: Surface,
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
    lag_input_norm: np.ndarray | None = None,
    acceleration: np.ndarray | None = None,
    plant: float = 0.0,
    history: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | int]:
    """All robots' observations, ``(..., N, layout.size)`` float32, and the clipped-entry count.

    Leading batch axes ``...`` (e.g. B environments) broadcast through every argument.

    Args:
        robots: ``(..., N, 5)`` reduced states.
        last_applied_norm: ``(..., N, 2)`` applied commands divided by the limits.
        predecessor: ``(..., N)`` predecessor index per robot, -1 for the leader.
        slot_pos, slot_vel: ``(..., N, 2)`` desired position and velocity (world frame).
        obstacle_surface: the K obstacles seen from the robots' centres
            (``obstacles.surface_of(state, robots[..., :2])``: ``(..., N, K)`` clearances,
            ``(..., N, K, 2)`` normals and velocities).
        mode: ``(...)`` formation mode index.
        pairs: optional ordered robot pairs ``(i, j)`` over the flattened ``(..., N)`` robots
            containing every pair within ``robot_range`` (e.g. ``world.StepInfo.neighbors``);
            used above :data:`carformation_env.world.SPARSE_ABOVE` robots instead of a new search.
        velocity: optional ``(..., N, 2)`` centre velocities of ``robots``
            (``center_velocity(robots)``, e.g. ``ControlInfo.velocity``), to save recomputing.
        measured_predecessor: optional ``(..., N, 7)`` each robot's measurement of its
            predecessor [x, y, theta, vx, vy, ax, ay] (``ControlInfo.measured_predecessor``,
            noisy with sensor noise); the ``pred_*`` entries then use it instead of the exact
            state.
        lag_input_norm: ``(..., N, 2)`` the lag's input over the last step / limits (None:
            zeros).
        acceleration: ``(..., N, 2)`` measured centre accelerations, world frame (None: zeros).
        plant: the lag's pole exp(-dt/tau_f) (the ``plant`` entry).
        history: ``(..., N, H, 4)`` the ``history`` entry (``layout.history`` = H > 0).

    Returns:
        ``(obs, n_clipped)``; ``n_clipped`` is an int, or ``(...)`` ints with batch axes.
    """
    robots = np.asarray(robots, dtype=np.float64)
    n = robots.shape[-2]
    lead = robots.shape[:-2]
    nl = len(lead)
    sl = _slices(layout)
    # Built entry-major, E[entry] of shape (..., N), so that every write is a contiguous
    # (..., N) block (numpy's inner loops run over all robots, not over the entries of one
    # robot), and transposed to (..., N, D) once at the end. Entries are computed in float64
    # and rounded once, on assignment, into the float32 buffer.
    E = np.empty((layout.size,) + lead + (n,), dtype=np.float32)
    vel = center_velocity(robots) if velocity is None else velocity
    px, py = np.ascontiguousarray(robots[..., 0]), np.ascontiguousarray(robots[..., 1])
    vx, vy = np.ascontiguousarray(vel[..., 0]), np.ascontiguousarray(vel[..., 1])
    th = robots[..., THETA]
    ct, st, _, sp = trig(robots)
    E[sl["speed"].start] = robots[..., U]
    E[sl["yaw_rate"].start] = robots[..., U] * sp / wheelbase  # theta_dot
    E[sl["steering"].start] = robots[..., PHI]
    E[sl["last_command"]] = _front(np.asarray(last_applied_norm))
    predecessor = np.asarray(predecessor)
    has_pred = np.broadcast_to(predecessor >= 0, lead + (n,))
    if measured_predecessor is None:
        pidx = np.broadcast_to(np.where(predecessor >= 0, predecessor, 0), lead + (n,))
        p_pos = _take(robots[..., :2], pidx, nl)
        p_vel = _take(vel, pidx, nl)
        p_th = _take(th, pidx, nl)
    else:
        m = np.asarray(measured_predecessor, dtype=np.float64)
        p_pos, p_th, p_vel = m[..., 0:2], m[..., 2], m[..., 3:5]
    i = sl["pred_position"].start
    _rotate_into(E[i], E[i + 1], p_pos[..., 0] - px, p_pos[..., 1] - py, ct, st)
    i = sl["pred_velocity"].start
    _rotate_into(E[i], E[i + 1], p_vel[..., 0] - vx, p_vel[..., 1] - vy, ct, st)
    dth = p_th - th
    i = sl["pred_heading"].start
    E[i] = np.cos(dth)
    E[i + 1] = np.sin(dth)
    if not has_pred.all():  # no predecessor: zeros (as 0 * value)
        E[sl["pred_position"].start:sl["pred_heading"].stop] *= has_pred
    i = sl["slot_position"].start
    _rotate_into(E[i], E[i + 1], slot_pos[..., 0] - px, slot_pos[..., 1] - py, ct, st)
    i = sl["slot_velocity"].start
    _rotate_into(E[i], E[i + 1], slot_vel[..., 0] - vx, slot_vel[..., 1] - vy, ct, st)
    if layout.n_obstacles:
        rows = E[sl["obstacles"]].reshape((layout.n_obstacles, 6) + lead + (n,))
        _nearest_obstacles_into(rows, obstacle_surface, vx, vy, ct, st, obstacle_range)
    if layout.n_robots:
        if n > world.SPARSE_ABOVE:
            rows = _nearest_robots_sparse(robots[..., :2], vel, ct, st, body_radius,
                                          layout.n_robots, robot_range, pairs)
            E[sl["robots"]] = _front(rows.reshape(lead + (n, -1)))
        else:
            rows = E[sl["robots"]].reshape((layout.n_robots, 6) + lead + (n,))
            _nearest_robots_dense_into(rows, px, py, vx, vy, ct, st, body_radius, robot_range)
    if layout.n_modes:
        modes = np.arange(layout.n_modes).reshape((-1,) + (1,) * (nl + 1))
        E[sl["mode"]] = modes == np.asarray(mode)[..., None]
    if layout.base_command:
        E[sl["base_command"]] = _front(np.asarray(base_command_norm))
    i = sl["lag_input"].start
    if lag_input_norm is None:
        E[i:i + 2] = 0.0
    else:
        E[i:i + 2] = _front(np.asarray(lag_input_norm))
    i = sl["acceleration"].start
    if acceleration is None:
        E[i:i + 2] = 0.0
    else:
        _rotate_into(E[i], E[i + 1], acceleration[..., 0], acceleration[..., 1], ct, st)
    if layout.plant:
        E[sl["plant"]] = plant
    if layout.history:
        E[sl["history"]] = _front(np.asarray(history).reshape(lead + (n, 4 * layout.history)))
    # NaN never reaches an observation: it is counted as clipped and reported (set to 0).
    # Clipping the rounded values gives the same observation as rounding the clipped ones (the
    # bounds are float32 numbers); an entry is counted as clipped if its float32 value is out.
    # np.clip by its definition, min(max(x, lo), hi) (NaN stays NaN), without the wrapper and
    # its slower float32 loop.
    # The transpose to (..., N, D) is the first clip's read (one pass over E).
    natural = E.transpose(tuple(range(1, nl + 2)) + (0,))
    clipped = np.empty(lead + (n, layout.size), dtype=np.float32)
    np.maximum(natural, layout.low, out=clipped)
    np.minimum(clipped, layout.high, out=clipped)
    changed = clipped != natural
    if changed.any():
        n_clipped = np.count_nonzero(changed.reshape(lead + (-1,)), axis=-1)
        clipped[np.isnan(clipped)] = 0.0
    else:
        n_clipped = np.zeros(lead, dtype=np.intp)
    if not lead:
        n_clipped = int(n_clipped)
    return clipped, n_clipped
