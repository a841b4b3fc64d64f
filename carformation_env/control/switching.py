"""Formation switching (paper section 7), with hysteresis, dwell time and a slot blend.

Formations are levels ``0 .. M-1`` ordered from loosest to tightest (the paper: arrowhead,
double line, convoy). The switching signal ``S`` is the summed obstacle repulsion divided by k_po
(:func:`carformation_env.control.field.field_acceleration`), shared by all robots:

- tighten from level m to the highest level k with ``S > thresholds[k-1]`` (k > m), at once;
- loosen from m to m - 1 when ``S < hysteresis * thresholds[m-1]`` and the group has been in m for
  at least ``dwell_time`` (spec sections 6-7: without hysteresis and dwell the formation chatters)
  and, with ``release_time`` > 0, the signal has stayed below that loosening threshold for at
  least ``release_time`` (issue 15: the signal dips between two robots passing the obstacle),
  and, with ``predict_loosening``, the looser formation's predicted signal
  (``world.loosen_signal``, passed as ``loosen_signal``) is below that threshold too.

The timer ``mode_time`` restarts at a switch and, with ``release_time`` > 0, at every step whose
signal is at or above the current level's loosening threshold, so it is the shorter of the time
since the switch and the time the signal has been quiet; loosening needs
``mode_time >= max(dwell_time, release_time)``. Hence between a tightening and the next loosening
at least that long passes, and a signal oscillating across the hysteresis band faster than
``release_time`` never loosens the formation.

**Blend.** At a switch every follower keeps the slot it had (possibly itself mid-blend), expressed
as a world-frame offset from its predecessor in the *new* formation, ``d_from = slot - p_p``.
Over ``blend_time`` the slot then moves to the new formation's offset ``R(theta_p) mu_to``
(``mu_to = L [cos alpha, sin alpha]``, body frame of the predecessor) along a C2 quintic smooth
step ``q``::

    slot = p_p + d_from + q(tau / blend_time) (R(theta_p) mu_to - d_from)

The slot is continuous at the switch; ``d_from`` is held in the world frame, so a long offset does
not swing with the predecessor's heading; and because every robot blends with the same q, a group
holding its heading moves along straight world-frame lines from the old shape to the new one (by
induction along the chain). The blend clock ``tau`` runs with the leader's progress along its
path (:func:`blend_rate`): while an obstacle holds the group up, the slots do not keep morphing
sideways, which would turn slow robots past 90 deg; with ``blend_slot_angle`` it is slowed
further where a long formation's slots would move backwards along the path (:func:`blend_limit`).
Only the predecessor's current state and a
stored offset are used: the information stays local. (This form is the project's reading of spec
section 7's "smooth step in the world frame"; see docs/paper-reproduction.md.)

Every function is pure and works with leading batch axes (mode ``(...)``, offsets ``(..., N, 2)``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from carformation_env.control.formations import chain_sums, world_offset
from carformation_env.presets import SwitchingParams

__all__ = ["SwitchState", "smooth_step", "blend_targets", "blend_rate", "blend_limit",
           "next_mode", "loosen_threshold", "switch_update", "reanchor"]


class SwitchState(NamedTuple):
    """Formation-switching state (arrays; scalars for a single environment)."""

    mode: np.ndarray
    """int ``(...)``, index of the current (target) formation level."""
    mode_time: np.ndarray
    """[s] ``(...)``, time since the last switch (or since reset); with ``release_time`` > 0,
    also since the signal was last at or above the loosening threshold, whichever is shorter."""
    blend_offset: np.ndarray
    """[m] ``(..., N, 2)``, d_from: each slot's world-frame offset from its predecessor (in the
    current formation) at the moment of the last switch."""
    blend_elapsed: np.ndarray
    """[s] ``(...)``, the blend clock since the switch (advances by ``rate * dt``, see
    :func:`blend_rate`); >= blend_time or inf: finished."""


def smooth_step(x):
    """Quintic smooth step q(x) = 10x^3 - 15x^4 + 6x^5 on [0, 1] (0 before, 1 after), q', q''."""
    x = np.minimum(np.maximum(np.asarray(x, dtype=np.float64), 0.0), 1.0)  # np.clip, unwrapped
    x2 = x * x
    s = x2 * x * (10.0 - 15.0 * x + 6.0 * x2)
    ds = 30.0 * x2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


