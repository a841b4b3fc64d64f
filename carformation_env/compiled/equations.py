"""The per-robot equations as scalar numba functions (floats in, a tuple of floats out).

Each function evaluates one equation of ``docs/model.md`` / ``docs/paper-reproduction.md`` for
one robot (or one robot pair, one robot-obstacle pair, one environment's path), citing the
equation and the erratum of the project's model-and-errata spec, in the same order of operations
as the numpy reference (``carformation_env.dynamics``, ``actuators``, ``integrators``,
``control.*``), so that the two agree to a few ulps. None of them allocates or touches a Python
object: they take floats (and, for the paths, plain float arrays) and return tuples of floats, so
``numba.cuda.jit(device=True)`` could compile the same source. ``NUMBA_DISABLE_JIT=1`` runs them
as plain Python.
"""

from __future__ import annotations

import math

from numba import njit

# Path kinds of ``path_eval`` (the row layout is :func:`carformation_env.compiled.core.prepare`'s).
PATH_LINE, PATH_SINUSOID, PATH_CIRCLE, PATH_POLYLINE = 0, 1, 2, 3
# Lag modes of ``lag_step``.
LAG_NONE, LAG_EXACT, LAG_PAPER = 0, 1, 2
LAG_TOL = 1e-9
"""Relative tolerance below which the lag did not act (``actuators._LAG_TOL``)."""
# Vehicle models (``VehicleParams.model``, carformation_env.vehicles) the kernel runs, by the
# kind code the dispatchers below branch on (``vehicle_derivative_trig``, ``vehicle_command``,
# ``vehicle_acceleration``).
VEHICLE_DYNAMIC_CAR, VEHICLE_KINEMATIC_BICYCLE = 0, 1
VEHICLE_KINDS = {"dynamic_car": VEHICLE_DYNAMIC_CAR,
                 "kinematic_bicycle": VEHICLE_KINEMATIC_BICYCLE}


# ----------------------------------------------------------------------------- actuators
@njit(cache=True, error_model="numpy")
def saturate(tau1, tau2, lim1, lim2):
    """Eq (13): U_s = U / rho, rho = max(|tau1|/tau1max, |tau2|/tau2max, 1), with the component
    that sets rho put exactly at its limit (deviation 6). Returns ``(s1, s2, saturated)``."""
    r1 = abs(tau1) / lim1
    r2 = abs(tau2) / lim2
    rmax = max(r1, r2)
    rho = max(rmax, 1.0)
    sat = rho > 1.0
    s1 = min(max(tau1 / rho, -lim1), lim1)
    s2 = min(max(tau2 / rho, -lim2), lim2)
    if sat and r1 == rmax:
        s1 = math.copysign(lim1, tau1)
    if sat and r2 == rmax:
        s2 = math.copysign(lim2, tau2)
    return s1, s2, sat


@njit(cache=True, error_model="numpy")
def lag_component(mode, a, h, prev_out, prev_in, cmd, lim):
    """Eq (14)-(15), one input: the lag's raw output, clipped to +-lim (erratum 15).

    ``mode`` LAG_EXACT: a prev_out + (1 - a) cmd, a = exp(-dt/tau_f) (the exact hold form);
    LAG_PAPER: eq (15) as printed, a prev_out + (cmd + a prev_in) h, h = dt / (2 tau_f);
    LAG_NONE: cmd."""
    if mode == LAG_EXACT:
        raw = a * prev_out + (1.0 - a) * cmd
    elif mode == LAG_PAPER:
        if math.isinf(h):  # tau_f subnormal: infinite gain along the command (actuators)
            raw = a * prev_out + (math.copysign(math.inf, cmd) if cmd != 0.0 else 0.0)
        else:
            raw = a * prev_out + (cmd + a * prev_in) * h
    else:
        raw = cmd
    return min(max(raw, -lim), lim)


@njit(cache=True, error_model="numpy")
def limit_steering(tau2, phi, dt, phi_max):
    """Erratum 16: tau2 <- clip(tau2, (-phi_max - phi)/dt, (phi_max - phi)/dt), since
    phi_dot = tau2 is held over the step. Returns ``(tau2, limited)``."""
    out = min(max(tau2, (-phi_max - phi) / dt), (phi_max - phi) / dt)
    return out, out != tau2


