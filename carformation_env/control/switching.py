"""Formation switching (paper section 7), with hysteresis, dwell time and a slot blend.

Formations are levels ``0 .. M-1`` ordered from loosest to tightest (the paper: arrowhead,
double line, convoy). The switching signal ``S`` is the summed obstacle repulsion divided by k_po
(:func:`carformation_env.control.field.field_acceleration`), shared by all robots:

- tighten from level m to the highest level k with ``S > thresholds[k-1]`` (k > m), at once;
- loosen from m to m - 1 when ``S < hysteresis * thresholds[m-1]`` and the group has been in m for
  at least ``dwell_time`` (spec sections 6-7: without hysteresis and dwell the formation chatters).

After a switch each robot's slot moves from where it was (possibly itself a blend) to the new
formation's along a C2 quintic smooth step in the world frame over ``blend_time`` (spec section
7). The blend is carried as weights over the M formations: ``w(t) = (1 - s) w_from + s e_mode``,
``s = q((t - t_switch)/blend_time)``, ``q(x) = 10x^3 - 15x^4 + 6x^5``; the desired slot is
``sum_m w_m slot_m`` and its velocity and acceleration include the exact w-dot, w-ddot terms.

Every function is pure and works with any leading batch axes (mode ``(...)``, weights ``(..., M)``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from carformation_env.presets import SwitchingParams

__all__ = ["SwitchState", "switch_init", "smooth_step", "blend_weights", "next_mode",
           "switch_update"]


class SwitchState(NamedTuple):
    """Formation-switching state (arrays; scalars for a single environment)."""

    mode: np.ndarray
    """int ``(...)``, index of the current (target) formation level."""
    mode_time: np.ndarray
    """[s] ``(...)``, time since the last switch (or since reset)."""
    blend_from: np.ndarray
    """``(..., M)``, formation weights at the moment of the last switch (sum to 1)."""
    blend_elapsed: np.ndarray
    """[s] ``(...)``, time since the blend started (>= blend_time: blend finished)."""


def switch_init(mode, n_modes: int) -> SwitchState:
    """Start in level ``mode`` (no blend)."""
    mode = np.asarray(mode, dtype=np.intp)
    w = np.zeros(mode.shape + (n_modes,))
    np.put_along_axis(w, mode[..., None], 1.0, axis=-1)
    big = np.full(mode.shape, np.inf)
    return SwitchState(mode, np.zeros(mode.shape), w, big)


def smooth_step(x):
    """Quintic smooth step q(x) on [0, 1] (0 before, 1 after) and its first two derivatives."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    x2 = x * x
    s = x2 * x * (10.0 - 15.0 * x + 6.0 * x2)
    ds = 30.0 * x2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


def blend_weights(sw: SwitchState, blend_time: float, rate=1.0):
    """Formation weights ``(..., M)`` and their first and second time derivatives.

    ``rate`` ``(...)`` is d(blend_elapsed)/dt (1: the blend runs in time); the derivatives take
    it as constant over the step.
    """
    n_modes = sw.blend_from.shape[-1]
    target = (np.arange(n_modes) == np.asarray(sw.mode)[..., None]).astype(np.float64)
    if blend_time <= 0:
        z = np.zeros_like(target)
        return target, z, z
    s, ds, dds = smooth_step(np.asarray(sw.blend_elapsed) / blend_time)
    rate = np.asarray(rate, dtype=np.float64)
    delta = target - sw.blend_from
    w = sw.blend_from + s[..., None] * delta
    wd = (ds * rate / blend_time)[..., None] * delta
    wdd = (dds * (rate / blend_time) ** 2)[..., None] * delta
    return w, wd, wdd


def next_mode(mode, mode_time, signal, params: SwitchingParams, n_modes: int):
    """The level after observing ``signal`` (tighten at once; loosen with hysteresis and dwell)."""
    mode = np.asarray(mode, dtype=np.intp)
    th = np.asarray(params.thresholds[: n_modes - 1], dtype=np.float64)
    if th.size == 0:
        return mode
    signal = np.asarray(signal, dtype=np.float64)
    level = np.sum(signal[..., None] > th, axis=-1)
    lower = th[np.clip(mode - 1, 0, th.size - 1)] * params.hysteresis
    loosen = (mode > 0) & (signal < lower) & (np.asarray(mode_time) >= params.dwell_time)
    return np.where(level > mode, level, np.where(loosen, mode - 1, mode)).astype(np.intp)


def switch_update(sw: SwitchState, signal, dt: float, params: SwitchingParams,
                  forced_mode=None, rate=1.0) -> SwitchState:
    """Advance the switching state by ``dt`` and apply the decision for ``signal``.

    ``forced_mode`` (int array or None) overrides the decision (a scripted schedule);
    ``rate`` is d(blend_elapsed)/dt (1: the blend runs in time).
    """
    n_modes = sw.blend_from.shape[-1]
    mt = sw.mode_time + dt
    el = sw.blend_elapsed + dt * np.asarray(rate, dtype=np.float64)
    adv = SwitchState(sw.mode, mt, sw.blend_from, el)
    if forced_mode is None:
        new = next_mode(sw.mode, mt, signal, params, n_modes)
    else:
        new = np.asarray(forced_mode, dtype=np.intp)
    changed = new != sw.mode
    if not np.any(changed):
        return adv
    w_now, _, _ = blend_weights(adv, params.blend_time)
    return SwitchState(
        new,
        np.where(changed, 0.0, mt),
        np.where(changed[..., None], w_now, sw.blend_from),
        np.where(changed, 0.0, el),
    )
