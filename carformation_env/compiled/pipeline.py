"""The whole environment step in one numba call: actions, world, rewards, observations, infos.

``envs.pipeline.step`` with ``backend="compiled"`` calls ``compiled.entry.env_step`` (the Python
entry: the arrays, then one call of a driver below), which runs, for each of B environments
(one after the other; ``prange`` over robot chunks for one large one):

1. per robot (:func:`actions_and_history`): the agent's action clipped to [-1, 1] and flagged,
   the command before the actuators of the action mode (residual: base + a * scale; torque:
   a * limits; acceleration: eq (10)'s linearization of V = a * scale at the pre-step state),
   the actuator history pushed;
2. the world step and the scripted command at the new state (``kernel.env_step``: every phase
   of ``world.step_and_command``);
3. per robot (:func:`rewards_base_and_observation`): the reward terms (``envs/rewards.py``),
   the residual base at the new state (raw, eq (13), or eq (13) plus the lead compensation),
   the merged saturation flag, and the observation row (``envs/observations.py``'s table,
   rounded to float32, clipped into its Box, clipped entries counted, NaN to 0) with the K
   nearest obstacles by clearance and the K nearest robots within range (all other robots of
   a small formation; the 3 x 3 ... cells of the kernel's cell lists around it for a large
   one), nearest first, ties by index, as the numpy reference sorts them (stable);
4. per environment: the clipped-entry count.

The per-robot parts are small scalar functions of floats (no allocation, no Python objects):
the obstacle observation is :func:`obstacle_entry` (one obstacle through the geometry seam,
``kernel.surface_at``), the robot one :func:`robot_entry`. The numpy reference is
``envs.pipeline.numpy_step``; the two agree to ``tests/tolerance.py`` (``tests/envs/
test_pipeline.py``). The sensor noise is drawn in Python (``core.pack_step``), as the numpy core
draws it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import float32, njit, prange

from carformation_env.compiled import core, kernel
from carformation_env.compiled.equations import (
    center_velocity,
    saturate,
    vehicle_command,
)
from carformation_env.compiled.kernel import (
    E_GRID,
    E_MODE,
    F_COLLISION,
    F_OVERLAP,
    F_SAT,
    I_COMMAND,
    I_LAG_IN,
    P_C_CN,
    P_C_KIND,
    P_C_MASS,
    P_C_WHEELBASE,
    P_CELL,
    P_LIM1,
    P_LIM2,
    P_N_MODES,
    P_SPARSE,
    P_U_MIN,
    P_WHEELBASE,
    R_ACC,
    R_APPLIED,
    R_BASE,
    R_FERR,
    R_LAG_IN,
    R_MEAS,
    R_SLOT,
    R_TRIG,
    R_VD,
    R_VEL,
    cell_of,
    cell_run,
    surface_at,
)

__all__ = ["CompiledPipeline", "prepare_pipeline", "pipeline_serial", "pipeline_env_parallel",
           "pipeline_batch_parallel", "run_pipeline", "selection_scratch", "ACTION_CODES",
           "BASE_CODES"]

ACTION_CODES = {"torque": 0, "residual": 1, "acceleration": 2}
"""The kernel's branches by the action mode's code (``envs.actions.ACTIONS[name].code``; a
test checks they agree)."""
BASE_CODES = {"raw": 0, "saturated": 1, "lagcomp": 2}
"""The residual bases' codes in the kernel (``envs.config.RESIDUAL_BASES`` order)."""
A_TORQUE, A_RESIDUAL, A_ACCELERATION = 0, 1, 2
B_RAW, B_SATURATED, B_LAGCOMP = 0, 1, 2

# q: the env's scalars (prepare_pipeline)
(Q_MODE, Q_RESIDUAL, Q_BASE, Q_LAGCOMP, Q_SCALE1, Q_SCALE2, Q_ACC_SCALE, Q_W_FORMATION,
 Q_FORMATION_CAP, Q_W_COLLISION, Q_W_OVERLAP, Q_W_EFFORT, Q_W_RES_SAT, Q_OBSTACLE_RANGE,
 Q_ROBOT_RANGE, Q_BODY_RADIUS, Q_PLANT, Q_RINGS, N_Q) = range(19)
