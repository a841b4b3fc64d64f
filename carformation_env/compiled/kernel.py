"""The world step of B environments x N robots, as numba loops over the scalar equations.

One step is the phases of ``world.step_and_command``, in its order:

1. per robot: actuator chain (eq 13, eq 14-15, erratum 16), integration (RK4 or Euler,
   substeps), phi clamp;
2. per environment: formation switching on the pre-step signal (section 7, hysteresis, dwell,
   or the scenario's schedule) with the leader-progress blend clock;
3. per robot: re-anchoring of the slots on the new predecessors where the formation changed;
4. per environment: obstacle motion (constant velocity or a path) to t + dt;
5. per robot: centre velocity and measured acceleration at the new state;
6. per environment: the leader's path at t + dt, the blend rate and progress q; and, for large
   formations, the sorted cell lists of the robots;
7. per robot: contact reports (body overlap, nearest robot, obstacle clearance), the slot and
   formation error, the potential field (eq 21, corrected) and the tracking command (eq 8-10);
8. per environment: the switching signal of the new state.

Small formations (N <= ``SPARSE_ABOVE``, or an unlimited robot cut-off) visit every other
robot of the environment in increasing index, as the numpy reference's dense tables do; larger
ones visit the 3 x 3 neighbouring cells of a grid of side ``max(robot_cutoff, body diagonal)``
(the robots sorted by cell key, cells found by binary search: O(N log N) per environment, with
the same range cut-offs), and find the exact nearest robot by growing rings of cells (falling
back to all robots of the environment beyond ``_NEAREST_RINGS`` rings).

The drivers: :func:`step_serial` (loop over environments), :func:`step_batch_parallel`
(``prange`` over environments) and :func:`step_env_parallel` (one environment, ``prange`` over
robot chunks in every per-robot phase). Arrays in, arrays out; nothing is allocated per robot.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from carformation_env.compiled.equations import (
    blend_rate,
    bodies_overlap,
    center_velocity,
    euler_step,
    lag_component,
    limit_steering,
    linearizing_command,
    outer_loop,
    path_eval,
    repulsion_profile,
    rk4_step,
    rotate,
    saturate,
    smooth_step,
    spring_force,
    taper,
    world_acceleration,
)

Tables = namedtuple("Tables", [
    # formations (M levels): predecessor (M, N) int64, offsets L [cos a, sin a] (M, N, 2)
    "pred", "offs", "n_modes", "init_mode",
    # switching (section 7)
    "thresholds", "hysteresis", "dwell_time", "blend_time", "leader_progress",
    "min_blend_rate", "sched_t", "sched_mode",
    # paths: row 0 the leader's, then the obstacles'; obs_row (K,): an obstacle's path row or -1
    "path_par", "path_seg", "path_nseg", "obs_row",
    # time, actuators, integrator
    "dt", "lim1", "lim2", "phi_max", "lag_mode", "lag_a", "lag_h", "rk4", "substeps",
    # the true vehicle (plant, bodies) and the controller's assumed one
    "mass", "inertia", "wheelbase", "il2", "half_length", "half_width", "diag",
    "c_mass", "c_inertia", "c_wheelbase", "c_il2", "c_cn",
    # controller (eq 8-10)
    "k1", "k2", "k3", "k4", "u_min", "bound",
    # field (eq 21)
    "k_p", "k_d", "R_R", "robot_cutoff", "k_po", "k_do", "R_o", "obstacle_cutoff", "delta",
    # large formations
    "sparse", "cell",
])
"""The scenario's constants (:func:`carformation_env.compiled.core.prepare`)."""

Inputs = namedtuple("Inputs", [
    "robots", "lag_out", "lag_in", "command", "obs_origin", "obs_vel", "obs_radii",
    "t", "step_count", "mode", "mode_time", "blend_offset", "blend_elapsed", "signal",
    "noise", "noisy",
])
"""The world state ``(B, ...)`` arrays, the command, the pre-step switching signal and the
sensor noise ``(B, N, 7)`` (read only if ``noisy``)."""

