"""The world step of B environments x N robots, as numba loops over the scalar equations.

One step is the phases of ``world.step_and_command``, in its order:

1. per robot: actuator chain (eq 13, eq 14-15, erratum 16), integration (RK4 or Euler,
   substeps), phi clamp;
2. per environment: formation switching on the pre-step signal (section 7, hysteresis, dwell,
   or the scenario's schedule) with the leader-progress blend clock; then the leader's reference
   time and its path there at the new state (:func:`env_reference`: phases 3 and 5 need it for
   the slots' path frame);
3. per robot: re-anchoring of the slots on the new predecessors where the formation changed;
4. per environment: obstacle motion (constant velocity or a path) to t + dt;
5. per robot: centre velocity and measured acceleration at the new state, and the path heading
   its slot's frame is turned towards (``FormationParams.slot_frame_path``);
6. per environment: the blend rate and progress q, the path's steady turning rate; and, for
   large formations, the cell lists of the robots;
7. per robot: contact reports (body overlap, nearest robot, obstacle clearance), the slot and
   formation error, the potential field (eq 21, corrected) and the tracking command (eq 8-10);
8. per environment: the switching signal of the new state.

Small formations (N <= ``world.SPARSE_ABOVE``, or an unlimited robot cut-off) visit every other
robot of the environment in increasing index, as the numpy reference's dense tables do; larger
ones visit the 3 x 3 neighbouring cells of a grid of side ``max(robot_cutoff, body diagonal)``
(a counting sort of the robots into a cell-start table of hashed cell slots, ``build_cells``,
so a cell's robots are found without a search: O(N) per environment, with the numpy core's
range cut-offs), and find the exact nearest robot by growing rings of cells
(all robots of the environment beyond ``NEAREST_RINGS`` rings, as the numpy core's fallback).

The per-robot functions are inlined into per-phase loops over a robot range
(``inline="always"``: a call per robot passing a dozen arrays costs more than the arithmetic it
does), which the drivers call once per environment or robot chunk. Data are plain arrays,
indexed in full (numba passes arrays without reference counting, but counts a reference for
every member access of a tuple and for every view, and threads sharing one buffer then contend
for its count): the scenario's scalars in ``par`` (indices ``P_*``), its tables (formations,
switching schedule, paths), and per robot / per environment rows of named columns (``R_*``,
``F_*``, ``E_*``, ``I_*``, ``O_*``). The drivers: :func:`step_serial` (loop over
environments), :func:`step_batch_parallel` (``prange`` over environments) and
:func:`step_env_parallel` (one environment, ``prange`` over robot chunks in every per-robot
phase). Nothing is allocated per robot. ``prange``'s index is unsigned: the threaded drivers
cast it to int64, so that they call the serial driver's compiled copies (an unsigned b or
robot range would compile the whole step again); for the same reason every driver passes b and
the first robot of a range as an int64 variable, never the literal 0 (numba types a literal
argument as a type of its own and compiles the callee again for it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from carformation_env.compiled.equations import (
    blend_rate,
    bodies_overlap,
    center_velocity,
    euler_step,
    heading_guard,
    lag_component,
    limit_steering,
    lookahead_time,
    obstacle_surface,
    obstacle_swirl,
    outer_loop,
    path_eval,
    path_heading_rate,
    repulsion_profile,
    rk4_step,
    rotate,
    saturate,
    smooth_step,
    spring_force,
    taper,
    vehicle_acceleration,
    vehicle_command,
    wrap_angle,
)
from carformation_env.control.formations import SPEED_FLOOR
from carformation_env.control.guards import NEAREST_NEWTON_STEPS, NEAREST_SAMPLES_SPACING

# ----------------------------------------------------------------------------- layouts
# par: the scenario's scalars (core.prepare)
(P_DT, P_LIM1, P_LIM2, P_PHI_MAX, P_LAG_MODE, P_LAG_A, P_LAG_H, P_RK4, P_SUBSTEPS,
 P_MASS, P_IL2, P_WHEELBASE, P_HALF_LENGTH, P_HALF_WIDTH, P_DIAG,
 P_C_MASS, P_C_INERTIA, P_C_WHEELBASE, P_C_IL2, P_C_CN,
 P_K1, P_K2, P_K3, P_K4, P_U_MIN, P_BOUND,
 P_K_P, P_K_D, P_R_R, P_ROBOT_CUTOFF, P_K_PO, P_K_DO, P_R_O, P_OBSTACLE_CUTOFF, P_DELTA,
 P_N_MODES, P_INIT_MODE, P_HYSTERESIS, P_DWELL, P_BLEND_TIME, P_LEADER_PROGRESS,
 P_MIN_RATE, P_SPARSE, P_CELL, P_KIND, P_C_KIND,
 P_GUARD, P_GUARD_WIDTH, P_GUARD_LOOKAHEAD, P_PATH_RATE, P_PATH_WINDOW, P_SWIRL, P_RELEASE,
 P_PREDICT, P_FORWARD, P_LOOKAHEAD, P_LEADER_WAIT, P_WAIT_WINDOW, P_OBS_LOOKAHEAD,
 P_PASSAGE, P_BLEND_COT, P_CHAIN_PASSES, P_BLEND_TURN, P_SLOT_FRAME, N_PAR) = range(65)
# rin (B, N, 8): per robot inputs
I_LAG_OUT, I_LAG_IN, I_COMMAND, I_OFFSET, N_IN = 0, 2, 4, 6, 8
# env_in (B, 7): per environment inputs (V_T_REF: the leader's reference time at t,
# ``leader_reference_time``, carried from the step before's E_T_REF or packed by
# ``reference_times``)
(V_T, V_STEP, V_MODE, V_MODE_TIME, V_ELAPSED, V_SIGNAL, V_T_REF, N_ENV_IN) = range(8)
# obs_in (B, K, 11): origin (x, y), velocity (x, y), kind, shape parameters (p0, p1), cos and
# sin of the orientation (the geometry of ``obstacles.surface``), centre (x, y) at t;
# obs_out (B, K, 4): centre, velocity at t + dt
O_ORIGIN, O_VEL, O_KIND, O_P0, O_P1, O_COS, O_SIN, O_POS, N_OBS_IN = 0, 2, 4, 5, 6, 7, 8, 9, 11
# rf (B, N, N_RF): per robot float outputs (pairs: x, y)
(R_LAG_OUT, R_LAG_IN, R_APPLIED, R_OFFSET, R_NEAR, R_CLEAR, R_FERR, R_RSLOT, R_SLOT, R_VD,
 R_AFF, R_FIELD, R_ADES, R_V, R_OFORCE, R_VEL, R_ACC, R_BASE, R_MEAS, R_TRIG, R_CHAIN, R_FRAME,
 N_RF) = (0, 2, 4, 6, 8, 9, 10, 11, 13, 15, 17, 19, 21, 23, 25, 26, 28, 30, 32, 39, 43, 45, 47)
# (R_CHAIN: scratch, the chain sums of d_from in blend_limit; R_FRAME: cos, sin of the path
# heading the slot's frame is turned towards, with slot_frame_path > 0)
# rb (B, N, N_RB): per robot flags
(F_SAT, F_LAGGED, F_LIMITED, F_OVERLAP, F_CLOSE, F_OBSTACLE, F_COLLISION, N_RB) = range(8)
# env_out (B, N_ENV): per environment outputs and scratch
(E_MODE, E_MODE_TIME, E_ELAPSED, E_SIGNAL, E_SWITCHED, E_FSUM, E_BLEND, E_RATE_PRE, E_EL_PRE,
 E_LEADER, E_RATE, E_Q, E_DQ, E_DDQ, E_GRID, E_OMEGA, E_T_REF, N_ENV) = (
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 15, 16, 17, 18, 19, 22, 23, 24)

NEAREST_RINGS = 6
"""Rings of cells searched for the nearest robot before falling back to all robots."""


# ----------------------------------------------------------------------------- phase 1
@njit(cache=True, error_model="numpy", inline="always")
def actuate_and_integrate(par, robots, rin, robots_out, rf, rb, b, i):
    """Actuator chain, then the plant over dt, for robot i of environment b."""
    lim1, lim2 = par[P_LIM1], par[P_LIM2]
    mode, a, h = int(par[P_LAG_MODE]), par[P_LAG_A], par[P_LAG_H]
    s1, s2, sat = saturate(rin[b, i, I_COMMAND], rin[b, i, I_COMMAND + 1], lim1, lim2)
    o1 = lag_component(mode, a, h, rin[b, i, I_LAG_OUT], rin[b, i, I_LAG_IN], s1, lim1)
    o2 = lag_component(mode, a, h, rin[b, i, I_LAG_OUT + 1], rin[b, i, I_LAG_IN + 1], s2, lim2)
    x, y, th, ph, u = robots[b, i, 0], robots[b, i, 1], robots[b, i, 2], robots[b, i, 3], \
        robots[b, i, 4]
    tau2, limited = limit_steering(o2, ph, par[P_DT], par[P_PHI_MAX])
    n_sub = int(par[P_SUBSTEPS])
    hs = par[P_DT] / n_sub
    M, il2, l, kind = par[P_MASS], par[P_IL2], par[P_WHEELBASE], int(par[P_KIND])
    for _ in range(n_sub):
        if par[P_RK4] != 0:
            x, y, th, ph, u = rk4_step(kind, x, y, th, ph, u, o1, tau2, hs, M, il2, l)
        else:
            x, y, th, ph, u = euler_step(kind, x, y, th, ph, u, o1, tau2, hs, M, il2, l)
    robots_out[b, i, 0] = x
    robots_out[b, i, 1] = y
    robots_out[b, i, 2] = th
    robots_out[b, i, 3] = min(max(ph, -par[P_PHI_MAX]), par[P_PHI_MAX])  # clamp_steering
    robots_out[b, i, 4] = u
    # (rows indexed in full, no views: a view counts a reference on the shared buffer)
    rf[b, i, R_LAG_OUT], rf[b, i, R_LAG_OUT + 1] = o1, o2  # the lag's own output (erratum 16)
    rf[b, i, R_LAG_IN], rf[b, i, R_LAG_IN + 1] = s1, s2
    rf[b, i, R_APPLIED], rf[b, i, R_APPLIED + 1] = o1, tau2
    rb[b, i, F_SAT] = sat
    rb[b, i, F_LAGGED] = abs(o1 - s1) > 1e-9 * lim1 or abs(o2 - s2) > 1e-9 * lim2
    rb[b, i, F_LIMITED] = limited


# ----------------------------------------------------------------------------- phase 2
@njit(cache=True, error_model="numpy", inline="always")
def surface_at(obs_in, obs_pos, b, k, px, py):
    """``obstacle_surface`` of obstacle k of environment b (centre ``obs_pos``) at (px, py)."""
    return obstacle_surface(int(obs_in[b, k, O_KIND]), obs_in[b, k, O_P0], obs_in[b, k, O_P1],
                            obs_in[b, k, O_COS], obs_in[b, k, O_SIN], px - obs_pos[b, k, 0],
                            py - obs_pos[b, k, 1])


@njit(cache=True, error_model="numpy", inline="always")
def point_signal(par, obs_in, b, px, py, T):
    """sum_k g(c_k - R_o) [1/m] at the point (px, py) with every obstacle of environment b
    moved on by its velocity for T seconds (T = 0: where it is): one robot's share of the
    switching signal (section 7)."""
    cut, R_o = par[P_OBSTACLE_CUTOFF], par[P_R_O]
    per = 0.0
    for k in range(obs_in.shape[1]):
        clear = obstacle_surface(
            int(obs_in[b, k, O_KIND]), obs_in[b, k, O_P0], obs_in[b, k, O_P1],
            obs_in[b, k, O_COS], obs_in[b, k, O_SIN],
            px - (obs_in[b, k, O_POS] + obs_in[b, k, O_VEL] * T),
            py - (obs_in[b, k, O_POS + 1] + obs_in[b, k, O_VEL + 1] * T))[0]
        if clear < cut:
            per += repulsion_profile(clear - R_o, cut - R_o, par[P_DELTA])
    return per


@njit(cache=True, error_model="numpy", inline="always")
def spring_surface(par, obs_in, b, k, ox, oy, okx, oky, px, py, vx, vy):
    """``(clearance, spring clearance, nx, ny)`` of obstacle k of environment b (centre
    (ox, oy), velocity (okx, oky)) at a robot at (px, py) moving at (vx, vy): the clearance,
    and the clearance and normal where eq (21)'s spring is evaluated, on the obstacle moved on
    relative to the robot by ``field.lookahead_shift`` (``FieldParams.obstacle_lookahead``,
    deviation 38; unmoved when off, static or moving away)."""
    kind, p0, p1 = int(obs_in[b, k, O_KIND]), obs_in[b, k, O_P0], obs_in[b, k, O_P1]
    ca, sa = obs_in[b, k, O_COS], obs_in[b, k, O_SIN]
    dx, dy = px - ox, py - oy
    clear, nx, ny = obstacle_surface(kind, p0, p1, ca, sa, dx, dy)
    horizon = par[P_OBS_LOOKAHEAD]
    if horizon > 0:
        wx, wy = okx - vx, oky - vy
        tau = lookahead_time(clear, nx, ny, okx, oky, wx, wy, horizon)
        if tau > 0:
            sc, snx, sny = obstacle_surface(kind, p0, p1, ca, sa, dx - wx * tau, dy - wy * tau)
            return clear, sc, snx, sny
    return clear, clear, nx, ny


@njit(cache=True, error_model="numpy", inline="always")
def obstacle_signal(par, robots, obs_in, b):
    """The switching signal sum_i sum_k g(c_ik - R_o) [1/m] of environment b (section 7; with
    the look-ahead, c_ik the spring clearance of :func:`spring_surface`)."""
    total = 0.0
    if par[P_OBS_LOOKAHEAD] <= 0:
        for i in range(robots.shape[1]):
            total += point_signal(par, obs_in, b, robots[b, i, 0], robots[b, i, 1], 0.0)
        return total
    cut, R_o = par[P_OBSTACLE_CUTOFF], par[P_R_O]
    for i in range(robots.shape[1]):
        th, ph = robots[b, i, 2], robots[b, i, 3]
        vx, vy = center_velocity(math.cos(th), math.sin(th), math.cos(ph), math.sin(ph),
                                 robots[b, i, 4])
        for k in range(obs_in.shape[1]):
            sc = spring_surface(par, obs_in, b, k, obs_in[b, k, O_POS], obs_in[b, k, O_POS + 1],
                                obs_in[b, k, O_VEL], obs_in[b, k, O_VEL + 1], robots[b, i, 0],
                                robots[b, i, 1], vx, vy)[1]
            if sc < cut:
                total += repulsion_profile(sc - R_o, cut - R_o, par[P_DELTA])
    return total


@njit(cache=True, error_model="numpy", inline="always")
def loosening_threshold(par, thresholds, mode):
    """``hysteresis`` x the threshold that tightened into ``mode`` (deviation 26; for mode 0
    the first one's)."""
    n_th = min(thresholds.shape[0], int(par[P_N_MODES]) - 1)
    return thresholds[min(max(mode - 1, 0), n_th - 1)] * par[P_HYSTERESIS]


@njit(cache=True, error_model="numpy", inline="always")
def next_mode(par, thresholds, mode, mode_time, signal):
    """Tighten at once to the highest level whose threshold the signal exceeds; loosen one
    level below ``hysteresis`` x the threshold after ``max(dwell_time, release_time)``
    (deviation 26; ``mode_time`` restarts where the signal is at or above that threshold, with
    ``release_time`` > 0, and ``predict_loosening`` may still veto a loosening: see
    :func:`switch_env`)."""
    n_th = min(thresholds.shape[0], int(par[P_N_MODES]) - 1)
    if n_th == 0:
        return mode
    level = 0
    for k in range(n_th):
        if signal > thresholds[k]:
            level += 1
    if level > mode:
        return level
    if mode > 0 and signal < loosening_threshold(par, thresholds, mode) and \
            mode_time >= max(par[P_DWELL], par[P_RELEASE]):
        return mode - 1
    return mode


@njit(cache=True, error_model="numpy", inline="always")
def passage_pending(par, robots, obs_in, b):
    """``world.passage_pending``: some robot of environment b is within ``passage_clearance``
    of an obstacle and closing on it (n . (v_i - v_k) < 0)."""
    for i in range(robots.shape[1]):
        th, ph = robots[b, i, 2], robots[b, i, 3]
        vx, vy = center_velocity(math.cos(th), math.sin(th), math.cos(ph), math.sin(ph),
                                 robots[b, i, 4])
        for k in range(obs_in.shape[1]):
            clear, nx, ny = obstacle_surface(
                int(obs_in[b, k, O_KIND]), obs_in[b, k, O_P0], obs_in[b, k, O_P1],
                obs_in[b, k, O_COS], obs_in[b, k, O_SIN],
                robots[b, i, 0] - obs_in[b, k, O_POS], robots[b, i, 1] - obs_in[b, k, O_POS + 1])
            if clear < par[P_PASSAGE] and \
                    nx * (vx - obs_in[b, k, O_VEL]) + ny * (vy - obs_in[b, k, O_VEL + 1]) < 0.0:
                return True
    return False


@njit(cache=True, error_model="numpy")
def loosen_signal(par, rigid, robots, obs_in, b, mode, lvx, lvy):
    """``world.loosen_signal`` of environment b at level ``mode`` > 0 (issue 15,
    ``predict_loosening``): the switching signal of formation ``mode - 1``'s slots placed
    rigidly (``rigid``, heading 0) around the leader's centre, turned to the leader path's
    heading atan2(lvy, lvx), now and ``loosen_lookahead`` ahead (the leader moved by its path
    velocity (lvx, lvy), every obstacle by its own), the larger of the two; inf while a passage
    is pending (``passage_clearance``). (Called, not inlined: only where a loosening is
    otherwise due.)"""
    if par[P_PASSAGE] > 0 and passage_pending(par, robots, obs_in, b):
        return math.inf
    psi = math.atan2(lvy, lvx)
    c, s = math.cos(psi), math.sin(psi)
    out = 0.0
    for T in (0.0, par[P_LOOKAHEAD]):
        total = 0.0
        for i in range(robots.shape[1]):
            ox, oy = rotate(c, s, rigid[mode - 1, i, 0], rigid[mode - 1, i, 1])
            total += point_signal(par, obs_in, b, robots[b, 0, 0] + ox + lvx * T,
                                  robots[b, 0, 1] + oy + lvy * T, T)
        out = total if T == 0.0 else max(out, total)
    return out


@njit(cache=True, error_model="numpy", inline="always")
def blend_limit(par, pred, rigid, src, col, rf, b, mode, elapsed, pvx, pvy, omega):
    """``switching.blend_limit``: the factor on the blend clock's rate (``blend_slot_angle``,
    faded out with the path's turning rate ``omega``), from d_from ``src[b, :, col:col + 2]``;
    the chain sums in ``rf[b, :, R_CHAIN]`` (robots in index order, ``P_CHAIN_PASSES`` times:
    1 where every predecessor precedes its follower)."""
    cot, bt = par[P_BLEND_COT], par[P_BLEND_TIME]
    if cot < 0 or bt <= 0 or not elapsed < bt:  # (off, or no blend under way: q' = 0)
        return 1.0
    sp = math.hypot(pvx, pvy)
    dq = smooth_step(elapsed / bt)[1]
    tx, ty = pvx / (sp if sp > 0 else 1.0), pvy / (sp if sp > 0 else 1.0)
    n = src.shape[1]
    for _ in range(int(par[P_CHAIN_PASSES])):
        for i in range(n):
            j = pred[mode, i]
            ax, ay = (rf[b, j, R_CHAIN], rf[b, j, R_CHAIN + 1]) if j > 0 else (0.0, 0.0)
            rf[b, i, R_CHAIN], rf[b, i, R_CHAIN + 1] = ax + src[b, i, col], \
                ay + src[b, i, col + 1]
    worst = -math.inf
    for i in range(n):
        Dx, Dy = rf[b, i, R_CHAIN], rf[b, i, R_CHAIN + 1]
        along = rigid[mode, i, 0] - (tx * Dx + ty * Dy)
        across = rigid[mode, i, 1] - (tx * Dy - ty * Dx)
        worst = max(worst, cot * abs(across) - along)
    need, room = dq * worst, sp * bt
    f0 = room / (need if need > 0 else 1.0) if need > room and sp > 1e-6 else 1.0
    return 1.0 - (1.0 - f0) * max(1.0 - abs(omega) * bt / par[P_BLEND_TURN], 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def switch_env(par, thresholds, sched_t, sched_mode, path_par, path_seg, path_nseg, rigid,
               pred, robots, rin, obs_in, env_in, rf, env_out, b):
    """The formation at t + dt (section 7, or the schedule) and the advanced timers."""
    e, dt = env_out[b], par[P_DT]
    signal = env_in[b, V_SIGNAL]
    t_new = (env_in[b, V_STEP] + 1) * dt
    th, ph = robots[b, 0, 2], robots[b, 0, 3]
    lvx, lvy = center_velocity(math.cos(th), math.sin(th), math.cos(ph), math.sin(ph),
                               robots[b, 0, 4])
    t_ref = env_in[b, V_T_REF]  # leader_reference_time at this state (env_in's packing)
    p = path_eval(path_par[0], path_seg[0], path_nseg[0], t_ref)
    mode = int(env_in[b, V_MODE])
    rate = blend_rate(lvx, lvy, p[2], p[3], par[P_LEADER_PROGRESS] != 0, par[P_MIN_RATE])
    if par[P_BLEND_COT] >= 0:  # no slot backwards along the path (switching.blend_limit)
        rate = rate * blend_limit(par, pred, rigid, rin, I_OFFSET, rf, b, mode,
                                  env_in[b, V_ELAPSED], p[2], p[3],
                                  path_heading_rate(p[2], p[3], p[4], p[5])[1])
    mode_time = env_in[b, V_MODE_TIME] + dt
    elapsed = env_in[b, V_ELAPSED] + dt * rate
    if sched_t.shape[0] > 0:  # a schedule replaces the automatic switching
        n_le = 0
        while n_le < sched_t.shape[0] and sched_t[n_le] <= t_new + 1e-9:
            n_le += 1
        new = sched_mode[n_le - 1] if n_le > 0 else int(par[P_INIT_MODE])
    else:
        n_th = min(thresholds.shape[0], int(par[P_N_MODES]) - 1)
        if par[P_RELEASE] > 0 and n_th > 0:  # the quiet timer (release_time)
            if signal >= loosening_threshold(par, thresholds, mode):
                mode_time = 0.0
        new = next_mode(par, thresholds, mode, mode_time, signal)
        if new < mode and par[P_PREDICT] != 0:  # would the looser formation meet an obstacle?
            ahead = loosen_signal(par, rigid, robots, obs_in, b, mode, p[2], p[3])
            if not ahead < loosening_threshold(par, thresholds, mode):
                new = mode
    changed = new != mode
    e[E_MODE] = new
    e[E_SWITCHED] = 1.0 if changed else 0.0
    e[E_MODE_TIME] = 0.0 if changed else mode_time
    e[E_ELAPSED] = 0.0 if changed else elapsed
    e[E_SIGNAL] = signal
    e[E_RATE_PRE] = rate
    e[E_EL_PRE] = elapsed


# ----------------------------------------------------------------------------- phase 3
@njit(cache=True, error_model="numpy", inline="always")
def blended_slot(par, offs, mode, i, ppx, ppy, c, s, ofx, ofy, q):
    """Slot of robot i: p_p + d_from + q (R(theta_p) mu_to - d_from) (deviation 27); the
    formation's p_p + R(theta_p) mu without a blend. Also R(theta_p) mu_to - d_from."""
    tx, ty = rotate(c, s, offs[mode, i, 0], offs[mode, i, 1])
    if par[P_BLEND_TIME] <= 0:
        return ppx + tx, ppy + ty, 0.0, 0.0
    dx, dy = tx - ofx, ty - ofy
    return ppx + ofx + q * dx, ppy + ofy + q * dy, dx, dy


@njit(cache=True, error_model="numpy", inline="always")
def frame_trig(path_par, path_seg, path_nseg, e, lag):
    """cos, sin of ``formations.path_frame_heading``: the leader path's heading at
    t_ref - lag / |v(t_ref)| (``e``: the environment's outputs, with the path at its reference
    time t_ref in E_LEADER and E_T_REF; deviation 42)."""
    speed = max(math.hypot(e[E_LEADER + 2], e[E_LEADER + 3]), SPEED_FLOOR)
    p = path_eval(path_par[0], path_seg[0], path_nseg[0], e[E_T_REF] - lag / speed)
    h = math.hypot(p[2], p[3])
    if h > 0:
        return p[2] / h, p[3] / h
    return 1.0, 0.0


@njit(cache=True, error_model="numpy", inline="always")
def slot_frame(c, s, fc, fs, w):
    """cos, sin of theta_p + w wrap(psi - theta_p): the slot's frame turned from the
    predecessor's heading (cos, sin c, s) towards the path's (fc, fs) (deviation 42)."""
    ang = math.atan2(s, c) + w * math.atan2(fs * c - fc * s, fc * c + fs * s)
    return math.cos(ang), math.sin(ang)


@njit(cache=True, error_model="numpy", inline="always")
def reanchor(par, path_par, path_seg, path_nseg, pred, offs, robots_out, rin, env_in, env_out,
             rf, b, i):
    """Where the formation changed: d_from = the slot at t + dt under the old formation minus the
    new predecessor's position, so the slot is continuous across the switch (deviation 27)."""
    switched = env_out[b, E_SWITCHED] != 0
    if not switched or i == 0:
        rf[b, i, R_OFFSET] = 0.0 if switched else rin[b, i, I_OFFSET]
        rf[b, i, R_OFFSET + 1] = 0.0 if switched else rin[b, i, I_OFFSET + 1]
        return
    old = int(env_in[b, V_MODE])
    j = max(pred[old, i], 0)
    th = robots_out[b, j, 2]
    c, s = math.cos(th), math.sin(th)
    if par[P_SLOT_FRAME] > 0:
        fc, fs = frame_trig(path_par, path_seg, path_nseg, env_out[b], offs[old, i, 2])
        c, s = slot_frame(c, s, fc, fs, par[P_SLOT_FRAME])
    bt = par[P_BLEND_TIME]
    q = smooth_step(env_out[b, E_EL_PRE] / bt)[0] if bt > 0 else 1.0
    sx, sy, _, _ = blended_slot(par, offs, old, i, robots_out[b, j, 0], robots_out[b, j, 1],
                                c, s, rin[b, i, I_OFFSET], rin[b, i, I_OFFSET + 1], q)
    k = max(pred[int(env_out[b, E_MODE]), i], 0)
    rf[b, i, R_OFFSET] = sx - robots_out[b, k, 0]
    rf[b, i, R_OFFSET + 1] = sy - robots_out[b, k, 1]


# ----------------------------------------------------------------------------- phase 4
@njit(cache=True, error_model="numpy", inline="always")
def move_obstacles(par, path_par, path_seg, path_nseg, obs_row, env_in, obs_in, obs_out, b):
    """Obstacle centres and velocities at t + dt: origin + v t, or their path."""
    t_new = (env_in[b, V_STEP] + 1) * par[P_DT]
    for k in range(obs_in.shape[1]):
        row = obs_row[k]
        if row < 0:
            vx, vy = obs_in[b, k, O_VEL], obs_in[b, k, O_VEL + 1]
            obs_out[b, k, 0] = obs_in[b, k, O_ORIGIN] + vx * t_new
            obs_out[b, k, 1] = obs_in[b, k, O_ORIGIN + 1] + vy * t_new
            obs_out[b, k, 2], obs_out[b, k, 3] = vx, vy
        else:
            p = path_eval(path_par[row], path_seg[row], path_nseg[row], t_new)
            obs_out[b, k, 0], obs_out[b, k, 1], obs_out[b, k, 2], obs_out[b, k, 3] = \
                p[0], p[1], p[2], p[3]


# ----------------------------------------------------------------------------- phase 5
@njit(cache=True, error_model="numpy", inline="always")
def kinematics(par, robots_out, rf, b, i):
    """Centre velocity and measured acceleration (the applied input, the assumed vehicle) of
    robot i at the new state; its trig for later phases."""
    th, ph, u = robots_out[b, i, 2], robots_out[b, i, 3], robots_out[b, i, 4]
    ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
    rf[b, i, R_TRIG], rf[b, i, R_TRIG + 1], rf[b, i, R_TRIG + 2], rf[b, i, R_TRIG + 3] = \
        ct, st, cp, sp
    rf[b, i, R_VEL], rf[b, i, R_VEL + 1] = center_velocity(ct, st, cp, sp, u)
    rf[b, i, R_ACC], rf[b, i, R_ACC + 1] = vehicle_acceleration(
        int(par[P_C_KIND]), ct, st, cp, sp, u, rf[b, i, R_APPLIED], rf[b, i, R_APPLIED + 1],
        par[P_C_MASS], par[P_C_INERTIA], par[P_C_WHEELBASE], par[P_C_IL2])


# ----------------------------------------------------------------------------- phase 6
@njit(cache=True, error_model="numpy", inline="always")
def env_reference(par, path_par, path_seg, path_nseg, robots_out, env_in, env_out, b):
    """The leader's reference at the new state: its time (t + dt, or held back with
    ``leader_wait``) in E_T_REF (the next step's V_T_REF) and the path there in E_LEADER."""
    e = env_out[b]
    t_ref = leader_reference_time(par, path_par, path_seg, path_nseg,
                                  (env_in[b, V_STEP] + 1) * par[P_DT], robots_out[b, 0, 0],
                                  robots_out[b, 0, 1])
    p = path_eval(path_par[0], path_seg[0], path_nseg[0], t_ref)
    for k in range(6):
        e[E_LEADER + k] = p[k]
    e[E_T_REF] = t_ref


@njit(cache=True, error_model="numpy", inline="always")
def env_targets(par, path_par, path_seg, path_nseg, pred, rigid, robots_out, env_in, rf, env_out,
                b):
    """At the new state (after :func:`env_reference`): the blend rate and the blend progress, and
    the path's steady turning rate."""
    e = env_out[b]
    t_ref = e[E_T_REF]
    p = e[E_LEADER:E_LEADER + 6]
    e[E_RATE] = blend_rate(rf[b, 0, R_VEL], rf[b, 0, R_VEL + 1], p[2], p[3],
                           par[P_LEADER_PROGRESS] != 0, par[P_MIN_RATE])
    if par[P_BLEND_COT] >= 0:  # (switching.blend_limit, on the new state's d_from)
        e[E_RATE] = e[E_RATE] * blend_limit(par, pred, rigid, rf, R_OFFSET, rf, b,
                                            int(e[E_MODE]), e[E_ELAPSED], p[2], p[3],
                                            path_heading_rate(p[2], p[3], p[4], p[5])[1])
    bt = par[P_BLEND_TIME]
    if bt > 0:
        e[E_Q], e[E_DQ], e[E_DDQ] = smooth_step(e[E_ELAPSED] / bt)
    else:
        e[E_Q], e[E_DQ], e[E_DDQ] = 1.0, 0.0, 0.0
    e[E_BLEND] = e[E_Q]
    e[E_OMEGA] = steady_path_rate(par, path_par, path_seg, path_nseg, p, t_ref)


@njit(cache=True, error_model="numpy", inline="always")
def leader_reference_time(par, path_par, path_seg, path_nseg, t, x, y):
    """``guards.leader_reference_time``: min(t, s + leader_wait), s the path time of the point
    nearest the leader's centre (x, y) over [t - window, t] (the nearest of the samples t,
    t - h, ..., ties to the latest, then Newton steps clipped to +-h); t with leader_wait inf."""
    wait = par[P_LEADER_WAIT]
    if not wait < math.inf:
        return t
    window, h = par[P_WAIT_WINDOW], NEAREST_SAMPLES_SPACING
    s, best = t, math.inf
    for k in range(int(math.floor(window / h + 1e-9)) + 1):
        tk = t - h * k
        q = path_eval(path_par[0], path_seg[0], path_nseg[0], tk)
        d2 = (q[0] - x) ** 2 + (q[1] - y) ** 2
        if d2 < best:
            s, best = tk, d2
    for _ in range(NEAREST_NEWTON_STEPS):
        q = path_eval(path_par[0], path_seg[0], path_nseg[0], s)
        ex, ey = q[0] - x, q[1] - y
        v2 = q[2] ** 2 + q[3] ** 2
        f = ex * q[2] + ey * q[3]
        df = max(v2 + ex * q[4] + ey * q[5], 0.5 * v2)
        step = f / df if df > 0 else 0.0
        s = s - min(max(step, -h), h)
    s = min(max(s, t - window), t)
    return min(t, s + wait)


@njit(cache=True, error_model="numpy", inline="always")
def steady_path_rate(par, path_par, path_seg, path_nseg, p, t):
    """The leader path's turning rate at time ``t`` (``p``: the path there), kept where
    steady: the smallest magnitude at t, t - window/2, t - window with the sign at t, 0 where
    the signs differ (``guards.steady_path_rate``)."""
    w0 = path_heading_rate(p[2], p[3], p[4], p[5])[1]
    window = par[P_PATH_WINDOW]
    if window <= 0:
        return w0
    mag = abs(w0)
    for f in (0.5, 1.0):
        q = path_eval(path_par[0], path_seg[0], path_nseg[0], t - f * window)
        w = path_heading_rate(q[2], q[3], q[4], q[5])[1]
        if not w * w0 > 0:
            return 0.0
        mag = min(mag, abs(w))
    return mag if w0 > 0 else -mag


@njit(cache=True, error_model="numpy", inline="always")
def cell_of(par, env_out, b, x, y):
    """The (column, row) of a point in environment b's grid, >= 1 (room for the -1 cells)."""
    h = par[P_CELL]
    return int((x - env_out[b, E_GRID]) / h) + 1, int((y - env_out[b, E_GRID + 1]) / h) + 1


@njit(cache=True, error_model="numpy", inline="always")
def cell_slot(cx, cy, mask):
    """The slot of cell (cx, cy) in a cell-start table of ``mask + 1`` (a power of two) slots:
    the spatial hash (cx p1 xor cy p2) mod size of Teschner et al. (2003), so that the table
    grows with the robots, not with the area they cover. Cells that share a slot are told apart
    by their keys."""
    return ((cx * 73856093) ^ (cy * 19349663)) & mask


@njit(cache=True, error_model="numpy", inline="always")
def build_cells(par, robots_out, env_out, keys, order, starts, b):
    """Cell lists of environment b by a counting sort into the cell-start table ``starts[b]``
    (no allocation): the robots of slot s (:func:`cell_slot`) are ``order[b, starts[b, s]:
    starts[b, s + 1]]`` in increasing index, ``keys[b]`` their cell keys column * rows + row."""
    n = robots_out.shape[1]
    x0, y0, y1 = robots_out[b, 0, 0], robots_out[b, 0, 1], robots_out[b, 0, 1]
    for i in range(n):
        x0 = min(x0, robots_out[b, i, 0])
        y0 = min(y0, robots_out[b, i, 1])
        y1 = max(y1, robots_out[b, i, 1])
    rows = int((y1 - y0) / par[P_CELL]) + 3
    env_out[b, E_GRID], env_out[b, E_GRID + 1], env_out[b, E_GRID + 2] = x0, y0, rows
    size = starts.shape[1] - 1
    for s in range(size + 1):
        starts[b, s] = 0
    for i in range(n):  # robots per slot, counted at the next slot's entry
        cx, cy = cell_of(par, env_out, b, robots_out[b, i, 0], robots_out[b, i, 1])
        starts[b, cell_slot(cx, cy, size - 1) + 1] += 1
    for s in range(size):  # the running sum: each slot's first position
        starts[b, s + 1] += starts[b, s]
    for i in range(n):  # in increasing index, each robot to its slot's next free position
        cx, cy = cell_of(par, env_out, b, robots_out[b, i, 0], robots_out[b, i, 1])
        s = cell_slot(cx, cy, size - 1)
        r = starts[b, s]
        order[b, r] = i
        keys[b, r] = cx * rows + cy
        starts[b, s] = r + 1
    for s in range(size, 0, -1):  # each entry now holds the next slot's start: shift back
        starts[b, s] = starts[b, s - 1]
    starts[b, 0] = 0


@njit(cache=True, error_model="numpy", inline="always")
def cell_run(starts, b, cx, cy, rows):
    """``(key, lo, hi)``: the key of cell (cx, cy) of a grid of ``rows`` rows and the
    positions ``[lo, hi)`` of its slot among environment b's robots (:func:`build_cells`; keep
    those of that key)."""
    s = cell_slot(cx, cy, starts.shape[1] - 2)
    return cx * rows + cy, starts[b, s], starts[b, s + 1]


# ----------------------------------------------------------------------------- phase 7
@njit(cache=True, error_model="numpy", inline="always")
def visit_pair(par, robots_out, rf, b, i, j, near, overlap, fx, fy, ws, fdx, fdy):
    """Robot j's contribution to robot i's sums: nearest distance, body overlap, and eq (21)'s
    agent term (spring sum, damping weight sum, weighted velocity sum). Returns the sums."""
    dx = robots_out[b, i, 0] - robots_out[b, j, 0]  # p_i - p_j
    dy = robots_out[b, i, 1] - robots_out[b, j, 1]
    R = math.sqrt(dx * dx + dy * dy)
    near = min(near, R)
    if R <= par[P_DIAG] and not overlap:
        overlap = bodies_overlap(dx, dy, rf[b, i, R_TRIG], rf[b, i, R_TRIG + 1],
                                 rf[b, j, R_TRIG], rf[b, j, R_TRIG + 1], par[P_HALF_LENGTH],
                                 par[P_HALF_WIDTH])
    cutoff, R_R = par[P_ROBOT_CUTOFF], par[P_R_R]
    if R < cutoff:
        gap = R - R_R
        sx, sy, _ = spring_force(dx, dy, R, gap, cutoff - R_R, par[P_K_P], par[P_DELTA])
        fx += sx
        fy += sy
        if par[P_K_D] > 0:
            w = par[P_K_D] * taper(max(gap, 0.0), cutoff - R_R)
            ws += w
            fdx += w * rf[b, j, R_VEL]
            fdy += w * rf[b, j, R_VEL + 1]
    return near, overlap, fx, fy, ws, fdx, fdy


@njit(cache=True, error_model="numpy", inline="always")
def nearer(robots_out, b, i, j, best):
    """min(best, |p_i - p_j|)."""
    dx = robots_out[b, i, 0] - robots_out[b, j, 0]
    dy = robots_out[b, i, 1] - robots_out[b, j, 1]
    return min(best, math.sqrt(dx * dx + dy * dy))


@njit(cache=True, error_model="numpy", inline="always")
def robot_neighbours(par, robots_out, rf, env_out, keys, order, starts, b, i):
    """Robot i's sums over every other robot (dense) or over those of the 3 x 3 cells around
    it (sparse), then the exact nearest robot by growing rings of cells (sparse):
    ``(nearest, overlap, spring x, spring y, damping weight, damping x, damping y)``."""
    n = robots_out.shape[1]
    near, overlap, fx, fy, ws, fdx, fdy = math.inf, False, 0.0, 0.0, 0.0, 0.0, 0.0
    if par[P_SPARSE] == 0:
        for j in range(n):
            if j != i:
                near, overlap, fx, fy, ws, fdx, fdy = visit_pair(
                    par, robots_out, rf, b, i, j, near, overlap, fx, fy, ws, fdx, fdy)
        return near, overlap, fx, fy, ws, fdx, fdy
    h = par[P_CELL]
    rows = int(env_out[b, E_GRID + 2])
    cx, cy = cell_of(par, env_out, b, robots_out[b, i, 0], robots_out[b, i, 1])
    for ring in range(NEAREST_RINGS + 1):
        if ring >= 2 and near <= (ring - 1) * h:
            break  # every robot beyond this ring is farther than the nearest found
        for ox in range(-ring, ring + 1):
            for oy in range(-ring, ring + 1):
                if max(abs(ox), abs(oy)) != ring or not 0 <= cy + oy < rows:
                    continue
                key, lo, hi = cell_run(starts, b, cx + ox, cy + oy, rows)
                for r in range(lo, hi):
                    j = order[b, r]
                    if j == i or keys[b, r] != key:
                        continue
                    if ring <= 1:
                        near, overlap, fx, fy, ws, fdx, fdy = visit_pair(
                            par, robots_out, rf, b, i, j, near, overlap, fx, fy, ws, fdx, fdy)
                    else:
                        near = nearer(robots_out, b, i, j, near)
    if near > NEAREST_RINGS * h:  # no robot within the rings: all of them
        for j in range(n):
            if j != i:
                near = nearer(robots_out, b, i, j, near)
    return near, overlap, fx, fy, ws, fdx, fdy


@njit(cache=True, error_model="numpy", inline="always")
def obstacle_terms(par, rf, obs_in, obs_out, b, i, px, py, vx, vy):
    """Eq (21)'s obstacle term on robot i (deviation 24: clearance from the surface) along each
    obstacle's outward normal (the geometry seam, :func:`obstacle_surface`), the nearest
    clearance and sum_k g (the robot's share of the switching signal)."""
    nearest = math.inf
    fx = fy = ws = fdx = fdy = g_sum = 0.0
    cut, R_o = par[P_OBSTACLE_CUTOFF], par[P_R_O]
    k_do = par[P_K_DO]
    for k in range(obs_out.shape[1]):
        clear, sclear, nx, ny = spring_surface(par, obs_in, b, k, obs_out[b, k, 0],
                                               obs_out[b, k, 1], obs_out[b, k, 2],
                                               obs_out[b, k, 3], px, py, vx, vy)
        nearest = min(nearest, clear)
        if sclear < cut:
            sx, sy, g = spring_force(nx, ny, 1.0, sclear - R_o, cut - R_o, par[P_K_PO],
                                     par[P_DELTA])
            fx += sx
            fy += sy
            g_sum += g
        if k_do > 0 and clear < cut:
            w = k_do * taper(max(clear - R_o, 0.0), cut - R_o)
            ws += w
            fdx += w * obs_out[b, k, 2]
            fdy += w * obs_out[b, k, 3]
    if k_do > 0:
        fx = fx + fdx - ws * vx
        fy = fy + fdy - ws * vy
    return fx, fy, nearest, g_sum


@njit(cache=True, error_model="numpy", inline="always")
def robot_reports_and_command(par, pred, offs, robots_out, rf, rb, noise, noisy, obs_in,
                              obs_out, env_out, keys, order, starts, b, i):
    """Robot i of environment b at the new state: reports, slot, field and command."""
    px, py = robots_out[b, i, 0], robots_out[b, i, 1]
    vx, vy = rf[b, i, R_VEL], rf[b, i, R_VEL + 1]
    # robots: contacts, nearest distance, eq (21) agent term
    near, overlap, frx, fry, ws, fdx, fdy = robot_neighbours(par, robots_out, rf, env_out, keys,
                                                             order, starts, b, i)
    if par[P_K_D] > 0:
        frx = frx + fdx - ws * vx
        fry = fry + fdy - ws * vy
    fox, foy, clear, g_sum = obstacle_terms(par, rf, obs_in, obs_out, b, i, px, py, vx, vy)
    rf[b, i, R_NEAR], rf[b, i, R_CLEAR], rf[b, i, R_OFORCE] = near, clear, g_sum
    close, hit = near < par[P_R_R], clear < par[P_R_O]
    rb[b, i, F_OVERLAP], rb[b, i, F_CLOSE], rb[b, i, F_OBSTACLE] = overlap, close, hit
    rb[b, i, F_COLLISION] = overlap or close or hit
    inv_m = 1.0 / par[P_C_MASS]  # the field's 1/M (erratum 21)
    fax, fay = frx * inv_m + fox * inv_m, fry * inv_m + foy * inv_m
    ct, st = rf[b, i, R_TRIG], rf[b, i, R_TRIG + 1]
    if par[P_SWIRL] > 0:  # an obstacle dead ahead pushes sideways too (guards.obstacle_swirl)
        wx, wy = obstacle_swirl(fox * inv_m, foy * inv_m, ct, st, par[P_SWIRL])
        fax, fay = fax + wx, fay + wy
    rf[b, i, R_FIELD], rf[b, i, R_FIELD + 1] = fax, fay
    # the slot (eq 19-20, deviation 27) from the predecessor's measurement (errata 18, 20)
    mode = int(env_out[b, E_MODE])
    j = max(pred[mode, i], 0)
    m0, m1, m2 = robots_out[b, j, 0], robots_out[b, j, 1], robots_out[b, j, 2]
    m3, m4 = rf[b, j, R_VEL], rf[b, j, R_VEL + 1]
    m5, m6 = rf[b, j, R_ACC], rf[b, j, R_ACC + 1]
    w_frame = par[P_SLOT_FRAME]
    if noisy:  # what the follower measures of its predecessor (zero row for the leader)
        m0, m1, m2 = m0 + noise[b, i, 0], m1 + noise[b, i, 1], m2 + noise[b, i, 2]
        m3, m4 = m3 + noise[b, i, 3], m4 + noise[b, i, 4]
        m5, m6 = m5 + noise[b, i, 5], m6 + noise[b, i, 6]
        c, s = math.cos(m2), math.sin(m2)
    else:
        c, s = rf[b, j, R_TRIG], rf[b, j, R_TRIG + 1]
    if w_frame > 0:  # turned towards the path's heading (slot_frame_path, deviation 42)
        c, s = slot_frame(c, s, rf[b, i, R_FRAME], rf[b, i, R_FRAME + 1], w_frame)
    M = R_MEAS
    rf[b, i, M], rf[b, i, M + 1], rf[b, i, M + 2], rf[b, i, M + 3] = m0, m1, m2, m3
    rf[b, i, M + 4], rf[b, i, M + 5], rf[b, i, M + 6] = m4, m5, m6
    ofx, ofy = rf[b, i, R_OFFSET], rf[b, i, R_OFFSET + 1]
    q, dq, ddq = env_out[b, E_Q], env_out[b, E_DQ], env_out[b, E_DDQ]
    sx, sy, dx, dy = blended_slot(par, offs, mode, i, m0, m1, c, s, ofx, ofy, q)
    bt = par[P_BLEND_TIME]
    k_rate = env_out[b, E_RATE] / bt if bt > 0 else 0.0
    vdx, vdy = m3 + dq * k_rate * dx, m4 + dq * k_rate * dy
    adx, ady = m5 + ddq * k_rate * k_rate * dx, m6 + ddq * k_rate * k_rate * dy
    L = E_LEADER
    psi = math.atan2(env_out[b, L + 3], env_out[b, L + 2])  # the path's heading
    if par[P_PATH_RATE] > 0:  # the formation turning with the path (guards.path_rate_terms)
        w = par[P_PATH_RATE] * env_out[b, E_OMEGA]
        ox, oy = sx - m0, sy - m1
        vdx, vdy = vdx - w * oy, vdy + w * ox
        adx, ady = adx - w * w * ox, ady - w * w * oy
    if i == 0:  # the leader tracks its path
        sx, sy, vdx, vdy = env_out[b, L], env_out[b, L + 1], env_out[b, L + 2], \
            env_out[b, L + 3]
        adx, ady = env_out[b, L + 4], env_out[b, L + 5]
    rf[b, i, R_SLOT], rf[b, i, R_SLOT + 1], rf[b, i, R_VD], rf[b, i, R_VD + 1] = \
        sx, sy, vdx, vdy
    rf[b, i, R_AFF], rf[b, i, R_AFF + 1] = adx, ady
    rx, ry = sx, sy  # the report's slot: the same without the noise
    if noisy and i > 0:
        rc, rs = rf[b, j, R_TRIG], rf[b, j, R_TRIG + 1]
        if w_frame > 0:
            rc, rs = slot_frame(rc, rs, rf[b, i, R_FRAME], rf[b, i, R_FRAME + 1], w_frame)
        rx, ry, _, _ = blended_slot(par, offs, mode, i, robots_out[b, j, 0],
                                    robots_out[b, j, 1], rc, rs, ofx, ofy, q)
    rf[b, i, R_RSLOT], rf[b, i, R_RSLOT + 1] = rx, ry
    rf[b, i, R_FERR] = math.hypot(px - rx, py - ry)
    # eq (8)-(10) on the desired acceleration plus the field
    tx, ty = adx + fax, ady + fay
    rf[b, i, R_ADES], rf[b, i, R_ADES + 1] = tx, ty
    Vx, Vy = outer_loop(px, py, vx, vy, sx, sy, vdx, vdy, tx, ty, par[P_K1], par[P_K2],
                        par[P_K3], par[P_K4], par[P_BOUND])
    if math.isfinite(par[P_GUARD]):  # the heading guard (guards.heading_guard)
        dev = wrap_angle(robots_out[b, i, 2] - psi) + par[P_GUARD_LOOKAHEAD] * \
            robots_out[b, i, 4] * rf[b, i, R_TRIG + 3] / par[P_C_WHEELBASE]
        Vx, Vy = heading_guard(ct, st, Vx, Vy, dev, par[P_GUARD], par[P_GUARD_WIDTH],
                               robots_out[b, i, 4], par[P_FORWARD])
    rf[b, i, R_V], rf[b, i, R_V + 1] = Vx, Vy
    rf[b, i, R_BASE], rf[b, i, R_BASE + 1] = vehicle_command(
        int(par[P_C_KIND]), rf[b, i, R_TRIG], rf[b, i, R_TRIG + 1], rf[b, i, R_TRIG + 2],
        rf[b, i, R_TRIG + 3], robots_out[b, i, 4], vx, vy, Vx, Vy, par[P_C_MASS], par[P_C_CN],
        par[P_C_WHEELBASE], par[P_U_MIN])


@njit(cache=True, error_model="numpy", inline="always")
def signal_sum(rf, env_out, b):
    """The switching signal of the new state: the robots' shares summed."""
    total = 0.0
    for i in range(rf.shape[1]):
        total += rf[b, i, R_OFORCE]
    env_out[b, E_FSUM] = total


# ----------------------------------------------------------------------------- drivers
@njit(cache=True, error_model="numpy")
def integrate_robots(par, robots, rin, robots_out, rf, rb, b, lo, hi):
    """Phase 1 for robots lo, ..., hi - 1 of environment b. (This and the other ``*_robots``
    phases are called once per environment or robot chunk, not inlined: one compiled copy for
    :func:`env_step` and :func:`step_env_parallel`.)"""
    for i in range(lo, hi):
        actuate_and_integrate(par, robots, rin, robots_out, rf, rb, b, i)


@njit(cache=True, error_model="numpy")
def kinematics_robots(par, path_par, path_seg, path_nseg, pred, offs, robots_out, rin, env_in,
                      env_out, rf, b, lo, hi):
    """Phases 3 and 5 for robots lo, ..., hi - 1 of environment b (with slot_frame_path, the
    path headings of the new state's formation for the slots' frames)."""
    mode = int(env_out[b, E_MODE])
    for i in range(lo, hi):
        reanchor(par, path_par, path_seg, path_nseg, pred, offs, robots_out, rin, env_in,
                 env_out, rf, b, i)
        kinematics(par, robots_out, rf, b, i)
        if par[P_SLOT_FRAME] > 0:
            rf[b, i, R_FRAME], rf[b, i, R_FRAME + 1] = frame_trig(
                path_par, path_seg, path_nseg, env_out[b], offs[mode, i, 2])


@njit(cache=True, error_model="numpy")
def command_robots(par, pred, offs, robots_out, rf, rb, noise, noisy, obs_in, obs_out, env_out,
                   keys, order, starts, b, lo, hi):
    """Phase 7 for robots lo, ..., hi - 1 of environment b."""
    for i in range(lo, hi):
        robot_reports_and_command(par, pred, offs, robots_out, rf, rb, noise, noisy, obs_in,
                                  obs_out, env_out, keys, order, starts, b, i)


@njit(cache=True, error_model="numpy")
def env_step(par, pred, offs, thresholds, sched_t, sched_mode, path_par, path_seg, path_nseg,
             obs_row, rigid, robots, rin, noise, noisy, obs_in, env_in, robots_out, rf, rb,
             obs_out, env_out, keys, order, starts, b):
    """Every phase of environment b, robot by robot."""
    n = robots.shape[1]
    lo = np.int64(0)  # (an int64, not the literal 0: the phases' copies of the chunk driver)
    integrate_robots(par, robots, rin, robots_out, rf, rb, b, lo, n)
    switch_env(par, thresholds, sched_t, sched_mode, path_par, path_seg, path_nseg, rigid,
               pred, robots, rin, obs_in, env_in, rf, env_out, b)
    env_reference(par, path_par, path_seg, path_nseg, robots_out, env_in, env_out, b)
    kinematics_robots(par, path_par, path_seg, path_nseg, pred, offs, robots_out, rin, env_in,
                      env_out, rf, b, lo, n)
    move_obstacles(par, path_par, path_seg, path_nseg, obs_row, env_in, obs_in, obs_out, b)
    env_targets(par, path_par, path_seg, path_nseg, pred, rigid, robots_out, env_in, rf,
                env_out, b)
    if par[P_SPARSE] != 0:
        build_cells(par, robots_out, env_out, keys, order, starts, b)
    command_robots(par, pred, offs, robots_out, rf, rb, noise, noisy, obs_in, obs_out, env_out,
                   keys, order, starts, b, lo, n)
    signal_sum(rf, env_out, b)


ROBOTS_ARG = 11
"""Position of ``robots`` among the drivers' arguments (those of :func:`env_step` but b)."""


@njit(cache=True, error_model="numpy")
def step_serial(*args):
    """All environments, one after the other (small calls: no thread start-up); ``args``:
    those of :func:`env_step` without b."""
    for b in range(args[ROBOTS_ARG].shape[0]):
        env_step(*args, b)


@njit(cache=True, error_model="numpy", parallel=True)
def step_batch_parallel(*args):
    """Environments in parallel (``prange``), each stepped robot by robot. (``prange``'s index
    is unsigned: cast to int64, else numba compiles :func:`env_step` a second time for it.)"""
    for b in prange(args[ROBOTS_ARG].shape[0]):
        env_step(*args, np.int64(b))


@njit(cache=True, error_model="numpy", parallel=True)
def step_env_parallel(par, pred, offs, thresholds, sched_t, sched_mode, path_par, path_seg,
                      path_nseg, obs_row, rigid, robots, rin, noise, noisy, obs_in, env_in,
                      robots_out, rf, rb, obs_out, env_out, keys, order, starts, chunk):
    """One large environment (b = 0): every per-robot phase in parallel over robot chunks (the
    phases' compiled copies of :func:`env_step`, on int64 robot ranges)."""
    n = robots.shape[1]
    b = np.int64(0)  # (not the literal 0: numba would compile every phase again for it)
    n_chunks = (n + chunk - 1) // chunk
    for c in prange(n_chunks):
        lo = np.int64(c) * chunk
        integrate_robots(par, robots, rin, robots_out, rf, rb, b, lo, min(n, lo + chunk))
    switch_env(par, thresholds, sched_t, sched_mode, path_par, path_seg, path_nseg, rigid,
               pred, robots, rin, obs_in, env_in, rf, env_out, b)
    env_reference(par, path_par, path_seg, path_nseg, robots_out, env_in, env_out, b)
    for c in prange(n_chunks):
        lo = np.int64(c) * chunk
        kinematics_robots(par, path_par, path_seg, path_nseg, pred, offs, robots_out, rin,
                          env_in, env_out, rf, b, lo, min(n, lo + chunk))
    move_obstacles(par, path_par, path_seg, path_nseg, obs_row, env_in, obs_in, obs_out, b)
    env_targets(par, path_par, path_seg, path_nseg, pred, rigid, robots_out, env_in, rf,
                env_out, b)
    if par[P_SPARSE] != 0:
        build_cells(par, robots_out, env_out, keys, order, starts, b)
    for c in prange(n_chunks):
        lo = np.int64(c) * chunk
        command_robots(par, pred, offs, robots_out, rf, rb, noise, noisy, obs_in, obs_out,
                       env_out, keys, order, starts, b, lo, min(n, lo + chunk))
    signal_sum(rf, env_out, b)


@njit(cache=True, error_model="numpy")
def reference_times(par, path_par, path_seg, path_nseg, robots, env_in):
    """``env_in[:, V_T_REF]``: :func:`leader_reference_time` of every environment at its time
    ``env_in[:, V_T]`` and leader ``robots[:, 0]`` (a step packed from a state; a carried step
    takes the previous step's E_T_REF, the same value)."""
    for b in range(robots.shape[0]):
        env_in[b, V_T_REF] = leader_reference_time(par, path_par, path_seg, path_nseg,
                                                   env_in[b, V_T], robots[b, 0, 0],
                                                   robots[b, 0, 1])


@njit(cache=True, error_model="numpy")
def signals(par, robots, obs_in, out):
    """The switching signal of every environment at ``robots`` (no ControlInfo at hand)."""
    for b in range(robots.shape[0]):
        out[b] = obstacle_signal(par, robots, obs_in, b)