# lay: the observation's entry offsets (-1: absent), then its size
(L_SPEED, L_YAW_RATE, L_STEERING, L_LAST, L_PRED_POS, L_PRED_VEL, L_PRED_HEADING, L_SLOT_POS,
 L_SLOT_VEL, L_OBSTACLES, L_ROBOTS, L_MODE, L_BASE, L_LAG_INPUT, L_ACCELERATION, L_PLANT,
 L_HISTORY, L_K_OBSTACLES, L_K_ROBOTS, L_SIZE, N_L) = range(21)
_ENTRIES = ("speed", "yaw_rate", "steering", "last_command", "pred_position", "pred_velocity",
            "pred_heading", "slot_position", "slot_velocity", "obstacles", "robots", "mode",
            "base_command", "lag_input", "acceleration", "plant", "history")
# pin (B, N, N_PIN): per robot inputs besides the world's
PIN_BASE_USED, PIN_PRE_SAT, PIN_APPLIED, N_PIN = 0, 2, 3, 5
# pf (B, N, N_PF): per robot float outputs: the reward terms (envs.rewards.REWARD_TERMS
# order), their sum, the new residual base
(PF_FORMATION, PF_COLLISION, PF_OVERLAP, PF_EFFORT, PF_RES_SAT, PF_TOTAL, PF_BASE_USED,
 N_PF) = (0, 1, 2, 3, 4, 5, 6, 8)
# pb (B, N, N_PB): per robot flags: saturated (eq 13 of the chain or of the base),
# residual-caused saturation, action clipped, the new base's eq (13) flag
PB_SATURATED, PB_RES_SAT, PB_ACTION_CLIPPED, PB_PRE_SAT, N_PB = range(5)


class CompiledPipeline(NamedTuple):
    """An env config's constants for ``entry.env_step`` (:func:`prepare_pipeline`)."""

    prep: core.CompiledScenario
    q: np.ndarray
    """The scalars at ``Q_*``."""
    lay: np.ndarray
    """The observation's entry offsets at ``L_*`` (int64)."""
    low: np.ndarray
    high: np.ndarray
    """``(D,)`` float32 bounds of the observation Box."""
    history: int
    raw_base: bool


def prepare_pipeline(prep: core.CompiledScenario, *, action_code: int, residual: bool,
                     residual_base: str,
                     lagcomp_gain: float, residual_scale, acceleration_scale: float, rewards,
                     layout, obstacle_range: float, robot_range: float, body_radius: float,
                     plant: float) -> CompiledPipeline:
    """Pack an env config's constants (``envs.spec.build_spec`` calls it): the action mode's
    code (:data:`ACTION_CODES`) and whether it is a residual (then eq (13) counts against the
    agent only where the residual caused it), the residual base by name (:data:`BASE_CODES`),
    the reward weights
    (``RewardWeights``), the observation layout (``ObservationLayout``) and sensing ranges."""
    q = np.zeros(N_Q)
    h = prep.par[P_CELL]
    rings = math.ceil(robot_range / h) if math.isfinite(robot_range) else -1
    if action_code not in ACTION_CODES.values():
        raise ValueError(f"action_code must be one of {sorted(ACTION_CODES.values())}, got "
                         f"{action_code!r}")
    for i, v in ((Q_MODE, action_code), (Q_RESIDUAL, residual),
                 (Q_BASE, BASE_CODES[residual_base]),
                 (Q_LAGCOMP, lagcomp_gain), (Q_SCALE1, residual_scale[0]),
                 (Q_SCALE2, residual_scale[1]), (Q_ACC_SCALE, acceleration_scale),
                 (Q_W_FORMATION, rewards.formation), (Q_FORMATION_CAP, rewards.formation_cap),
                 (Q_W_COLLISION, rewards.collision), (Q_W_OVERLAP, rewards.overlap),
                 (Q_W_EFFORT, rewards.effort), (Q_W_RES_SAT, rewards.residual_saturation),
                 (Q_OBSTACLE_RANGE, obstacle_range), (Q_ROBOT_RANGE, robot_range),
                 (Q_BODY_RADIUS, body_radius), (Q_PLANT, plant), (Q_RINGS, rings)):
        q[i] = float(v)
    lay = np.full(N_L, -1, dtype=np.int64)
    sl = layout.slices()
    for i, name in enumerate(_ENTRIES):
        if name in sl:
            lay[i] = sl[name].start
    lay[L_K_OBSTACLES], lay[L_K_ROBOTS] = layout.n_obstacles, layout.n_robots
    lay[L_SIZE] = layout.size
    if layout.n_modes != int(prep.par[P_N_MODES]):
        raise ValueError(f"layout has {layout.n_modes} modes, the scenario "
                         f"{int(prep.par[P_N_MODES])}")
    return CompiledPipeline(prep, q, lay, np.asarray(layout.low, dtype=np.float32),
                            np.asarray(layout.high, dtype=np.float32), layout.history,
                            residual_base == "raw")