def blend_targets(pred_position, pred_heading, pred_velocity, pred_acceleration, offset_from,
                  offset_to, elapsed, blend_time: float, rate=1.0):
    """Blended slot, desired velocity and acceleration, each ``(..., N, 2)``.

    Args:
        pred_position, pred_velocity, pred_acceleration: ``(..., N, 2)``, each robot's
            predecessor's measured centre position, velocity and acceleration (gathered).
        pred_heading: ``(..., N)``, the predecessor's body angle.
        offset_from: ``(..., N, 2)`` [m], d_from, world frame.
        offset_to: ``(..., N, 2)`` [m], mu_to, predecessor's body frame.
        elapsed: ``(...)``, the blend clock since the switch (inf: finished).
        blend_time: [s]; 0 means the slots jump.
        rate: ``(...)``, d(clock)/dt, for the derivative terms (taken constant over a step).

    Velocity and acceleration are the predecessor's plus the blend's q-dot and q-ddot terms; the
    predecessor's theta-dot terms are left out (errata 18 and 20, spec section 7).
    """
    to = world_offset(pred_heading, offset_to)
    if blend_time <= 0:
        return pred_position + to, np.asarray(pred_velocity) + 0.0, \
            np.asarray(pred_acceleration) + 0.0
    q, dq, ddq = smooth_step(np.asarray(elapsed) / blend_time)
    k = np.asarray(rate, dtype=np.float64) / blend_time
    d = to - offset_from
    slot = pred_position + offset_from + q[..., None, None] * d
    vel = pred_velocity + (dq * k)[..., None, None] * d
    acc = pred_acceleration + (ddq * k * k)[..., None, None] * d
    return slot, vel, acc


def reanchor(slot, pred_position):
    """d_from ``(..., N, 2)``: the world-frame offsets of ``slot`` from the new predecessors."""
    return np.asarray(slot, dtype=np.float64) - pred_position


def next_mode(mode, mode_time, signal, params: SwitchingParams, n_modes: int,
              loosen_signal=None):
    """The level after observing ``signal`` (tighten at once; loosen with hysteresis and dwell;
    with ``loosen_signal``, the looser formation's predicted signal, only if it is below the
    loosening threshold too)."""
    mode = np.asarray(mode, dtype=np.intp)
    th = np.asarray(params.thresholds[: n_modes - 1], dtype=np.float64)
    if th.size == 0:
        return mode
    signal = np.asarray(signal, dtype=np.float64)
    level = np.sum(signal[..., None] > th, axis=-1)  # thresholds below the signal
    lower = loosen_threshold(mode, params, n_modes)
    wait = max(params.dwell_time, params.release_time)
    loosen = (mode > 0) & (signal < lower) & (np.asarray(mode_time) >= wait)
    if loosen_signal is not None:
        loosen = loosen & (np.asarray(loosen_signal, dtype=np.float64) < lower)
    return np.where(level > mode, level, np.where(loosen, mode - 1, mode)).astype(np.intp)


def loosen_threshold(mode, params: SwitchingParams, n_modes: int):
    """``hysteresis * thresholds[mode - 1]`` ``(...)``: the signal below which level ``mode``
    may loosen (level 0: the first threshold's, unused)."""
    th = np.asarray(params.thresholds[: n_modes - 1], dtype=np.float64)
    return th[np.minimum(np.maximum(np.asarray(mode, dtype=np.intp) - 1, 0),
                         th.size - 1)] * params.hysteresis


def blend_rate(leader_velocity, path_velocity, params: SwitchingParams):
    """d(blend clock)/dt ``(...)``.

    ``blend_clock="time"``: 1. ``"leader_progress"``: the leader's measured velocity projected on
    its path velocity over the path speed squared, clipped to [min_blend_rate, 1] (1 where the
    path speed is 0): while an obstacle holds the group up, the slots stop morphing sideways.
    """
    lv = np.asarray(leader_velocity, dtype=np.float64)
    if params.blend_clock == "time":
        return np.ones(lv.shape[:-1])
    pv = np.asarray(path_velocity, dtype=np.float64)
    sp2 = pv[..., 0] ** 2 + pv[..., 1] ** 2
    proj = (lv[..., 0] * pv[..., 0] + lv[..., 1] * pv[..., 1]) / np.where(sp2 > 0, sp2, 1.0)
    return np.where(sp2 > 1e-12, np.minimum(np.maximum(proj, params.min_blend_rate), 1.0), 1.0)


