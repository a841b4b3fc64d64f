"""Robustness terms of the scripted controller (issue 15), as pure array functions.

Each is a named parameter of a preset (:mod:`carformation_env.presets`) and is off in
``"paper-literal"`` and ``"prototype"``; the default preset ``"paper-calibrated"`` uses all of
them (docs/paper-reproduction.md: what each fixes, with numbers).

- :func:`heading_guard` (``ControllerParams.heading_guard``): the part of eq (8)'s V that would
  turn a robot further away from the leader path's heading is faded out between ``heading_guard``
  and ``heading_guard + heading_guard_width`` degrees off that heading, so a robot does not turn
  back (a car-like robot reaches a slot behind it only by turning round). Continuous in the
  heading and in V. With ``ControllerParams.forward_guard`` it also keeps a robot so turned
  from driving backwards (reversing turns a car-like robot round: it spun in a crossing).
- :func:`path_rate_terms` (``ControllerParams.path_rate_feedforward``): the slot velocity and
  acceleration of a formation turning with the leader's *path* at the rate omega = (v x a)/|v|^2,
  omega x r and -omega^2 r for a slot at world offset r from its predecessor. Errata 18 and 20
  leave out the predecessor's measured theta-dot (it makes the chain string-unstable); omega of
  the path is an exogenous signal of the reference, so feeding it forward does not couple the
  robots' headings along the chain, and it removes the steady error on arcs (docs/model.md).
- :func:`obstacle_swirl` (``FieldParams.obstacle_swirl``): eq (21)'s obstacle term pushes along
  the line of centres, so an obstacle dead ahead only brakes a robot (a saddle: the group stops
  and robots reverse, spec section 7). The braking part of the obstacle acceleration, -a.h > 0
  for the heading h, is added again, times the gain, sideways (perpendicular to the heading) on
  the side the obstacle term already pushes to, the left when it pushes straight back.

- :func:`leader_reference_time` (``ControllerParams.leader_wait``): the leader's reference
  point on its path waits for the leader. Eq (8) has the leader track its path point at the
  clock's time t; held up by an obstacle on a curve, that point runs on round the curve, the
  position error turns towards a chord across it and the path's heading at t turns away from
  the leader's, so the heading guard fades out the leader's escape (the shipped 5 m circle: the
  leader stalled for 30 s and spun, docs/paper-reproduction.md). With ``leader_wait`` the
  reference time is at most that far ahead of the path time of the point nearest the leader.
  That nearest-point search, :func:`nearest_path_time`, is also how
  ``baselines.paper_run.heading_deviation`` finds each robot's own place along the path.

All functions take leading batch axes.
"""

from __future__ import annotations

import numpy as np

from carformation_env.control.paths import path_eval

__all__ = ["wrap_angle", "path_heading_rate", "steady_path_rate", "heading_guard",
           "path_rate_terms", "obstacle_swirl", "nearest_path_time", "leader_reference_time",
           "NEAREST_SAMPLES_SPACING", "NEAREST_NEWTON_STEPS"]

NEAREST_SAMPLES_SPACING = 0.5
"""[s], spacing of the path times sampled to find the path point nearest the leader."""
NEAREST_NEWTON_STEPS = 3
"""Newton steps refining the nearest sample's time (each clipped to one spacing)."""