Outputs = namedtuple("Outputs", [
    # the new state
    "robots", "lag_out", "lag_in", "applied", "obs_pos", "obs_vel", "mode", "mode_time",
    "blend_offset", "blend_elapsed", "signal", "switched",
    # StepInfo (at the new state)
    "saturated", "lagged", "steering_limited", "body_overlap", "too_close",
    "obstacle_collision", "collision", "nearest_robot", "nearest_obstacle",
    "formation_error", "report_slot",
    # ControlInfo (at the new state)
    "slot", "desired_vel", "feedforward_acc", "field_acc", "desired_acc", "V",
    "obstacle_force", "obstacle_force_sum", "velocity", "acceleration", "blend", "base",
    "measured",
])
"""Everything the step writes, preallocated by the caller."""

Work = namedtuple("Work", [
    "rate", "elapsed",  # (B,): the pre-step blend rate and the advanced blend clock
    "env",  # (B, 10): leader path at t + dt (6), blend rate, q, q', q''
    "trig",  # (B, N, 4): cos theta, sin theta, cos phi, sin phi of the new state
    "keys", "order", "grid",  # cell lists: sorted keys (B, N), robot order (B, N), (B, 3)
])
"""Scratch arrays."""

_NEAREST_RINGS = 6
"""Rings of cells searched for the nearest robot before falling back to all robots."""


# ----------------------------------------------------------------------------- phase 1
@njit(cache=True)
def actuate_and_integrate(T, S, O, b, i):
    """Actuator chain, then the plant over dt, for robot i of environment b."""
    s1, s2, sat = saturate(S.command[b, i, 0], S.command[b, i, 1], T.lim1, T.lim2)
    o1 = lag_component(T.lag_mode, T.lag_a, T.lag_h, S.lag_out[b, i, 0], S.lag_in[b, i, 0], s1,
                       T.lim1)
    o2 = lag_component(T.lag_mode, T.lag_a, T.lag_h, S.lag_out[b, i, 1], S.lag_in[b, i, 1], s2,
                       T.lim2)
    lagged = abs(o1 - s1) > 1e-9 * T.lim1 or abs(o2 - s2) > 1e-9 * T.lim2
    x, y, th, ph, u = (S.robots[b, i, 0], S.robots[b, i, 1], S.robots[b, i, 2],
                       S.robots[b, i, 3], S.robots[b, i, 4])
    tau2, limited = limit_steering(o2, ph, T.dt, T.phi_max)
    h = T.dt / T.substeps
    for _ in range(T.substeps):
        if T.rk4:
            x, y, th, ph, u = rk4_step(x, y, th, ph, u, o1, tau2, h, T.mass, T.il2, T.wheelbase)
        else:
            x, y, th, ph, u = euler_step(x, y, th, ph, u, o1, tau2, h, T.mass, T.il2,
                                         T.wheelbase)
    O.robots[b, i, 0] = x
    O.robots[b, i, 1] = y
    O.robots[b, i, 2] = th
    O.robots[b, i, 3] = min(max(ph, -T.phi_max), T.phi_max)  # actuators.clamp_steering
    O.robots[b, i, 4] = u
    O.lag_out[b, i, 0] = o1
    O.lag_out[b, i, 1] = o2
    O.lag_in[b, i, 0] = s1
    O.lag_in[b, i, 1] = s2
    O.applied[b, i, 0] = o1
    O.applied[b, i, 1] = tau2
    O.saturated[b, i] = sat
    O.lagged[b, i] = lagged
    O.steering_limited[b, i] = limited


# ----------------------------------------------------------------------------- phase 2
@njit(cache=True)
def obstacle_signal(T, robots, obs_pos, obs_radii, b):
    """The switching signal sum_i sum_k g(c_ik - R_o) [1/m] of environment b (section 7)."""
    total = 0.0
    for i in range(robots.shape[1]):
        per = 0.0
        for k in range(obs_pos.shape[1]):
            dx = robots[b, i, 0] - obs_pos[b, k, 0]
            dy = robots[b, i, 1] - obs_pos[b, k, 1]
            clear = math.sqrt(dx * dx + dy * dy) - obs_radii[b, k]
            if clear < T.obstacle_cutoff:
                per += repulsion_profile(clear - T.R_o, T.obstacle_cutoff - T.R_o, T.delta)
        total += per
    return total