# ----------------------------------------------------------------------------- part 1
@njit(cache=True, error_model="numpy", inline="always")
def actions_and_history(q, par, act_idx, actions, robots, rin, pin, hist_in, hist_out, pb, pf,
                        b, i):
    """Robot i of environment b before the world step: its command (``rin``'s command
    columns; the scripted base stays for a robot without an action) and its history rows."""
    lim1, lim2 = par[P_LIM1], par[P_LIM2]
    H = hist_in.shape[2]
    for h in range(H - 1, 0, -1):  # push_history: the lag's input and the applied input in front
        for c in range(4):
            hist_out[b, i, h, c] = hist_in[b, i, h - 1, c]
    if H > 0:
        hist_out[b, i, 0, 0] = rin[b, i, I_LAG_IN] / lim1
        hist_out[b, i, 0, 1] = rin[b, i, I_LAG_IN + 1] / lim2
        hist_out[b, i, 0, 2] = pin[b, i, PIN_APPLIED] / lim1
        hist_out[b, i, 0, 3] = pin[b, i, PIN_APPLIED + 1] / lim2
    j = act_idx[i]
    clipped, effort = False, 0.0
    if j >= 0:
        a0, a1 = actions[b, j, 0], actions[b, j, 1]
        c0, c1 = min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)
        clipped = c0 != a0 or c1 != a1
        effort = c0 * c0 + c1 * c1
        mode = int(q[Q_MODE])
        if mode == A_RESIDUAL:
            u0 = pin[b, i, PIN_BASE_USED] + c0 * q[Q_SCALE1]
            u1 = pin[b, i, PIN_BASE_USED + 1] + c1 * q[Q_SCALE2]
        elif mode == A_TORQUE:
            u0, u1 = c0 * lim1, c1 * lim2
        else:  # eq (10) with V = a * acceleration_scale, the assumed vehicle (and its model)
            th, ph, u = robots[b, i, 2], robots[b, i, 3], robots[b, i, 4]
            ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
            xd, yd = center_velocity(ct, st, cp, sp, u)
            u0, u1 = vehicle_command(int(par[P_C_KIND]), ct, st, cp, sp, u, xd, yd,
                                     c0 * q[Q_ACC_SCALE], c1 * q[Q_ACC_SCALE], par[P_C_MASS],
                                     par[P_C_CN], par[P_C_WHEELBASE], par[P_U_MIN])
        rin[b, i, I_COMMAND], rin[b, i, I_COMMAND + 1] = u0, u1
    pb[b, i, PB_ACTION_CLIPPED] = clipped
    pf[b, i, PF_EFFORT] = effort  # |a|^2 until part 3 weighs it


# ----------------------------------------------------------------------------- part 3
@njit(cache=True, error_model="numpy", inline="always")
def put(obs, low, high, b, i, d, value):
    """obs[b, i, d] = the float32 value clipped into [low, high] (NaN: 0); 1 if it changed.
    (Branch-free, with numba's ``float32``: numpy's float32 constructor of a variable is slow
    kernel.)"""
    x = float32(value)
    y = x if x >= low[d] else low[d]
    y = y if y <= high[d] else high[d]
    y = y if x == x else float32(0.0)
    obs[b, i, d] = y
    return 0 if y == x else 1


@njit(cache=True, error_model="numpy", inline="always")
def put_rotated(obs, low, high, b, i, d, x, y, ct, st):
    """The world vector (x, y) in the body frame of heading (cos, sin) = (ct, st), at d, d + 1."""
    return put(obs, low, high, b, i, d, ct * x + st * y) + \
        put(obs, low, high, b, i, d + 1, -st * x + ct * y)