# ----------------------------------------------------------------------------- dynamics
@njit(cache=True, error_model="numpy")
def center_velocity(ct, st, cp, sp, u):
    """Spec section 2: v_c = u e(beta) - (l/2) theta_dot n(theta), i.e.
    x_dot = u (cos phi cos theta - 1/2 sin phi sin theta),
    y_dot = u (cos phi sin theta + 1/2 sin phi cos theta) (erratum 11)."""
    hsp = 0.5 * sp
    return u * (cp * ct - hsp * st), u * (cp * st + hsp * ct)


@njit(cache=True, error_model="numpy")
def reduced_derivative_trig(ct, st, cp, sp, u, tau1, tau2, mass, il2, wheelbase):
    """The reduced form of spec section 2 (``dynamics.reduced_derivative``), s = [x, y, theta,
    phi, u], from cos/sin of theta and phi: returns (x_dot, y_dot, theta_dot, phi_dot, u_dot)
    with theta_dot = u sin phi / l, phi_dot = tau2, u_dot = (tau1 - 1/2 m_eff'(phi) u tau2) /
    m_eff, m_eff = M (1 - 3/4 sin^2 phi) + (I/l^2) sin^2 phi,
    m_eff' = 2 sin phi cos phi (I/l^2 - 3/4 M). ``il2`` = I / l^2."""
    xd, yd = center_velocity(ct, st, cp, sp, u)
    s2 = sp * sp
    m_eff = mass * (1.0 - 0.75 * s2) + il2 * s2
    dm_eff = 2.0 * sp * cp * (il2 - 0.75 * mass)
    return xd, yd, u * sp / wheelbase, tau2, (tau1 - 0.5 * dm_eff * u * tau2) / m_eff


@njit(cache=True, error_model="numpy")
def reduced_derivative(th, ph, u, tau1, tau2, mass, il2, wheelbase):
    """:func:`reduced_derivative_trig` at the angles theta, phi."""
    return reduced_derivative_trig(math.cos(th), math.sin(th), math.cos(ph), math.sin(ph), u,
                                   tau1, tau2, mass, il2, wheelbase)


@njit(cache=True, error_model="numpy")
def bicycle_u_dot(u, tau1, tau2, cp, sp, mass):
    """The kinematic bicycle's speed equation (``vehicles.kinematic_bicycle``):
    u_dot = a / k + 3/4 sin phi cos phi u tau2 / k^2, a = tau1 / M,
    k = sqrt(1 - 3/4 sin^2 phi)."""
    k = math.sqrt(1.0 - 0.75 * sp * sp)
    return tau1 / (mass * k) + 0.75 * sp * cp * u * tau2 / (k * k)


@njit(cache=True, error_model="numpy")
def vehicle_derivative_trig(kind, ct, st, cp, sp, u, tau1, tau2, mass, il2, wheelbase):
    """The reduced derivative of the vehicle model ``kind`` (``VEHICLE_KINDS``)."""
    if kind == VEHICLE_KINEMATIC_BICYCLE:
        xd, yd = center_velocity(ct, st, cp, sp, u)
        return xd, yd, u * sp / wheelbase, tau2, bicycle_u_dot(u, tau1, tau2, cp, sp, mass)
    return reduced_derivative_trig(ct, st, cp, sp, u, tau1, tau2, mass, il2, wheelbase)


@njit(cache=True, error_model="numpy")
def vehicle_derivative(kind, th, ph, u, tau1, tau2, mass, il2, wheelbase):
    """:func:`vehicle_derivative_trig` at the angles theta, phi."""
    return vehicle_derivative_trig(kind, math.cos(th), math.sin(th), math.cos(ph),
                                   math.sin(ph), u, tau1, tau2, mass, il2, wheelbase)