@njit(cache=True)
def next_mode(T, mode, mode_time, signal):
    """Tighten at once to the highest level whose threshold the signal exceeds; loosen one
    level below ``hysteresis`` x the threshold after ``dwell_time`` (deviation 26)."""
    n_th = min(T.thresholds.shape[0], T.n_modes - 1)
    if n_th == 0:
        return mode
    level = 0
    for k in range(n_th):
        if signal > T.thresholds[k]:
            level += 1
    lower = T.thresholds[min(max(mode - 1, 0), n_th - 1)] * T.hysteresis
    if level > mode:
        return level
    if mode > 0 and signal < lower and mode_time >= T.dwell_time:
        return mode - 1
    return mode


@njit(cache=True)
def switch_env(T, S, O, W, b):
    """The formation at t + dt (section 7 or the schedule) and the advanced timers."""
    signal = S.signal[b]
    O.signal[b] = signal
    t_new = (S.step_count[b] + 1) * T.dt
    c = S.robots[b, 0]
    lvx, lvy = center_velocity(math.cos(c[2]), math.sin(c[2]), math.cos(c[3]), math.sin(c[3]),
                               c[4])
    p = path_eval(T.path_par[0], T.path_seg[0], T.path_nseg[0], S.t[b])
    rate = blend_rate(lvx, lvy, p[2], p[3], T.leader_progress, T.min_blend_rate)
    mode_time = S.mode_time[b] + T.dt
    elapsed = S.blend_elapsed[b] + T.dt * rate
    mode = S.mode[b]
    if T.sched_t.shape[0] > 0:
        n_le = 0
        while n_le < T.sched_t.shape[0] and T.sched_t[n_le] <= t_new + 1e-9:
            n_le += 1
        new = T.sched_mode[n_le - 1] if n_le > 0 else T.init_mode
    else:
        new = next_mode(T, mode, mode_time, signal)
    changed = new != mode
    O.mode[b] = new
    O.switched[b] = changed
    O.mode_time[b] = 0.0 if changed else mode_time
    O.blend_elapsed[b] = 0.0 if changed else elapsed
    W.rate[b] = rate
    W.elapsed[b] = elapsed


# ----------------------------------------------------------------------------- phase 3
@njit(cache=True)
def blended_slot(T, mode, i, ppx, ppy, c, s, ofx, ofy, q):
    """Slot of robot i: p_p + d_from + q (R(theta_p) mu_to - d_from) (deviation 27); the
    formation's p_p + R(theta_p) mu without a blend. Also R(theta_p) mu_to - d_from."""
    tx, ty = rotate(c, s, T.offs[mode, i, 0], T.offs[mode, i, 1])
    if T.blend_time <= 0:
        return ppx + tx, ppy + ty, 0.0, 0.0
    dx, dy = tx - ofx, ty - ofy
    return ppx + ofx + q * dx, ppy + ofy + q * dy, dx, dy


@njit(cache=True)
def reanchor(T, S, O, W, b, i):
    """Where the formation changed: d_from = the slot at t + dt under the old formation minus the
    new predecessor's position, so the slot is continuous across the switch (deviation 27)."""
    if not O.switched[b] or i == 0:
        O.blend_offset[b, i, 0] = 0.0 if O.switched[b] else S.blend_offset[b, i, 0]
        O.blend_offset[b, i, 1] = 0.0 if O.switched[b] else S.blend_offset[b, i, 1]
        return
    old = S.mode[b]
    j = max(T.pred[old, i], 0)
    th = O.robots[b, j, 2]
    q = smooth_step(W.elapsed[b] / T.blend_time)[0] if T.blend_time > 0 else 1.0
    sx, sy, _, _ = blended_slot(T, old, i, O.robots[b, j, 0], O.robots[b, j, 1], math.cos(th),
                                math.sin(th), S.blend_offset[b, i, 0], S.blend_offset[b, i, 1],
                                q)
    k = max(T.pred[O.mode[b], i], 0)
    O.blend_offset[b, i, 0] = sx - O.robots[b, k, 0]
    O.blend_offset[b, i, 1] = sy - O.robots[b, k, 1]