def wrap_angle(a):
    """``a`` wrapped to [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def path_heading_rate(path_velocity, path_acceleration):
    """The path's heading atan2(v) and turning rate omega = (v x a)/|v|^2 (0 where v = 0),
    each ``(...)``, from its velocity and acceleration ``(..., 2)``."""
    v = np.asarray(path_velocity, dtype=np.float64)
    a = np.asarray(path_acceleration, dtype=np.float64)
    sp2 = v[..., 0] ** 2 + v[..., 1] ** 2
    cross = v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]
    omega = np.where(sp2 > 1e-12, cross / np.where(sp2 > 1e-12, sp2, 1.0), 0.0)
    return np.arctan2(v[..., 1], v[..., 0]), omega


def steady_path_rate(path, t, window: float):
    """The leader path's turning rate at ``t`` ``(...)``, kept only where it is steady: the
    smallest magnitude of omega at t, t - window/2 and t - window, with omega(t)'s sign, and 0
    where the three signs differ (``window`` 0: omega(t)). On an arc it is the arc's rate; on a
    path whose curvature keeps changing sign (a sinusoid of period below about 2 windows) it is
    0 (feeding forward a wavering rate made the wide formation's rear robots swing: 96 deg off
    the path on a 20 s-period sinusoid, docs/model.md)."""
    t = np.asarray(t, dtype=np.float64)
    omegas = [path_heading_rate(*path_eval(path, t - f * window)[1:])[1]
              for f in ((0.0, 0.5, 1.0) if window > 0 else (0.0,))]
    w0 = omegas[0]
    mag = np.min(np.abs(np.stack(omegas)), axis=0)
    same = np.all(np.stack([w * w0 > 0 for w in omegas]), axis=0)
    return np.where(same, np.sign(w0) * mag, 0.0)


def heading_guard(V, cos_th, sin_th, deviation, start_deg: float, width_deg: float,
                  u=None, forward_rate: float = 0.0):
    """V ``(..., N, 2)`` with its outward normal part faded out past ``start_deg``.

    ``deviation (..., N)`` [rad] is each robot's heading minus the path's, wrapped. The body-frame
    normal component V_n = -sin(theta) Vx + cos(theta) Vy turns the robot (towards +deviation for
    V_n > 0); where it points away from the path's heading it is scaled by
    ``1 - f``, ``f = clip((|deviation| - start)/width, 0, 1)``. ``start_deg`` inf: V unchanged.

    The forward guard (``forward_rate`` [1/s] > 0, ``ControllerParams.forward_guard``): with the
    same fade f, the tangential part V_t = cos(theta) Vx + sin(theta) Vy is raised towards its
    floor ``-forward_rate u`` (``u (..., N)`` the wheel speed),
    V_t + f (max(V_t, -forward_rate u) - V_t): a robot turned away from the path brakes to a
    stop no faster than exponentially at that rate and does not drive backwards (a reversing one
    is driven forward). Eq (10) makes the centre point track V; its heading then follows the
    direction of the centre's velocity, and moving backwards is that heading's unstable
    equilibrium: robots pushed or pulled backwards turn round and spin (docs/model.md,
    deviation 36). ``forward_rate`` 0: the tangential part is kept (off).
    """
    V = np.asarray(V, dtype=np.float64)
    if not np.isfinite(start_deg):
        return V
    vt = cos_th * V[..., 0] + sin_th * V[..., 1]
    vn = -sin_th * V[..., 0] + cos_th * V[..., 1]
    dev = np.asarray(deviation, dtype=np.float64)
    fade = np.clip((np.abs(dev) - np.radians(start_deg)) / np.radians(width_deg), 0.0, 1.0)
    vn = np.where(vn * dev > 0, vn * (1.0 - fade), vn)
    if forward_rate > 0:  # no reversing while turned away from the path
        vt = vt + fade * (np.maximum(vt, -forward_rate * np.asarray(u, dtype=np.float64)) - vt)
    return np.stack((cos_th * vt - sin_th * vn, sin_th * vt + cos_th * vn), axis=-1)


def path_rate_terms(offset, omega, gain: float):
    """``(dv, da)`` ``(..., N, 2)``: w x r and -w^2 r, w = gain omega, for world offsets
    ``r = offset (..., N, 2)`` of the slots from their predecessors, omega ``(...)``."""
    r = np.asarray(offset, dtype=np.float64)
    w = (gain * np.asarray(omega, dtype=np.float64))[..., None, None]  # the frame's rate
    return w * np.stack((-r[..., 1], r[..., 0]), axis=-1), -(w * w) * r


def obstacle_swirl(obstacle_acc, cos_th, sin_th, gain: float):
    """The sideways term ``(..., N, 2)`` [m/s^2] added to the obstacle acceleration ``a``:
    gain max(0, -a.h) s n, h = (cos, sin) the heading, n = (-sin, cos) its left normal and
    s = +1 where a.n >= 0 (the term pushes left or straight back), else -1."""
    a = np.asarray(obstacle_acc, dtype=np.float64)
    brake = np.maximum(-(a[..., 0] * cos_th + a[..., 1] * sin_th), 0.0)
    side = np.where(-a[..., 0] * sin_th + a[..., 1] * cos_th >= 0.0, 1.0, -1.0)
    k = gain * brake * side
    return np.stack((-k * sin_th, k * cos_th), axis=-1)


def nearest_path_time(path, t, position, window: float):
    """The path time ``(...)`` [s] of the point of ``path`` nearest ``position (..., 2)``,
    searched over [t - window, t] (``t (...)``; a window behind t, so that a point near a
    circle's centre or a path that doubles back cannot pick another branch of the path).

    The nearest of the samples t, t - h, ..., t - window (h = :data:`NEAREST_SAMPLES_SPACING`;
    ties to the latest), refined by :data:`NEAREST_NEWTON_STEPS` Newton steps on
    (p(s) - x).v(s) = 0 (each clipped to +-h, the derivative |v|^2 + (p - x).a floored at
    |v|^2 / 2) and clipped to [t - window, t]. Used for the leader's reference
    (:func:`leader_reference_time`) and by ``baselines.paper_run.heading_deviation`` (each
    robot's heading against the path's at its own place)."""
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(position, dtype=np.float64)
    h = NEAREST_SAMPLES_SPACING
    n = int(np.floor(window / h + 1e-9)) + 1
    ts = t[..., None] - h * np.arange(n)
    p = path_eval(path, ts)[0]
    d2 = (p[..., 0] - x[..., None, 0]) ** 2 + (p[..., 1] - x[..., None, 1]) ** 2
    s = np.take_along_axis(ts, np.argmin(d2, axis=-1)[..., None], axis=-1)[..., 0]
    for _ in range(NEAREST_NEWTON_STEPS):
        ps, vs, acs = path_eval(path, s)
        ex, ey = ps[..., 0] - x[..., 0], ps[..., 1] - x[..., 1]
        v2 = vs[..., 0] ** 2 + vs[..., 1] ** 2
        f = ex * vs[..., 0] + ey * vs[..., 1]
        df = np.maximum(v2 + ex * acs[..., 0] + ey * acs[..., 1], 0.5 * v2)
        step = np.where(df > 0, f / np.where(df > 0, df, 1.0), 0.0)
        s = s - np.clip(step, -h, h)
    return np.clip(s, t - window, t)


def leader_reference_time(path, t, position, wait: float, window: float):
    """The time ``(...)`` [s] at which the leader's reference is taken on ``path``
    (``ControllerParams.leader_wait``): ``min(t, s + wait)``, s the path time of the point
    nearest the leader's centre ``position (..., 2)`` over [t - window, t]
    (:func:`nearest_path_time`). While the leader keeps within ``wait`` seconds of path of its
    point (every run that is not held up) the result is t: the paper's reference. ``wait`` inf:
    t."""
    t = np.asarray(t, dtype=np.float64)
    if not np.isfinite(wait):
        return t
    return np.minimum(t, nearest_path_time(path, t, position, window) + wait)