@njit(cache=True, error_model="numpy")
def rk4_step(kind, x, y, th, ph, u, tau1, tau2, h, mass, il2, wheelbase):
    """One classical RK4 step of the reduced form with the input held over ``h``
    (``integrators.rk4``; docs/model.md deviation 4: RK4, not the paper's Euler). Since
    phi_dot = tau2 in every stage, stages 2 and 3 have the same phi: its cos and sin are taken
    once (as the numpy integrator does). ``kind``: the vehicle model (``VEHICLE_KINDS``)."""
    a1, b1, c1, d1, e1 = vehicle_derivative(kind, th, ph, u, tau1, tau2, mass, il2, wheelbase)
    hh = 0.5 * h
    ph2 = ph + d1 * hh
    cp2, sp2 = math.cos(ph2), math.sin(ph2)
    th2 = th + c1 * hh
    a2, b2, c2, d2, e2 = vehicle_derivative_trig(kind, math.cos(th2), math.sin(th2), cp2, sp2,
                                                 u + e1 * hh, tau1, tau2, mass, il2, wheelbase)
    th3 = th + c2 * hh
    a3, b3, c3, d3, e3 = vehicle_derivative_trig(kind, math.cos(th3), math.sin(th3), cp2, sp2,
                                                 u + e2 * hh, tau1, tau2, mass, il2, wheelbase)
    a4, b4, c4, d4, e4 = vehicle_derivative(kind, th + c3 * h, ph + d3 * h, u + e3 * h, tau1,
                                            tau2, mass, il2, wheelbase)
    k = h / 6.0
    return (x + k * ((a1 + 2.0 * (a2 + a3)) + a4), y + k * ((b1 + 2.0 * (b2 + b3)) + b4),
            th + k * ((c1 + 2.0 * (c2 + c3)) + c4), ph + k * ((d1 + 2.0 * (d2 + d3)) + d4),
            u + k * ((e1 + 2.0 * (e2 + e3)) + e4))


@njit(cache=True, error_model="numpy")
def euler_step(kind, x, y, th, ph, u, tau1, tau2, h, mass, il2, wheelbase):
    """One explicit Euler step of the reduced form (the paper's scheme, ``integrators.euler``)."""
    a, b, c, d, e = vehicle_derivative(kind, th, ph, u, tau1, tau2, mass, il2, wheelbase)
    return x + h * a, y + h * b, th + h * c, ph + h * d, u + h * e


@njit(cache=True, error_model="numpy")
def world_acceleration(ct, st, cp, sp, u, tau1, tau2, mass, inertia, wheelbase, il2):
    """The centre's world-frame acceleration R(theta) [a_t, a_n] of spec section 2 (the
    measured acceleration fed forward along the chain, errata 18 and 20):
    a_t = -u^2 sin^2 phi / (2 l) + [l^2 cos phi tau1 - 1/4 (4 I + M l^2) u sin phi tau2] / D,
    a_n = u^2 sin phi cos phi / l + [1/2 l^2 sin phi tau1 + 1/2 M l^2 u cos phi tau2] / D,
    D = l^2 m_eff(phi)."""
    l = wheelbase
    s2 = sp * sp
    D = l * l * (mass * (1.0 - 0.75 * s2) + il2 * s2)
    a_t = -u * u * sp * sp / (2 * l) + (l * l * cp * tau1 - 0.25 * (4 * inertia + mass * l * l)
                                         * u * sp * tau2) / D
    a_n = u * u * sp * cp / l + (0.5 * l * l * sp * tau1 + 0.5 * mass * l * l * u * cp
                                 * tau2) / D
    return ct * a_t - st * a_n, st * a_t + ct * a_n


@njit(cache=True, error_model="numpy")
def vehicle_acceleration(kind, ct, st, cp, sp, u, tau1, tau2, mass, inertia, wheelbase, il2):
    """The centre's world-frame acceleration of the vehicle model ``kind``
    (``world.measured_acceleration``)."""
    if kind == VEHICLE_KINEMATIC_BICYCLE:
        ud = bicycle_u_dot(u, tau1, tau2, cp, sp, mass)
        a_t = ud * cp - u * tau2 * sp - u * u * sp * sp / (2.0 * wheelbase)
        a_n = 0.5 * (ud * sp + u * tau2 * cp) + u * u * sp * cp / wheelbase
        return ct * a_t - st * a_n, st * a_t + ct * a_n
    return world_acceleration(ct, st, cp, sp, u, tau1, tau2, mass, inertia, wheelbase, il2)


# ----------------------------------------------------------------------------- tracking
@njit(cache=True, error_model="numpy")
def outer_loop(px, py, vx, vy, sx, sy, vdx, vdy, adx, ady, k1, k2, k3, k4, bound):
    """Eq (8) (erratum 13: k1, k3 velocity gains, k2, k4 position gains), with the position
    error clipped to the norm ``bound`` (deviation 13; inf: the paper). Returns V."""
    ex, ey = px - sx, py - sy
    if math.isfinite(bound):
        scale = bound / max(math.sqrt(ex * ex + ey * ey), bound)
        ex, ey = ex * scale, ey * scale
    return adx - k1 * (vx - vdx) - k2 * ex, ady - k3 * (vy - vdy) - k4 * ey