@njit(cache=True, error_model="numpy", inline="always")
def obstacle_entry(obs_in, obs_out, b, k, px, py, sensing_range):
    """Obstacle k as robot (px, py) sees it, from the geometry seam (``kernel.surface_at``):
    its clearance c (inf beyond ``sensing_range``: the sort key), c itself and the nearest
    boundary point relative to the robot, -c n (world frame)."""
    c, nx, ny = surface_at(obs_in, obs_out, b, k, px, py)
    return (c if c <= sensing_range else math.inf), c, -c * nx, -c * ny


@njit(cache=True, error_model="numpy", inline="always")
def robot_entry(robots_out, b, i, j, sensing_range):
    """Robot j as robot i sees it: the centre distance (inf beyond ``sensing_range`` and for
    j = i) and the world-frame offset p_j - p_i. (The distance only sorts and cuts: ``sqrt``,
    several times faster than ``hypot``, which the numpy reference uses; they may differ in the
    last bit.)"""
    dx = robots_out[b, j, 0] - robots_out[b, i, 0]
    dy = robots_out[b, j, 1] - robots_out[b, i, 1]
    d = math.sqrt(dx * dx + dy * dy)
    return (d if d <= sensing_range and j != i else math.inf), dx, dy


@njit(cache=True, error_model="numpy", inline="always")
def before(key, idx, other_key, other_idx):
    """(key, idx) comes before (other_key, other_idx) in the stable order (by key, then
    index)."""
    return key < other_key or (key == other_key and idx < other_idx)


@njit(cache=True, error_model="numpy", inline="always")
def insert_nearest(sel, b, i, kk, count, key, idx):
    """Insert candidate ``idx`` of sort key ``key`` into robot i's list of the ``kk`` nearest
    so far (``sel[b, i, :kk]`` the keys in the stable order, ``sel[b, i, kk:2 kk]`` the
    indices), of which ``count`` are filled; returns the new count. One pass over the
    candidates selects the kk nearest (a candidate is visited once, whatever the order)."""
    if count == kk and not before(key, idx, sel[b, i, kk - 1], sel[b, i, 2 * kk - 1]):
        return count
    pos = count if count < kk else kk - 1
    while pos > 0 and before(key, idx, sel[b, i, pos - 1], sel[b, i, kk + pos - 1]):
        sel[b, i, pos] = sel[b, i, pos - 1]
        sel[b, i, kk + pos] = sel[b, i, kk + pos - 1]
        pos -= 1
    sel[b, i, pos] = key
    sel[b, i, kk + pos] = idx
    return count + 1 if count < kk else kk


@njit(cache=True, error_model="numpy", inline="always")
def observe_obstacles(q, lay, low, high, obs_in, obs_out, sel, obs, b, i, px, py, vx, vy, ct,
                      st):
    """The K nearest obstacles by clearance (within range; ties by index), zero-padded: the
    nearest boundary point and the velocity relative to the robot's, in its body frame, the
    clearance and the mask (``envs/observations.py``)."""
    d0, kk = lay[L_OBSTACLES], lay[L_K_OBSTACLES]
    rng = q[Q_OBSTACLE_RANGE]
    count = 0
    for k in range(obs_out.shape[1]):
        key, _, _, _ = obstacle_entry(obs_in, obs_out, b, k, px, py, rng)
        if key < math.inf:
            count = insert_nearest(sel, b, i, kk, count, key, k)
    n_clip = 0
    for r in range(kk):
        d = d0 + 6 * r
        if r >= count:
            for c in range(6):
                obs[b, i, d + c] = float32(0.0)
            continue
        k = int(sel[b, i, kk + r])
        _, clear, dx, dy = obstacle_entry(obs_in, obs_out, b, k, px, py, rng)
        n_clip += put_rotated(obs, low, high, b, i, d, dx, dy, ct, st)
        n_clip += put_rotated(obs, low, high, b, i, d + 2, obs_out[b, k, 2] - vx,
                              obs_out[b, k, 3] - vy, ct, st)
        n_clip += put(obs, low, high, b, i, d + 4, clear)
        n_clip += put(obs, low, high, b, i, d + 5, 1.0)
    return n_clip