def blend_limit(offset_from, predecessor, rigid_to, elapsed, path_velocity, path_turn_rate,
                params: SwitchingParams):
    """The factor ``(...)`` in (0, 1] on the blend clock's rate (``blend_slot_angle``; 1 when
    off, outside a blend or where the path speed is 0).

    With every robot on its slot and on the path's heading, the chain's slots all blend with
    the same q, so robot i's slot is the leader's position plus ``D_from_i + q dD_i``, where
    ``D_from_i`` is the chain sum of ``offset_from`` (d_from, world frame) down i's chain in the
    new formation (:func:`carformation_env.control.formations.chain_sums`) and
    ``dD_i = R(psi) rigid_to_i - D_from_i`` (``rigid_to``: the new formation's offsets from
    the leader at heading 0, psi the path's heading). A leader at its path speed v moves at
    ``rate * v`` along the path (the leader-progress clock), so on a straight path the slot
    moves at ``rate (v t + q' f dD_i / blend_time)`` (t the path's tangent, f this factor):
    with ``a_i = dD_i . t`` and ``n_i = dD_i . t_perp``, the slot is within
    ``blend_slot_angle`` (A) of the path's heading while
    ``q' f (-a_i + cot(A) |n_i|) <= v blend_time``; hence
    ``f0 = min(1, v blend_time / (q' max_i(-a_i + cot(A) |n_i|)))``.

    On a turning path (``path_turn_rate`` (...) [rad/s], the path's heading rate) the held
    world-frame d_from swings the slots against the path by itself, more the longer the blend
    lasts, so slowing the blend there makes it worse (on the 5 m circle the followers stopped
    and turned round): the slowing fades out as the path's heading change over one blend
    grows, ``f = 1 - (1 - f0) max(0, 1 - |psi-dot| blend_time / blend_limit_turn)``.
    """
    pv = np.asarray(path_velocity, dtype=np.float64)
    sp = np.hypot(pv[..., 0], pv[..., 1])
    el = np.asarray(elapsed, dtype=np.float64)
    if not np.isfinite(params.blend_slot_angle) or params.blend_time <= 0 or \
            not np.any(el < params.blend_time):  # (off, or no blend under way: q' = 0)
        return np.ones(sp.shape)
    dq = smooth_step(el / params.blend_time)[1]
    tx, ty = pv[..., 0] / np.where(sp > 0, sp, 1.0), pv[..., 1] / np.where(sp > 0, sp, 1.0)
    D = chain_sums(offset_from, predecessor)
    along = rigid_to[..., 0] - (tx[..., None] * D[..., 0] + ty[..., None] * D[..., 1])
    across = rigid_to[..., 1] - (tx[..., None] * D[..., 1] - ty[..., None] * D[..., 0])
    cot = 1.0 / np.tan(np.radians(params.blend_slot_angle))
    need = dq * np.max(cot * np.abs(across) - along, axis=-1)
    room = sp * params.blend_time
    f0 = np.where((need > room) & (sp > 1e-6), room / np.where(need > 0, need, 1.0), 1.0)
    turn = np.abs(np.asarray(path_turn_rate, dtype=np.float64)) * params.blend_time
    return 1.0 - (1.0 - f0) * np.maximum(1.0 - turn / np.radians(params.blend_limit_turn), 0.0)


def switch_update(sw: SwitchState, signal, dt: float, params: SwitchingParams, n_modes: int,
                  forced_mode=None, rate=1.0, loosen_signal=None
                  ) -> tuple[SwitchState, np.ndarray]:
    """Advance the timers by ``dt`` and decide the level for ``signal`` (the timer restarts
    where ``signal`` is at or above the loosening threshold, with ``release_time`` > 0).

    ``forced_mode`` (int array or None) overrides the decision (a scripted schedule); the blend
    clock advances by ``rate * dt`` (:func:`blend_rate`); ``loosen_signal``: see
    :func:`next_mode`.
    Returns ``(new_state, changed)``; where ``changed``, the timers restart at 0 and the caller
    must set ``blend_offset`` with :func:`reanchor` on the new predecessors (it needs the robots'
    poses, which this module does not see).
    """
    mt = np.asarray(sw.mode_time) + dt
    el = np.asarray(sw.blend_elapsed) + dt * np.asarray(rate, dtype=np.float64)
    if forced_mode is None:
        if params.release_time > 0 and n_modes > 1:  # the quiet timer (release_time)
            mt = np.where(np.asarray(signal) >= loosen_threshold(sw.mode, params, n_modes),
                          0.0, mt)
        new = next_mode(sw.mode, mt, signal, params, n_modes, loosen_signal)
    else:
        new = np.asarray(forced_mode, dtype=np.intp)
    changed = new != np.asarray(sw.mode)
    return SwitchState(new, np.where(changed, 0.0, mt), sw.blend_offset,
                       np.where(changed, 0.0, el)), changed