# ----------------------------------------------------------------------------- phase 4
@njit(cache=True)
def move_obstacles(T, S, O, b):
    """Obstacle centres and velocities at t + dt: origin + v t, or their path."""
    t_new = (S.step_count[b] + 1) * T.dt
    for k in range(S.obs_origin.shape[1]):
        row = T.obs_row[k]
        if row < 0:
            O.obs_pos[b, k, 0] = S.obs_origin[b, k, 0] + S.obs_vel[b, k, 0] * t_new
            O.obs_pos[b, k, 1] = S.obs_origin[b, k, 1] + S.obs_vel[b, k, 1] * t_new
            O.obs_vel[b, k, 0] = S.obs_vel[b, k, 0]
            O.obs_vel[b, k, 1] = S.obs_vel[b, k, 1]
        else:
            p = path_eval(T.path_par[row], T.path_seg[row], T.path_nseg[row], t_new)
            O.obs_pos[b, k, 0] = p[0]
            O.obs_pos[b, k, 1] = p[1]
            O.obs_vel[b, k, 0] = p[2]
            O.obs_vel[b, k, 1] = p[3]


# ----------------------------------------------------------------------------- phase 5
@njit(cache=True)
def kinematics(T, O, W, b, i):
    """Centre velocity and measured acceleration (the applied input, the assumed vehicle) of
    robot i at the new state."""
    th, ph, u = O.robots[b, i, 2], O.robots[b, i, 3], O.robots[b, i, 4]
    ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
    W.trig[b, i, 0] = ct
    W.trig[b, i, 1] = st
    W.trig[b, i, 2] = cp
    W.trig[b, i, 3] = sp
    vx, vy = center_velocity(ct, st, cp, sp, u)
    O.velocity[b, i, 0] = vx
    O.velocity[b, i, 1] = vy
    ax, ay = world_acceleration(ct, st, cp, sp, u, O.applied[b, i, 0], O.applied[b, i, 1],
                                T.c_mass, T.c_inertia, T.c_wheelbase, T.c_il2)
    O.acceleration[b, i, 0] = ax
    O.acceleration[b, i, 1] = ay


# ----------------------------------------------------------------------------- phase 6
@njit(cache=True)
def env_targets(T, S, O, W, b):
    """The leader's path at t + dt, the blend rate at the new state and the blend progress."""
    t_new = (S.step_count[b] + 1) * T.dt
    p = path_eval(T.path_par[0], T.path_seg[0], T.path_nseg[0], t_new)
    for k in range(6):
        W.env[b, k] = p[k]
    W.env[b, 6] = blend_rate(O.velocity[b, 0, 0], O.velocity[b, 0, 1], p[2], p[3],
                             T.leader_progress, T.min_blend_rate)
    if T.blend_time > 0:
        q, dq, ddq = smooth_step(O.blend_elapsed[b] / T.blend_time)
    else:
        q, dq, ddq = 1.0, 0.0, 0.0
    W.env[b, 7] = q
    W.env[b, 8] = dq
    W.env[b, 9] = ddq
    O.blend[b] = q


@njit(cache=True)
def build_cells(T, O, W, b):
    """Sorted cell lists of environment b's robots: cell side ``T.cell``, key cx * ny + cy,
    ``W.keys[b]`` sorted with ``W.order[b]`` the robots in that order."""
    n = O.robots.shape[1]
    x0, y0 = O.robots[b, 0, 0], O.robots[b, 0, 1]
    y1 = y0
    for i in range(n):
        x0 = min(x0, O.robots[b, i, 0])
        y0 = min(y0, O.robots[b, i, 1])
        y1 = max(y1, O.robots[b, i, 1])
    ny = int((y1 - y0) / T.cell) + 3
    W.grid[b, 0] = x0
    W.grid[b, 1] = y0
    W.grid[b, 2] = ny
    for i in range(n):
        cx, cy = cell_of(T, W, b, O.robots[b, i, 0], O.robots[b, i, 1])
        W.keys[b, i] = cx * ny + cy
    order = np.argsort(W.keys[b], kind="mergesort")
    for r in range(n):
        W.order[b, r] = order[r]
    sorted_keys = W.keys[b][order]
    for r in range(n):
        W.keys[b, r] = sorted_keys[r]