@njit(cache=True, error_model="numpy", inline="always")
def cell_gap(p, origin, h, c):
    """The distance along one axis from the coordinate p to the cells c of a grid of side h
    from ``origin`` (``kernel.cell_of``: cell c spans [origin + (c - 1) h, origin + c h)); 0
    inside."""
    return max(origin + (c - 1) * h - p, p - (origin + c * h), 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def nearest_robots(q, par, robots_out, env_out, keys, order, starts, sel, b, i, kk):
    """Robot i's kk nearest robots within range (by distance, then index) into ``sel``
    (:func:`insert_nearest`); returns how many. All robots of a small formation; for a large
    one the robots of the cells within range (those nearer than the range, :func:`cell_gap`),
    from the kernel's cell lists (each cell's slot of the cell-start table,
    ``kernel.cell_run``)."""
    n = robots_out.shape[1]
    rng = q[Q_ROBOT_RANGE]
    rings = int(q[Q_RINGS])
    count = 0
    if par[P_SPARSE] == 0 or rings < 0:
        for j in range(n):
            key, _, _ = robot_entry(robots_out, b, i, j, rng)
            if key < math.inf:
                count = insert_nearest(sel, b, i, kk, count, key, j)
        return count
    rows = int(env_out[b, E_GRID + 2])
    px, py, h = robots_out[b, i, 0], robots_out[b, i, 1], par[P_CELL]
    gx, gy = env_out[b, E_GRID], env_out[b, E_GRID + 1]
    cx, cy = cell_of(par, env_out, b, px, py)
    reach = rng + 1e-6 * h  # (a margin for the rounding of a robot's cell)
    for x in range(cx - rings, cx + rings + 1):
        ex = cell_gap(px, gx, h, x)
        for y in range(max(cy - rings, 0), min(cy + rings, rows - 1) + 1):
            ey = cell_gap(py, gy, h, y)
            if ex * ex + ey * ey > reach * reach:
                continue  # the whole cell is out of range
            cell, lo, hi = cell_run(starts, b, x, y, rows)
            for r in range(lo, hi):
                if keys[b, r] == cell:
                    j = order[b, r]
                    key, _, _ = robot_entry(robots_out, b, i, j, rng)
                    if key < math.inf:
                        count = insert_nearest(sel, b, i, kk, count, key, j)
    return count


@njit(cache=True, error_model="numpy", inline="always")
def observe_robots(q, par, lay, low, high, robots_out, rf, env_out, keys, order, starts, sel,
                   obs, b, i, vx, vy, ct, st):
    """The K nearest robots within range (ties by index), zero-padded."""
    d0, kk = lay[L_ROBOTS], lay[L_K_ROBOTS]
    count = nearest_robots(q, par, robots_out, env_out, keys, order, starts, sel, b, i, kk)
    n_clip = 0
    for r in range(kk):
        d = d0 + 6 * r
        if r >= count:
            for c in range(6):
                obs[b, i, d + c] = float32(0.0)
            continue
        j = int(sel[b, i, kk + r])
        _, dx, dy = robot_entry(robots_out, b, i, j, q[Q_ROBOT_RANGE])
        n_clip += put_rotated(obs, low, high, b, i, d, dx, dy, ct, st)
        n_clip += put_rotated(obs, low, high, b, i, d + 2, rf[b, j, R_VEL] - vx,
                              rf[b, j, R_VEL + 1] - vy, ct, st)
        n_clip += put(obs, low, high, b, i, d + 4, q[Q_BODY_RADIUS])
        n_clip += put(obs, low, high, b, i, d + 5, 1.0)
    return n_clip


@njit(cache=True, error_model="numpy", inline="always")
def rewards_and_base(q, par, rf, rb, pin, pf, pb, b, i):
    """Robot i's reward terms (``envs/rewards.py``), merged saturation flag and the residual
    base at the new state (``envs.pipeline.residual_base``)."""
    lim1, lim2 = par[P_LIM1], par[P_LIM2]
    sat = rb[b, i, F_SAT]
    kind = int(q[Q_BASE])
    if q[Q_RESIDUAL] != 0:  # the saturation the residual caused
        over = abs(pin[b, i, PIN_BASE_USED]) > lim1 or abs(pin[b, i, PIN_BASE_USED + 1]) > lim2
        res_sat = sat and not over
    else:
        res_sat = sat
    formation = -q[Q_W_FORMATION] * min(rf[b, i, R_FERR], q[Q_FORMATION_CAP])
    collision = -q[Q_W_COLLISION] * (1.0 if rb[b, i, F_COLLISION] else 0.0)
    overlap = -q[Q_W_OVERLAP] * (1.0 if rb[b, i, F_OVERLAP] else 0.0)
    effort = -q[Q_W_EFFORT] * pf[b, i, PF_EFFORT]
    residual = -q[Q_W_RES_SAT] * (1.0 if res_sat else 0.0)
    pf[b, i, PF_FORMATION], pf[b, i, PF_COLLISION], pf[b, i, PF_OVERLAP] = \
        formation, collision, overlap
    pf[b, i, PF_EFFORT], pf[b, i, PF_RES_SAT] = effort, residual
    pf[b, i, PF_TOTAL] = formation + collision + overlap + effort + residual
    pb[b, i, PB_RES_SAT] = res_sat
    pb[b, i, PB_SATURATED] = sat or (kind != B_RAW and pin[b, i, PIN_PRE_SAT] != 0.0)
    s1, s2 = rf[b, i, R_BASE], rf[b, i, R_BASE + 1]
    flag = False
    if kind != B_RAW:
        s1, s2, flag = saturate(s1, s2, lim1, lim2)
        if kind == B_LAGCOMP:
            k = q[Q_LAGCOMP]
            s1 = s1 + min(max(k * (s1 - rf[b, i, R_APPLIED]), -lim1), lim1)
            s2 = s2 + min(max(k * (s2 - rf[b, i, R_APPLIED + 1]), -lim2), lim2)
    pf[b, i, PF_BASE_USED], pf[b, i, PF_BASE_USED + 1] = s1, s2
    pb[b, i, PB_PRE_SAT] = flag


@njit(cache=True, error_model="numpy", inline="always")
def observation(q, par, lay, low, high, pred, robots_out, rf, obs_in, obs_out, env_out, keys,
                order, starts, pf, hist_out, sel, obs, b, i):
    """Robot i's observation row (``envs/observations.py``); returns the clipped entries."""
    lim1, lim2 = par[P_LIM1], par[P_LIM2]
    px, py, th = robots_out[b, i, 0], robots_out[b, i, 1], robots_out[b, i, 2]
    u = robots_out[b, i, 4]
    ct, st, sp = rf[b, i, R_TRIG], rf[b, i, R_TRIG + 1], rf[b, i, R_TRIG + 3]
    vx, vy = rf[b, i, R_VEL], rf[b, i, R_VEL + 1]
    n = put(obs, low, high, b, i, lay[L_SPEED], u)
    n += put(obs, low, high, b, i, lay[L_YAW_RATE], u * sp / par[P_WHEELBASE])
    n += put(obs, low, high, b, i, lay[L_STEERING], robots_out[b, i, 3])
    n += put(obs, low, high, b, i, lay[L_LAST], rf[b, i, R_APPLIED] / lim1)
    n += put(obs, low, high, b, i, lay[L_LAST] + 1, rf[b, i, R_APPLIED + 1] / lim2)
    mode = int(env_out[b, E_MODE])
    if pred[mode, i] >= 0:  # the predecessor as measured (noisy with sensor noise)
        M = R_MEAS
        n += put_rotated(obs, low, high, b, i, lay[L_PRED_POS], rf[b, i, M] - px,
                         rf[b, i, M + 1] - py, ct, st)
        n += put_rotated(obs, low, high, b, i, lay[L_PRED_VEL], rf[b, i, M + 3] - vx,
                         rf[b, i, M + 4] - vy, ct, st)
        dth = rf[b, i, M + 2] - th
        n += put(obs, low, high, b, i, lay[L_PRED_HEADING], math.cos(dth))
        n += put(obs, low, high, b, i, lay[L_PRED_HEADING] + 1, math.sin(dth))
    else:  # the leader: zeros
        for c in range(6):
            obs[b, i, lay[L_PRED_POS] + c] = float32(0.0)
    n += put_rotated(obs, low, high, b, i, lay[L_SLOT_POS], rf[b, i, R_SLOT] - px,
                     rf[b, i, R_SLOT + 1] - py, ct, st)
    n += put_rotated(obs, low, high, b, i, lay[L_SLOT_VEL], rf[b, i, R_VD] - vx,
                     rf[b, i, R_VD + 1] - vy, ct, st)
    if lay[L_K_OBSTACLES] > 0:
        n += observe_obstacles(q, lay, low, high, obs_in, obs_out, sel, obs, b, i, px, py, vx,
                               vy, ct, st)
    if lay[L_K_ROBOTS] > 0:
        n += observe_robots(q, par, lay, low, high, robots_out, rf, env_out, keys, order,
                            starts, sel, obs, b, i, vx, vy, ct, st)
    for m in range(int(par[P_N_MODES])):
        obs[b, i, lay[L_MODE] + m] = float32(1.0 if m == mode else 0.0)
    if lay[L_BASE] >= 0:
        n += put(obs, low, high, b, i, lay[L_BASE], pf[b, i, PF_BASE_USED] / lim1)
        n += put(obs, low, high, b, i, lay[L_BASE] + 1, pf[b, i, PF_BASE_USED + 1] / lim2)
    n += put(obs, low, high, b, i, lay[L_LAG_INPUT], rf[b, i, R_LAG_IN] / lim1)
    n += put(obs, low, high, b, i, lay[L_LAG_INPUT] + 1, rf[b, i, R_LAG_IN + 1] / lim2)
    n += put_rotated(obs, low, high, b, i, lay[L_ACCELERATION], rf[b, i, R_ACC],
                     rf[b, i, R_ACC + 1], ct, st)
    if lay[L_PLANT] >= 0:
        n += put(obs, low, high, b, i, lay[L_PLANT], q[Q_PLANT])
    if lay[L_HISTORY] >= 0:
        for h in range(hist_out.shape[2]):
            for c in range(4):
                n += put(obs, low, high, b, i, lay[L_HISTORY] + 4 * h + c, hist_out[b, i, h, c])
    return n


# ----------------------------------------------------------------------------- drivers
@njit(cache=True, error_model="numpy")
def before_step(q, par, act_idx, actions, robots, rin, pin, hist_in, hist_out, pb, pf, b, lo,
                hi):
    """Part 1 for robots lo, ..., hi - 1 of environment b."""
    for i in range(lo, hi):
        actions_and_history(q, par, act_idx, actions, robots, rin, pin, hist_in, hist_out, pb,
                            pf, b, i)


@njit(cache=True, error_model="numpy")
def after_step(q, lay, low, high, par, pred, robots_out, rf, rb, obs_in, obs_out, env_out,
               keys, order, starts, pin, pf, pb, hist_out, sel, obs, nclip, b, lo, hi):
    """Part 3 for robots lo, ..., hi - 1 of environment b. (This and :func:`before_step` are
    called, not inlined, once per environment or robot chunk: compiled once for the three
    drivers, which keeps their compile time down; a call per robot would cost more than the
    reward terms.)"""
    for i in range(lo, hi):
        rewards_and_base(q, par, rf, rb, pin, pf, pb, b, i)
        nclip[b, i] = observation(q, par, lay, low, high, pred, robots_out, rf, obs_in, obs_out,
                                  env_out, keys, order, starts, pf, hist_out, sel, obs, b, i)


@njit(cache=True, error_model="numpy")
def pipeline_env(q, lay, low, high, act_idx, actions, pin, hist_in, hist_out, pf, pb, obs,
                 nclip, sel, par, pred, offs, thresholds, sched_t, sched_mode, path_par,
                 path_seg, path_nseg, obs_row, rigid, robots, rin, noise, noisy, obs_in, env_in,
                 robots_out, rf, rb, obs_out, env_out, keys, order, starts, b):
    """Every part of environment b, robot by robot. Everything it writes is row b of its
    outputs (and of the scratch ``sel``, ``keys``, ``order``), so environments may run on
    several threads at once."""
    n = robots.shape[1]
    lo = np.int64(0)  # (an int64, not the literal 0: the parts' copies of the chunk driver)
    before_step(q, par, act_idx, actions, robots, rin, pin, hist_in, hist_out, pb, pf, b, lo, n)
    kernel.env_step(par, pred, offs, thresholds, sched_t, sched_mode, path_par, path_seg,
                    path_nseg, obs_row, rigid, robots, rin, noise, noisy, obs_in, env_in,
                    robots_out, rf, rb, obs_out, env_out, keys, order, starts, b)
    after_step(q, lay, low, high, par, pred, robots_out, rf, rb, obs_in, obs_out, env_out, keys,
               order, starts, pin, pf, pb, hist_out, sel, obs, nclip, b, lo, n)


ROBOTS_ARG = 25
"""Position of ``robots`` among the drivers' arguments (those of :func:`pipeline_env`)."""


@njit(cache=True, error_model="numpy")
def pipeline_serial(*args):
    """All environments, one after the other."""
    for b in range(args[ROBOTS_ARG].shape[0]):
        pipeline_env(*args, b)


@njit(cache=True, error_model="numpy", parallel=True)
def pipeline_batch_parallel(*args):
    """Environments in parallel (``prange``): the same machine code of :func:`pipeline_env`
    per environment as :func:`pipeline_serial`'s, on rows no other environment touches, so
    the two give the same bits (``tests/envs/test_pipeline.py``)."""
    for b in prange(args[ROBOTS_ARG].shape[0]):
        pipeline_env(*args, np.int64(b))  # (int64: the serial driver's compiled copy)


@njit(cache=True, error_model="numpy", parallel=True)
def pipeline_env_parallel(q, lay, low, high, act_idx, actions, pin, hist_in, hist_out, pf, pb,
                          obs, nclip, sel, par, pred, offs, thresholds, sched_t, sched_mode,
                          path_par, path_seg, path_nseg, obs_row, rigid, robots, rin, noise,
                          noisy, obs_in, env_in, robots_out, rf, rb, obs_out, env_out, keys,
                          order, starts, chunk):
    """One large environment (b = 0): parts 1 and 3 in parallel over robot chunks around the
    world step's robot-chunk driver."""
    n = robots.shape[1]
    b = np.int64(0)  # (not the literal 0: numba would compile parts 1 and 3 again for it)
    n_chunks = (n + chunk - 1) // chunk
    for c in prange(n_chunks):
        lo = np.int64(c) * chunk  # (int64 ranges: the serial driver's compiled copies)
        before_step(q, par, act_idx, actions, robots, rin, pin, hist_in, hist_out, pb, pf, b,
                    lo, min(n, lo + chunk))
    kernel.step_env_parallel(par, pred, offs, thresholds, sched_t, sched_mode, path_par,
                             path_seg, path_nseg, obs_row, rigid, robots, rin, noise, noisy,
                             obs_in, env_in, robots_out, rf, rb, obs_out, env_out, keys, order,
                             starts, chunk)
    for c in prange(n_chunks):
        lo = np.int64(c) * chunk
        after_step(q, lay, low, high, par, pred, robots_out, rf, rb, obs_in, obs_out, env_out,
                   keys, order, starts, pin, pf, pb, hist_out, sel, obs, nclip, b, lo,
                   min(n, lo + chunk))


# ----------------------------------------------------------------------------- scratch, driver
def selection_scratch(lay: np.ndarray, B: int, n: int) -> np.ndarray:
    """``(B, N, 2 K)`` float64, each robot's list of its K nearest obstacles or robots while
    the observation selects them (``insert_nearest``; K the larger of the two counts)."""
    k = max(int(lay[L_K_OBSTACLES]), int(lay[L_K_ROBOTS]), 1)
    return np.empty((B, n, 2 * k))


def run_pipeline(full: tuple) -> None:
    """The pipeline's driver for ``full`` (:func:`pipeline_env`'s arguments but b), by
    ``core.driver``: one thread, threads over environments for a batch, or threads over robot
    chunks for one large environment."""
    B, n = full[ROBOTS_ARG].shape[:2]
    how = core.driver(B, n)
    if how == "serial":
        pipeline_serial(*full)
    elif how == "chunks":
        pipeline_env_parallel(*full, core.CHUNK)
    else:
        pipeline_batch_parallel(*full)