@njit(cache=True, error_model="numpy")
def kinematic_inverse(ct, st, cp, sp, u, xd, yd, Vx, Vy, wheelbase, u_min):
    """The kinematic part of eq (10)'s inverse (``dynamics.kinematic_inverse_unchecked``):
    w_t = cos th (Vx + yd thd) + sin th (Vy - xd thd), w_n = -sin th (...) + cos th (...),
    tau2 = (2 cos phi w_n - sin phi w_t) / u_reg, u_reg = sgn(u) max(|u|, u_min), sgn(0) = +1
    (erratum 12). Returns ``(w_t, w_n, tau2)``."""
    thd = u * sp / wheelbase
    ax = Vx + yd * thd
    ay = Vy - xd * thd
    w_t = ct * ax + st * ay
    w_n = -st * ax + ct * ay
    u_reg = max(u, u_min) if u >= 0.0 else min(u, -u_min)
    return w_t, w_n, (2.0 * cp * w_n - sp * w_t) / u_reg


@njit(cache=True, error_model="numpy")
def linearizing_command(ct, st, cp, sp, u, xd, yd, Vx, Vy, mass, c_n, wheelbase, u_min):
    """Eq (10) for the dynamic car in the closed form of spec section 3 (deviation 11):
    tau1 = M cos phi w_t + 2 c_n sin phi w_n and the kinematic tau2 (:func:`kinematic_inverse`).
    """
    w_t, w_n, tau2 = kinematic_inverse(ct, st, cp, sp, u, xd, yd, Vx, Vy, wheelbase, u_min)
    return mass * cp * w_t + 2.0 * c_n * sp * w_n, tau2


@njit(cache=True, error_model="numpy")
def vehicle_command(kind, ct, st, cp, sp, u, xd, yd, Vx, Vy, mass, c_n, wheelbase, u_min):
    """Eq (10) for the vehicle model ``kind`` (``tracking.linearizing_command``)."""
    if kind == VEHICLE_KINEMATIC_BICYCLE:  # tau1 = M (cos phi w_t + 1/2 sin phi w_n) / k
        w_t, w_n, tau2 = kinematic_inverse(ct, st, cp, sp, u, xd, yd, Vx, Vy, wheelbase, u_min)
        return mass * (cp * w_t + 0.5 * sp * w_n) / math.sqrt(1.0 - 0.75 * sp * sp), tau2
    return linearizing_command(ct, st, cp, sp, u, xd, yd, Vx, Vy, mass, c_n, wheelbase, u_min)


# ----------------------------------------------------------------------------- field, eq (21)
@njit(cache=True, error_model="numpy")
def repulsion_profile(gap, cutoff_gap, delta):
    """g(s, s_c) = 1/max(s, delta) - 1/s_c for s < s_c, else 0 (erratum 21: bounded, and zero
    at the cut-off)."""
    if gap < cutoff_gap:
        return max(1.0 / max(gap, delta) - 1.0 / cutoff_gap, 0.0)
    return 0.0