@njit(cache=True)
def cell_of(T, W, b, x, y):
    """The (column, row) of a point, >= 1 (room for the -1 neighbours)."""
    return int((x - W.grid[b, 0]) / T.cell) + 1, int((y - W.grid[b, 1]) / T.cell) + 1


@njit(cache=True)
def cell_run(W, b, key):
    """``[lo, hi)``: the positions in the sorted robots of the cell ``key`` (binary search)."""
    keys = W.keys[b]
    lo, hi = 0, keys.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    end = lo
    while end < keys.shape[0] and keys[end] == key:
        end += 1
    return lo, end


# ----------------------------------------------------------------------------- phase 7
@njit(cache=True)
def visit_pair(T, O, W, b, i, j, acc):
    """Robot j's contribution to robot i: nearest distance, body overlap, eq (21) agent term.

    ``acc`` (7,) float: [nearest, overlap, spring x, spring y, damping weight, damping x, y]."""
    dx = O.robots[b, i, 0] - O.robots[b, j, 0]  # p_i - p_j
    dy = O.robots[b, i, 1] - O.robots[b, j, 1]
    R = math.sqrt(dx * dx + dy * dy)
    if R < acc[0]:
        acc[0] = R
    if R <= T.diag and acc[1] == 0.0:
        if bodies_overlap(dx, dy, W.trig[b, i, 0], W.trig[b, i, 1], W.trig[b, j, 0],
                          W.trig[b, j, 1], T.half_length, T.half_width):
            acc[1] = 1.0
    if R < T.robot_cutoff:
        gap = R - T.R_R
        fx, fy, _ = spring_force(dx, dy, R, gap, T.robot_cutoff - T.R_R, T.k_p, T.delta)
        acc[2] += fx
        acc[3] += fy
        if T.k_d > 0:
            w = T.k_d * taper(max(gap, 0.0), T.robot_cutoff - T.R_R)
            acc[4] += w
            acc[5] += w * O.velocity[b, j, 0]
            acc[6] += w * O.velocity[b, j, 1]


@njit(cache=True)
def robot_neighbours(T, O, W, b, i, acc):
    """Every other robot (dense) or those of the 3 x 3 cells around robot i (sparse), then the
    exact nearest robot by growing rings (sparse)."""
    n = O.robots.shape[1]
    acc[0] = math.inf
    for k in range(1, 7):
        acc[k] = 0.0
    if not T.sparse:
        for j in range(n):
            if j != i:
                visit_pair(T, O, W, b, i, j, acc)
        return
    ny = int(W.grid[b, 2])
    cx, cy = cell_of(T, W, b, O.robots[b, i, 0], O.robots[b, i, 1])
    for ring in range(_NEAREST_RINGS + 1):
        if ring >= 2 and acc[0] <= (ring - 1) * T.cell:
            return  # every robot beyond this ring is farther than the nearest found
        for ox in range(-ring, ring + 1):
            for oy in range(-ring, ring + 1):
                if max(abs(ox), abs(oy)) != ring or not 0 <= cy + oy < ny:
                    continue
                lo, hi = cell_run(W, b, (cx + ox) * ny + cy + oy)
                for r in range(lo, hi):
                    j = W.order[b, r]
                    if j == i:
                        continue
                    if ring <= 1:
                        visit_pair(T, O, W, b, i, j, acc)
                    else:
                        dx = O.robots[b, i, 0] - O.robots[b, j, 0]
                        dy = O.robots[b, i, 1] - O.robots[b, j, 1]
                        acc[0] = min(acc[0], math.sqrt(dx * dx + dy * dy))
    if acc[0] > _NEAREST_RINGS * T.cell:  # no robot within the rings: all of them
        for j in range(n):
            if j != i:
                dx = O.robots[b, i, 0] - O.robots[b, j, 0]
                dy = O.robots[b, i, 1] - O.robots[b, j, 1]
                acc[0] = min(acc[0], math.sqrt(dx * dx + dy * dy))


