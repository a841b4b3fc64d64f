"""Formation switching: thresholds, hysteresis, dwell, smooth step, blend continuity, batch."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env.control.formations import (
    body_offsets,
    formation_table,
    rigid_offsets,
    world_offset,
)
from carformation_env.control.switching import (
    SwitchState,
    blend_limit,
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


def _blend_run(n, names, angle, psi=0.4, v=0.5, dt=0.05, T=12.0):
    """A blend from the finished formation ``names[0]`` to ``names[1]`` of n robots on their
    slots and on the path's heading psi, the leader at its path speed v (leader-progress rate
    1): per step the blend-limit factor and each slot's velocity along and across the path
    (each slot's velocity its predecessor's plus the blend term of ``blend_targets``)."""
    params = SwitchingParams(blend_time=T, blend_slot_angle=angle)
    frm, to = (formation_table(nm, n) for nm in names)
    r_from, r_to = rigid_offsets(frm, 0.0), rigid_offsets(to, 0.0)
    pred = np.maximum(to.predecessor, 0)
    heading = np.full(n, psi)
    tangent = np.array([np.cos(psi), np.sin(psi)])
    normal = np.array([-tangent[1], tangent[0]])
    d_from = world_offset(heading, r_from - r_from[pred])
    d_from[0] = 0.0
    mu_to = body_offsets(to)
    el, factors, along, across = 0.0, [], [], []
    while el < T:
        f = float(blend_limit(d_from, to.predecessor, r_to, el, v * tangent, 0.0, params))
        vel = np.tile(v * tangent, (n, 1))
        for _ in range(n):  # down the chain: each slot's velocity on its predecessor's
            vel = blend_targets(np.zeros((n, 2)), heading, vel[pred], np.zeros((n, 2)),
                                d_from, mu_to, el, T, f)[1]
            vel[0] = v * tangent
        factors.append(f)
        along.append(vel @ tangent)
        across.append(vel @ normal)
        el += dt * f
    return np.array(factors), np.array(along), np.array(across)


@pytest.mark.parametrize("n", range(3, 21))
def test_blend_slot_angle_no_slot_moves_backwards(n):
    """SwitchingParams.blend_slot_angle: over every blend between the paper's formations
    (loosest to tightest and back) of 3 ... 20 robots on a straight path, with the limit at
    65 deg (the default preset's) no slot moves backwards along the path or more than 65 deg
    off its heading; at 90 deg none moves backwards."""
    names = ("arrowhead", "double_line", "convoy")
    for a, b in [(0, 2), (0, 1), (1, 2), (2, 0), (1, 0), (2, 1)]:
        for angle in (65.0, 90.0):
            f, along, across = _blend_run(n, (names[a], names[b]), angle)
            assert np.all(along > -1e-9), (n, a, b, angle)
            cot = 1.0 / np.tan(np.radians(angle))
            assert np.all(along - cot * np.abs(across) > -1e-9), (n, a, b, angle)
            assert f.min() > 0.0


def test_blend_slot_angle_is_needed_and_spares_the_short_formations():
    """Without the limit the N = 12 arrowhead -> convoy blend moves the last slots backwards
    (at the quintic's peak); with it that blend is slowed (longer than 12 s); up to N = 6 no
    blend between the paper's formations is slowed at 65 deg (factor 1 throughout)."""
    f, along, _ = _blend_run(12, ("arrowhead", "convoy"), np.inf)
    assert along.min() < -0.1 and np.all(f == 1.0)
    f, along, _ = _blend_run(12, ("arrowhead", "convoy"), 65.0)
    assert f.min() < 0.5 and len(f) * 0.05 > 16.0
    for n in range(2, 7):
        for names in [("arrowhead", "convoy"), ("arrowhead", "double_line"),
                      ("double_line", "convoy")]:
            assert np.all(_blend_run(n, names, 65.0)[0] == 1.0), (n, names)


def test_blend_limit_fades_out_on_a_turning_path():
    """SwitchingParams.blend_limit_turn: the slowing fades linearly with the path's heading
    change over one blend, and is gone from blend_limit_turn (30 deg) on."""
    n = 12
    to = formation_table("convoy", n)
    r_from, r_to = rigid_offsets(formation_table("arrowhead", n), 0.0), rigid_offsets(to, 0.0)
    d_from = r_from - r_from[np.maximum(to.predecessor, 0)]
    d_from[0] = 0.0
    params = SwitchingParams(blend_slot_angle=65.0)
    args = (d_from, to.predecessor, r_to, 6.0, np.array([0.5, 0.0]))
    f0 = float(blend_limit(*args, 0.0, params))
    assert f0 < 0.6
    full = np.radians(params.blend_limit_turn) / params.blend_time  # [rad/s]
    for frac in (0.25, 0.5, 0.75):
        for sign in (1.0, -1.0):
            got = float(blend_limit(*args, sign * frac * full, params))
            assert got == pytest.approx(1.0 - (1.0 - f0) * (1.0 - frac), rel=1e-12)
    assert float(blend_limit(*args, full, params)) == 1.0
    assert float(blend_limit(*args, 3.0 * full, params)) == 1.0
    with pytest.raises(ValueError, match="blend_limit_turn"):
        SwitchingParams(blend_limit_turn=0.0)


def test_blend_limit_batch_equals_single_and_is_off_outside_a_blend():
    rng = np.random.default_rng(5)
    B, N = 5, 9
    params = SwitchingParams(blend_slot_angle=75.0)
    d_from = rng.normal(size=(B, N, 2)) * 2.0
    rigid = rigid_offsets(formation_table("convoy", N), 0.0)
    pred = np.stack([formation_table(nm, N).predecessor for nm in
                     ("convoy", "arrowhead", "double_line", "convoy", "arrowhead")])
    el = rng.uniform(0.0, 12.0, B)
    pv = rng.normal(size=(B, 2))
    w = rng.uniform(-0.02, 0.02, B)
    out = blend_limit(d_from, pred, rigid, el, pv, w, params)
    assert out.shape == (B,) and np.all((out > 0) & (out <= 1)) and np.any(out < 1)
    for b in range(B):
        assert_close(out[b], blend_limit(d_from[b], pred[b], rigid, el[b], pv[b], w[b], params))
    assert np.all(blend_limit(d_from, pred, rigid, np.inf, pv, w, params) == 1.0)  # finished
    assert np.all(blend_limit(d_from, pred, rigid, el, np.zeros(2), w, params) == 1.0)  # v = 0
    assert np.all(blend_limit(d_from, pred, rigid, el, pv, w, SP) == 1.0)  # off (inf)


@pytest.mark.parametrize("value", [0.0, -10.0, 90.5, 180.0, float("nan"), -float("inf")])
def test_blend_slot_angle_out_of_range_names_it(value):
    with pytest.raises(ValueError, match="blend_slot_angle"):
        SwitchingParams(blend_slot_angle=value)
    with pytest.raises(TypeError, match="blend_slot_angle"):
        SwitchingParams(blend_slot_angle="80")


def test_blend_slot_angle_in_the_presets():
    from carformation_env.presets import get_preset

    assert get_preset("paper-calibrated").switching.blend_slot_angle == 65.0
    assert get_preset("paper-literal").switching.blend_slot_angle == np.inf
    assert get_preset("prototype").switching.blend_slot_angle == np.inf