@njit(cache=True, error_model="numpy")
def taper(gap, cutoff_gap):
    """Damping weight clip(1 - gap / cutoff_gap, 0, 1) (deviation 22; 1 for an infinite
    cut-off)."""
    if math.isinf(cutoff_gap):
        return 1.0
    return min(max(1.0 - gap / cutoff_gap, 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def spring_force(dx, dy, R, gap, cutoff_gap, gain, delta):
    """The spring of eq (21) along (dx, dy) = p_i - p_j at centre distance R and gap R - R_eq
    (robots), or along an obstacle's outward normal (R = 1) at the gap clearance - R_o,
    inside the cut-off (erratum 21:
    repulsive (x_i - x_j), bounded by 1/delta, zero at the cut-off; deviation 24):
    ``(coef dx, coef dy, g)`` with g = g(gap, cutoff_gap) and coef = k g / R."""
    g = repulsion_profile(gap, cutoff_gap, delta)
    coef = gain * g / (R if R > 1e-12 else 1.0)
    return coef * dx, coef * dy, g


# ----------------------------------------------------------------------------- obstacles
# Obstacle kinds (``carformation_env.obstacles.KINDS``).
OBSTACLE_CIRCLE, OBSTACLE_RECTANGLE = 0, 1


@njit(cache=True, error_model="numpy")
def obstacle_surface(kind, p0, p1, ca, sa, dx, dy):
    """The geometry seam (``carformation_env.obstacles.surface``) for one point and one
    obstacle: ``(clearance, nx, ny)``, the signed distance from the point to the boundary (< 0
    inside) and the outward unit normal at the nearest boundary point (from the obstacle towards
    the point). ``(dx, dy)`` = p - o, the offset from the obstacle's centre; ``ca, sa`` cos and
    sin of its orientation; ``p0, p1`` its kind's shape parameters: circle (r, 0): clearance
    |(x, y)| - r along (x, y) ((1, 0) at the centre); rectangle (half length a, half width b):
    outside, the distance to clip((x, y), -(a, b), (a, b)) along the offset to it, inside, minus
    the distance to the nearest face along its normal; (x, y) = R(-angle)(dx, dy)."""
    x = ca * dx + sa * dy
    y = ca * dy - sa * dx
    if kind == OBSTACLE_RECTANGLE:
        ex = x - min(max(x, -p0), p0)
        ey = y - min(max(y, -p1), p1)
        out = math.sqrt(ex * ex + ey * ey)
        if out > 0:
            c, nx, ny = out, ex / out, ey / out
        else:
            fx, fy = p0 - abs(x), p1 - abs(y)
            if fx <= fy:
                c, nx, ny = -fx, -1.0 if x < 0 else 1.0, 0.0
            else:
                c, nx, ny = -fy, 0.0, -1.0 if y < 0 else 1.0
    else:
        D = math.sqrt(x * x + y * y)
        c = D - p0
        if D > 1e-12:
            nx, ny = x / D, y / D
        else:
            nx, ny = 1.0, 0.0
    return c, ca * nx - sa * ny, sa * nx + ca * ny


@njit(cache=True, error_model="numpy")
def lookahead_time(clear, nx, ny, okx, oky, wx, wy, horizon):
    """tau [s] of ``field.lookahead_shift`` for one robot and obstacle: clip(c (n . w) / |w|^2,
    0, horizon), w = (wx, wy) the obstacle's velocity (okx, oky) relative to the robot; 0 for a
    static obstacle (deviation 38)."""
    w2 = wx * wx + wy * wy
    if okx * okx + oky * oky > 0 and w2 > 1e-12:
        return min(max(clear * (nx * wx + ny * wy) / w2, 0.0), horizon)
    return 0.0


# ----------------------------------------------------------------------------- switching
@njit(cache=True, error_model="numpy")
def smooth_step(x):
    """Quintic smooth step q(x) = 10x^3 - 15x^4 + 6x^5 on [0, 1] and q', q'' (deviation 27)."""
    x = min(max(x, 0.0), 1.0)
    x2 = x * x
    return (x2 * x * (10.0 - 15.0 * x + 6.0 * x2), 30.0 * x2 * ((1.0 - x) * (1.0 - x)),
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


@njit(cache=True, error_model="numpy")
def blend_rate(lvx, lvy, pvx, pvy, leader_progress, min_rate):
    """d(blend clock)/dt (deviation 28): 1 for the time clock; else the leader's measured velocity
    projected on its path velocity over the path speed squared, clipped to [min_rate, 1]
    (1 where the path speed is 0)."""
    if not leader_progress:
        return 1.0
    sp2 = pvx * pvx + pvy * pvy
    proj = (lvx * pvx + lvy * pvy) / (sp2 if sp2 > 0 else 1.0)
    if sp2 > 1e-12:
        return min(max(proj, min_rate), 1.0)
    return 1.0


@njit(cache=True, error_model="numpy")
def rotate(c, s, mx, my):
    """R(theta) mu for mu in the predecessor's body frame (erratum 18)."""
    return c * mx - s * my, s * mx + c * my


# ----------------------------------------------------------------------------- guards
@njit(cache=True, error_model="numpy")
def wrap_angle(a):
    """``a`` wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, error_model="numpy")
def path_heading_rate(vx, vy, ax, ay):
    """The path's heading atan2(v) and turning rate (v x a)/|v|^2 (0 where v = 0)."""
    sp2 = vx * vx + vy * vy
    omega = (vx * ay - vy * ax) / sp2 if sp2 > 1e-12 else 0.0
    return math.atan2(vy, vx), omega


@njit(cache=True, error_model="numpy")
def heading_guard(ct, st, Vx, Vy, dev, start, width, u, forward_rate):
    """V with its body-normal part faded by 1 - f, f = clip((|dev| - start)/width, 0, 1), where
    it turns the robot further from the path's heading (``dev`` [rad], start and width [rad]),
    and with forward_rate > 0 its tangential part raised by f towards -forward_rate u (u the
    wheel speed; ``guards.heading_guard``)."""
    vt = ct * Vx + st * Vy
    vn = -st * Vx + ct * Vy
    fade = min(max((abs(dev) - start) / width, 0.0), 1.0)
    if vn * dev > 0:
        vn = vn * (1.0 - fade)
    if forward_rate > 0:
        vt = vt + fade * (max(vt, -forward_rate * u) - vt)
    return ct * vt - st * vn, st * vt + ct * vn


@njit(cache=True, error_model="numpy")
def obstacle_swirl(ax, ay, ct, st, gain):
    """gain max(0, -a.h) s (-sin, cos) for the obstacle acceleration a and the heading
    h = (cos, sin); s = +1 where a pushes left or straight back, else -1
    (``guards.obstacle_swirl``)."""
    brake = max(-(ax * ct + ay * st), 0.0)
    k = gain * brake * (1.0 if -ax * st + ay * ct >= 0.0 else -1.0)
    return -k * st, k * ct


# ----------------------------------------------------------------------------- geometry
@njit(cache=True, error_model="numpy")
def bodies_overlap(dx, dy, ci, si, cj, sj, half_length, half_width):
    """Separating-axis test of two ``length x width`` body rectangles (``geometry.pair_overlap``)
    with centre offset (dx, dy) (either sign); touching counts as overlapping."""
    a, b = half_length, half_width
    C = abs(ci * cj + si * sj)
    S = abs(ci * sj - si * cj)
    ext_e = a + (a * C + b * S)
    ext_n = b + (a * S + b * C)
    if abs(ci * dx + si * dy) > ext_e or abs(ci * dy - si * dx) > ext_n:
        return False
    return not (abs(cj * dx + sj * dy) > ext_e or abs(cj * dy - sj * dx) > ext_n)


# ----------------------------------------------------------------------------- paths
@njit(cache=True, error_model="numpy")
def path_eval(par, seg, n_seg, t):
    """Position, velocity and acceleration (6 floats) of a path at time t (``paths.path_eval``).

    ``par``: the path's row [kind, x0, y0, cos heading, sin heading, speed, amplitude,
    2 pi / period, cx, cy, radius, start_angle]; ``seg``: a polyline's filleted segments
    (``paths.compile_polyline``'s rows), ``n_seg`` of them."""
    kind = int(par[0])
    v = par[5]
    if kind == PATH_CIRCLE:
        r = par[10]
        w = v / r
        ang = par[11] + w * t
        c, s = math.cos(ang), math.sin(ang)
        rw = r * w
        rww = r * w * w
        return par[8] + r * c, par[9] + r * s, rw * -s, rw * c, -rww * c, -rww * s
    if kind == PATH_POLYLINE:
        dist = v * t
        k = 0
        while k + 1 < n_seg and seg[k + 1, 1] <= dist:
            k += 1
        ds = dist - seg[k, 1]
        if seg[k, 0] > 0:  # a fillet arc
            r = seg[k, 9]
            sgn = seg[k, 11]
            ang = seg[k, 10] + sgn * ds / r
            c, s = math.cos(ang), math.sin(ang)
            a = v * v / r
            return (seg[k, 7] + r * c, seg[k, 8] + r * s, v * (sgn * -s), v * (sgn * c),
                    -a * c, -a * s)
        ex, ey = seg[k, 5], seg[k, 6]
        return seg[k, 3] + ds * ex, seg[k, 4] + ds * ey, v * ex, v * ey, 0.0, 0.0
    ch, sh = par[3], par[4]
    st = v * t
    px, py = par[1] + st * ch, par[2] + st * sh
    vx, vy = v * ch, v * sh
    ax, ay = 0.0, 0.0
    if kind == PATH_SINUSOID:
        A, w = par[6], par[7]
        sw, cw = math.sin(w * t), math.cos(w * t)
        ps, vs, acs = A * sw, A * w * cw, A * w * w * sw
        px, py = px + ps * -sh, py + ps * ch
        vx, vy = vx + vs * -sh, vy + vs * ch
        ax, ay = ax - acs * -sh, ay - acs * ch
    return px, py, vx, vy, ax, ay