@njit(cache=True)
def robot_reports_and_command(T, S, O, W, b, i, acc):
    """Robot i of environment b at the new state: reports, slot, field and command."""
    px, py = O.robots[b, i, 0], O.robots[b, i, 1]
    vx, vy = O.velocity[b, i, 0], O.velocity[b, i, 1]
    # robots: contacts, nearest distance, eq (21) agent term
    robot_neighbours(T, O, W, b, i, acc)
    if T.k_d > 0:
        frx = acc[2] + acc[5] - acc[4] * vx
        fry = acc[3] + acc[6] - acc[4] * vy
    else:
        frx, fry = acc[2], acc[3]
    O.nearest_robot[b, i] = acc[0]
    O.body_overlap[b, i] = acc[1] != 0.0
    O.too_close[b, i] = acc[0] < T.R_R
    # obstacles: clearance, eq (21) obstacle term (deviation 24: clearance from the surface)
    nearest = math.inf
    fox = foy = ws = fdx = fdy = g_sum = 0.0
    ocut = T.obstacle_cutoff - T.R_o
    for k in range(O.obs_pos.shape[1]):
        dx = px - O.obs_pos[b, k, 0]
        dy = py - O.obs_pos[b, k, 1]
        D = math.sqrt(dx * dx + dy * dy)
        clear = D - S.obs_radii[b, k]
        nearest = min(nearest, clear)
        if clear < T.obstacle_cutoff:
            gap = clear - T.R_o
            fx, fy, g = spring_force(dx, dy, D, gap, ocut, T.k_po, T.delta)
            fox += fx
            foy += fy
            g_sum += g
            if T.k_do > 0:
                w = T.k_do * taper(max(gap, 0.0), ocut)
                ws += w
                fdx += w * O.obs_vel[b, k, 0]
                fdy += w * O.obs_vel[b, k, 1]
    if T.k_do > 0:
        fox = fox + fdx - ws * vx
        foy = foy + fdy - ws * vy
    O.nearest_obstacle[b, i] = nearest
    O.obstacle_collision[b, i] = nearest < T.R_o
    O.collision[b, i] = O.body_overlap[b, i] or O.too_close[b, i] or nearest < T.R_o
    O.obstacle_force[b, i] = g_sum
    inv_m = 1.0 / T.c_mass
    fax, fay = frx * inv_m + fox * inv_m, fry * inv_m + foy * inv_m
    O.field_acc[b, i, 0] = fax
    O.field_acc[b, i, 1] = fay
    # slots (deviation 27) from the predecessor's measurement (+ sensor noise)
    mode = O.mode[b]
    j = max(T.pred[mode, i], 0)
    e = W.env[b]
    q = e[7]
    k_rate = e[6] / T.blend_time if T.blend_time > 0 else 0.0
    mx, my, mth = O.robots[b, j, 0], O.robots[b, j, 1], O.robots[b, j, 2]
    mvx, mvy = O.velocity[b, j, 0], O.velocity[b, j, 1]
    max_, may = O.acceleration[b, j, 0], O.acceleration[b, j, 1]
    if S.noisy:  # what the follower measures of its predecessor (zero row for the leader)
        nz = S.noise[b, i]
        mx, my, mth = mx + nz[0], my + nz[1], mth + nz[2]
        mvx, mvy, max_, may = mvx + nz[3], mvy + nz[4], max_ + nz[5], may + nz[6]
    m = O.measured[b, i]
    m[0], m[1], m[2], m[3], m[4], m[5], m[6] = mx, my, mth, mvx, mvy, max_, may
    ofx, ofy = O.blend_offset[b, i, 0], O.blend_offset[b, i, 1]
    if S.noisy:
        c, s = math.cos(mth), math.sin(mth)
    else:
        c, s = W.trig[b, j, 0], W.trig[b, j, 1]
    sx, sy, dx, dy = blended_slot(T, mode, i, mx, my, c, s, ofx, ofy, q)
    vdx, vdy = mvx + e[8] * k_rate * dx, mvy + e[8] * k_rate * dy
    adx, ady = max_ + e[9] * k_rate * k_rate * dx, may + e[9] * k_rate * k_rate * dy
    if i == 0:  # the leader tracks its path
        sx, sy, vdx, vdy, adx, ady = e[0], e[1], e[2], e[3], e[4], e[5]
    O.slot[b, i, 0], O.slot[b, i, 1] = sx, sy
    O.desired_vel[b, i, 0], O.desired_vel[b, i, 1] = vdx, vdy
    O.feedforward_acc[b, i, 0], O.feedforward_acc[b, i, 1] = adx, ady
    # the report's slot: the same without the noise
    if S.noisy and i > 0:
        rx, ry, _, _ = blended_slot(T, mode, i, O.robots[b, j, 0], O.robots[b, j, 1],
                                    W.trig[b, j, 0], W.trig[b, j, 1], ofx, ofy, q)
    else:
        rx, ry = sx, sy
    O.report_slot[b, i, 0], O.report_slot[b, i, 1] = rx, ry
    O.formation_error[b, i] = math.hypot(px - rx, py - ry)
    # eq (8)-(10)
    tx, ty = adx + fax, ady + fay
    O.desired_acc[b, i, 0], O.desired_acc[b, i, 1] = tx, ty
    Vx, Vy = outer_loop(px, py, vx, vy, sx, sy, vdx, vdy, tx, ty, T.k1, T.k2, T.k3, T.k4,
                        T.bound)
    O.V[b, i, 0], O.V[b, i, 1] = Vx, Vy
    t = W.trig[b, i]
    c1, c2 = linearizing_command(t[0], t[1], t[2], t[3], O.robots[b, i, 4], vx, vy, Vx, Vy,
                                 T.c_mass, T.c_cn, T.c_wheelbase, T.u_min)
    O.base[b, i, 0], O.base[b, i, 1] = c1, c2


