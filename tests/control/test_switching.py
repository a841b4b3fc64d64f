"""Formation switching: thresholds, hysteresis, dwell, smooth step, blend continuity, batch."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env.control.switching import (
    SwitchState,
    blend_rate,
    blend_targets,
    next_mode,
    smooth_step,
    switch_update,
)
from carformation_env.presets import SwitchingParams
from tests.tolerance import assert_close

SP = SwitchingParams()


def test_tighten_at_thresholds_loosen_with_hysteresis_and_dwell():
    assert next_mode(0, 0.0, 0.2, SP, 3) == 0
    assert next_mode(0, 0.0, 0.3, SP, 3) == 1
    assert next_mode(0, 0.0, 1.5, SP, 3) == 2  # both thresholds at once
    assert next_mode(1, 0.0, 1.1, SP, 3) == 2
    assert next_mode(2, 10.0, 0.6, SP, 3) == 2  # 0.6 > 0.5 * 1.0: hysteresis holds
    assert next_mode(2, 10.0, 0.4, SP, 3) == 1
    assert next_mode(2, 2.9, 0.0, SP, 3) == 2  # dwell 3 s not over
    assert next_mode(1, 3.0, 0.1, SP, 3) == 0
    assert next_mode(1, 3.0, 0.2, SP, 3) == 1  # 0.2 > 0.5 * 0.25
    assert next_mode(0, 0.0, 100.0, SP, 1) == 0  # a single formation never switches


def _count_switches(params, sigma=0.03, steps=2000):
    rng = np.random.default_rng(0)
    sw = SwitchState(np.asarray(0), np.asarray(0.0), np.zeros((3, 2)), np.asarray(np.inf))
    switches = 0
    for _ in range(steps):  # 100 s at 0.05 s
        sw, ch = switch_update(sw, 0.25 + rng.normal(0, sigma), 0.05, params, 3)
        switches += int(ch)
    return switches


def test_no_chatter_under_a_noisy_signal_near_a_threshold():
    assert _count_switches(SP) <= 3
    literal = SwitchingParams(hysteresis=1.0, dwell_time=0.0)
    assert _count_switches(literal) > 100  # the paper's rule chatters


def test_smooth_step_is_c2():
    x = np.linspace(-0.5, 1.5, 4001)
    s, ds, dds = smooth_step(x)
    assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) >= 0)
    for arr in (ds, dds):
        assert arr[0] == 0 and arr[-1] == 0
    h = x[1] - x[0]
    assert np.max(np.abs(np.gradient(s, h) - ds)[1:-1]) < 1e-3


def test_blend_is_continuous_at_the_switch_and_ends_at_the_formation():
    rng = np.random.default_rng(1)
    pp, pv, pa = (rng.normal(size=(5, 2)) for _ in range(3))
    th = rng.normal(size=5)
    d_from = rng.normal(size=(5, 2))
    mu_to = rng.normal(size=(5, 2))
    slot0, v0, a0 = blend_targets(pp, th, pv, pa, d_from, mu_to, 0.0, 12.0)
    assert np.allclose(slot0, pp + d_from) and np.allclose(v0, pv)
    slot1, v1, a1 = blend_targets(pp, th, pv, pa, d_from, mu_to, 12.0, 12.0)
    c, s = np.cos(th), np.sin(th)
    to = np.stack((c * mu_to[:, 0] - s * mu_to[:, 1], s * mu_to[:, 0] + c * mu_to[:, 1]), -1)
    assert np.allclose(slot1, pp + to) and np.allclose(v1, pv) and np.allclose(a1, pa)
    # Exact time derivative of the slot for a still predecessor.
    z = np.zeros((5, 2))
    e = 6.0
    h = 1e-5
    sp = blend_targets(pp, th, z, z, d_from, mu_to, e + h, 12.0)[0]
    sm = blend_targets(pp, th, z, z, d_from, mu_to, e - h, 12.0)[0]
    v = blend_targets(pp, th, z, z, d_from, mu_to, e, 12.0)[1]
    assert np.allclose((sp - sm) / (2 * h), v, atol=1e-8)


def test_blend_rate_follows_the_leader_progress():
    pv = np.array([0.5, 0.0])
    assert blend_rate(np.array([0.5, 0.0]), pv, SP) == 1.0
    assert blend_rate(np.array([0.25, 0.3]), pv, SP) == pytest.approx(0.5)
    assert blend_rate(np.array([-0.1, 0.0]), pv, SP) == SP.min_blend_rate
    timed = SwitchingParams(blend_clock="time")
    assert blend_rate(np.array([0.0, 0.0]), pv, timed) == 1.0


def test_batch_equals_single():
    rng = np.random.default_rng(2)
    B = 8
    mode = rng.integers(0, 3, B)
    mt = rng.uniform(0, 6, B)
    sig = rng.uniform(0, 2, B)
    batch = next_mode(mode, mt, sig, SP, 3)
    assert [int(next_mode(mode[b], mt[b], sig[b], SP, 3)) for b in range(B)] == batch.tolist()


def test_blend_targets_batch_equals_single():
    rng = np.random.default_rng(3)
    B, N = 4, 6
    pp, pv, pa, d_from, mu = (rng.normal(size=(B, N, 2)) for _ in range(5))
    th = rng.normal(size=(B, N))
    el = rng.uniform(0, 15, B)
    rate = rng.uniform(0.4, 1, B)
    out = blend_targets(pp, th, pv, pa, d_from, mu, el, 12.0, rate)
    for b in range(B):
        single = blend_targets(pp[b], th[b], pv[b], pa[b], d_from[b], mu[b], el[b], 12.0,
                               rate[b])
        for x, y in zip(out, single, strict=True):
            assert_close(x[b], y)  # batch and single calls: to 1e-9


def _switch_times(params, signal, dt=0.05):
    sw = SwitchState(np.asarray(0), np.asarray(0.0), np.zeros((3, 2)), np.asarray(np.inf))
    times, modes = [], []
    for k, s in enumerate(signal):
        sw, ch = switch_update(sw, s, dt, params, 3)
        if ch:
            times.append(k * dt)
            modes.append(int(sw.mode))
    return np.array(times), modes


def test_release_time_a_signal_across_the_band_cannot_chatter():
    release = SwitchingParams(release_time=3.0)
    t = np.arange(0.0, 100.0, 0.05)
    # a signal oscillating across the whole hysteresis band of the first threshold (0.125 ..
    # 0.25), period 2 s, with noise: one tightening, never a loosening
    rng = np.random.default_rng(1)
    sig = 0.2 + 0.15 * np.sin(2 * np.pi * t / 2.0) + rng.normal(0, 0.02, t.size)
    times, modes = _switch_times(release, sig)
    assert modes == [1]
    # without the release timer the same signal switches every few seconds
    assert len(_switch_times(SwitchingParams(), sig)[0]) > 20


@pytest.mark.parametrize("period", [4.0, 7.0, 13.0, 29.0])
def test_at_most_one_switch_per_dwell_between_a_tightening_and_a_loosening(period):
    params = SwitchingParams(release_time=3.0)
    t = np.arange(0.0, 200.0, 0.05)
    sig = 0.2 + 0.2 * np.sin(2 * np.pi * t / period)  # around the first threshold
    times, modes = _switch_times(params, sig)
    wait = max(params.dwell_time, params.release_time)
    loosen = np.nonzero(np.diff([0, *modes]) < 0)[0]
    # every loosening comes at least max(dwell, release) after the switch before it
    assert all(times[i] - (times[i - 1] if i else 0.0) >= wait - 1e-9 for i in loosen)
    # so in any window of one dwell there is at most one loosening, and tightening-loosening
    # pairs are at least a dwell apart
    assert np.all(np.diff(times[loosen]) >= wait - 1e-9)
    assert len(times) <= 2 * (200.0 / max(period, wait)) + 1


def test_release_timer_restarts_while_the_signal_is_high():
    params = SwitchingParams(release_time=3.0)
    # 5 s above the loosening threshold in level 1, then quiet: loosens 3 s after the quiet
    sig = np.r_[np.full(10, 0.3), np.full(100, 0.2), np.zeros(200)]
    times, modes = _switch_times(params, sig)
    assert modes == [1, 0]
    assert times[1] == pytest.approx(0.05 * 110 + 3.0 - 0.05, abs=0.051)
    with pytest.raises(ValueError, match="release_time"):
        SwitchingParams(release_time=-1.0)


def test_loosening_waits_for_the_looser_formations_predicted_signal():
    params = SwitchingParams(release_time=3.0, predict_loosening=True)
    # quiet for 10 s in level 2: loosens, unless the looser formation would be in range
    assert next_mode(2, 10.0, 0.0, params, 3, loosen_signal=0.0) == 1
    assert next_mode(2, 10.0, 0.0, params, 3, loosen_signal=0.6) == 2  # 0.6 > 0.5 * 1.0
    assert next_mode(1, 10.0, 0.0, params, 3, loosen_signal=0.2) == 1  # 0.2 > 0.5 * 0.25
    assert next_mode(1, 10.0, 0.0, params, 3, loosen_signal=0.1) == 0
    assert next_mode(0, 0.0, 0.3, params, 3, loosen_signal=5.0) == 1  # tightening unaffected
    with pytest.raises(TypeError, match="predict_loosening"):
        SwitchingParams(predict_loosening=1)
    # a pending passage is an infinite predicted signal: it holds any level
    assert next_mode(2, 10.0, 0.0, params, 3, loosen_signal=np.inf) == 2
    with pytest.raises(ValueError, match="passage_clearance"):
        SwitchingParams(passage_clearance=-0.5)