# ----------------------------------------------------------------------------- drivers
@njit(cache=True)
def env_step(T, S, O, W, b):
    """Every phase of environment b, robot by robot."""
    n = S.robots.shape[1]
    for i in range(n):
        actuate_and_integrate(T, S, O, b, i)
    switch_env(T, S, O, W, b)
    for i in range(n):
        reanchor(T, S, O, W, b, i)
    move_obstacles(T, S, O, b)
    for i in range(n):
        kinematics(T, O, W, b, i)
    env_targets(T, S, O, W, b)
    if T.sparse:
        build_cells(T, O, W, b)
    acc = np.empty(7)
    for i in range(n):
        robot_reports_and_command(T, S, O, W, b, i, acc)
    total = 0.0
    for i in range(n):
        total += O.obstacle_force[b, i]
    O.obstacle_force_sum[b] = total


@njit(cache=True)
def step_serial(T, S, O, W):
    """All environments, one after the other (small batches: no thread start-up)."""
    for b in range(S.robots.shape[0]):
        env_step(T, S, O, W, b)


@njit(cache=True, parallel=True)
def step_batch_parallel(T, S, O, W):
    """Environments in parallel (``prange``), each stepped robot by robot."""
    for b in prange(S.robots.shape[0]):
        env_step(T, S, O, W, b)


@njit(cache=True, parallel=True)
def step_env_parallel(T, S, O, W, chunk):
    """One large environment (b = 0): every per-robot phase in parallel over robot chunks."""
    n = S.robots.shape[1]
    n_chunks = (n + chunk - 1) // chunk
    for c in prange(n_chunks):
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            actuate_and_integrate(T, S, O, 0, i)
    switch_env(T, S, O, W, 0)
    for c in prange(n_chunks):
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            reanchor(T, S, O, W, 0, i)
            kinematics(T, O, W, 0, i)
    move_obstacles(T, S, O, 0)
    env_targets(T, S, O, W, 0)
    if T.sparse:
        build_cells(T, O, W, 0)
    for c in prange(n_chunks):
        acc = np.empty(7)
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            robot_reports_and_command(T, S, O, W, 0, i, acc)
    total = 0.0
    for i in range(n):
        total += O.obstacle_force[0, i]
    O.obstacle_force_sum[0] = total


@njit(cache=True)
def signals(T, robots, obs_pos, obs_radii, out):
    """The switching signal of every environment at ``robots`` (no ControlInfo at hand)."""
    for b in range(robots.shape[0]):
        out[b] = obstacle_signal(T, robots, obs_pos, obs_radii, b)
