"""Tests of carformation_env.actuators: eq (13) scaling, eq (15) lag, the steering limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carformation_env import actuators as act
from carformation_env import integrators as integ
from carformation_env.params import ActuatorParams, VehicleParams
from tests.tolerance import assert_close

PHI_MAX = math.radians(60.0)

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
limit = st.floats(1e-3, 1e3)


# --------------------------------------------------------------------------- saturation
@settings(deadline=None, max_examples=300)
@given(t1=finite, t2=finite, l1=limit, l2=limit)
def test_saturation_keeps_direction_and_limits(t1, t2, l1, l2):
    U = np.array([t1, t2])
    lim = np.array([l1, l2])
    Us, saturated = act.saturate(U, (l1, l2))
    ratio_in = np.max(np.abs(U) / lim)
    assert bool(saturated) == (ratio_in > 1.0)
    assert np.all(np.abs(Us) <= lim)  # exactly, not to rounding
    if not saturated:
        assert np.array_equal(Us, U)
        return
    # same direction: parallel (cross product ~ 0), same signs, scaled by 1/rho
    assert abs(Us[0] * U[1] - Us[1] * U[0]) <= 4e-16 * abs(U[0] * U[1]) / ratio_in + 1e-300
    assert np.all(np.sign(Us) * np.sign(U) >= 0)  # no component flips sign
    representable = np.abs(U) / ratio_in >= np.finfo(float).tiny  # not lost to underflow
    assert np.array_equal(np.sign(Us)[representable], np.sign(U)[representable])
    np.testing.assert_allclose(Us, U / ratio_in, rtol=4e-16, atol=1e-300)
    assert np.max(np.abs(Us) / lim) == 1.0


def test_saturation_cases_of_eq13():
    lim = (0.5, 2.0)
    cmd = np.array([[2.0, 1.0], [0.1, -8.0], [0.25, 1.0], [-1.0, 4.0], [0.0, 0.0]])
    Us, sat = act.saturate(cmd, lim)
    np.testing.assert_allclose(Us, [[0.5, 0.25], [0.025, -2.0], [0.25, 1.0], [-0.5, 2.0],
                                    [0.0, 0.0]], rtol=1e-15)
    assert sat.tolist() == [True, True, False, True, False]


# --------------------------------------------------------------------------- lag
@pytest.mark.parametrize("tau_f, dt", [(0.1, 0.05), (0.3, 0.02), (0.05, 0.1)])
def test_exact_lag_step_response_is_analytic(tau_f, dt):
    p = ActuatorParams(lag_time_constant=tau_f, lag_mode="exact")
    c = np.array([0.6, -0.8])
    lag = act.lag_init(np.zeros(2))
    for k in range(1, 60):
        out, lag, lagged, clipped = act.lag_step(lag, c, dt, p)
        np.testing.assert_allclose(out, c * (1.0 - np.exp(-k * dt / tau_f)), rtol=0,
                                   atol=1e-14)
        assert not clipped
        assert bool(lagged) == bool(np.abs(out - c).max() > 1e-9)


def test_exact_lag_within_the_chain_equals_the_hold_solution_of_the_ode():
    """The exact mode is the zero-order-hold solution of tau_f' = (tau - tau_f) / tau_f."""
    from scipy.integrate import solve_ivp

    p = ActuatorParams(lag_time_constant=0.1)
    dt = 0.05
    cmds = np.array([[0.3, 0.5], [-0.9, 0.2], [0.7, -1.0], [0.0, 0.0], [1.0, 1.0]])
    lag = act.lag_init(np.zeros(2))
    y = np.zeros(2)
    for c in cmds:
        out, lag, _, _ = act.lag_step(lag, c, dt, p)
        sol = solve_ivp(lambda t, z, c=c: (c - z) / 0.1, (0, dt), y, rtol=1e-12, atol=1e-14)
        y = sol.y[:, -1]
        np.testing.assert_allclose(out, y, atol=1e-10)


@pytest.mark.parametrize("tau_f, dt", [(0.1, 0.05), (0.1, 0.1), (0.2, 0.05)])
def test_paper_lag_dc_gain_exceeds_one_unclipped(tau_f, dt):
    """Eq (15) as printed converges to (h/2) coth(h/2) > 1 times a constant input, h = dt/tau_f."""
    big = ActuatorParams(tau1_max=1e6, tau2_max=1e6, lag_time_constant=tau_f, lag_mode="paper")
    c = np.array([1.0, -0.5])
    lag = act.lag_init(np.zeros(2))
    for _ in range(2000):
        out, lag, _, clipped = act.lag_step(lag, c, dt, big)
        assert not clipped
    h = dt / tau_f
    gain = 0.5 * h / math.tanh(0.5 * h)
    assert gain > 1.0
    np.testing.assert_allclose(out / c, gain, rtol=1e-12)


def test_paper_lag_is_eq15_as_printed():
    p = ActuatorParams(tau1_max=1e6, tau2_max=1e6, lag_time_constant=0.1, lag_mode="paper")
    prev_out, prev_in, new_in = np.array([0.2, -0.1]), np.array([0.4, 0.3]), np.array([0.5, 0.9])
    dt, rho = 0.05, 0.1
    e = math.exp(-dt / rho)
    expected = prev_out * e + (new_in + prev_in * e) * dt / (2 * rho)
    out, new_state, _, _ = act.lag_step(act.LagState(prev_out, prev_in), new_in, dt, p)
    np.testing.assert_allclose(out, expected, rtol=1e-15)
    assert np.array_equal(new_state.previous_input, new_in)


def test_paper_lag_is_clipped_in_the_default_limits():
    p = ActuatorParams(lag_mode="paper")  # tau1max = tau2max = 1, tau_f = 0.1
    c = np.array([1.0, -1.0])  # at the limits
    lag = act.lag_init(np.zeros(2))
    clipped_any = False
    for _ in range(200):
        out, lag, _, clipped = act.lag_step(lag, c, 0.05, p)
        assert np.all(np.abs(out) <= 1.0)
        clipped_any |= bool(clipped)
    assert clipped_any
    assert np.array_equal(out, c)  # sits on the limit instead of 1.02 x


@settings(deadline=None, max_examples=100)
@given(mode=st.sampled_from(["exact", "paper", "none"]), tau_f=st.floats(0.0, 1.0),
       dt=st.floats(1e-3, 0.5), seq=st.lists(st.tuples(finite, finite), min_size=1, max_size=30),
       start=st.tuples(finite, finite))
def test_chain_output_never_beyond_the_limits(mode, tau_f, dt, seq, start):
    p = ActuatorParams(lag_time_constant=tau_f, lag_mode=mode)
    lag = act.lag_init(np.array(start))  # even a lag started outside the limits
    lim = np.array(p.limits)
    for cmd in seq:
        applied, lag, _ = act.actuate(np.array(cmd), lag, 0.0, dt, p)
        assert np.all(np.abs(applied) <= lim)
        assert np.all(np.abs(lag.output) <= lim)


def test_no_lag_modes_pass_the_command_through():
    c = np.array([0.3, -0.7])
    for p in (ActuatorParams(lag_mode="none"), ActuatorParams(lag_time_constant=0.0)):
        out, _, lagged, clipped = act.lag_step(act.lag_init(np.zeros(2)), c, 0.05, p)
        assert np.array_equal(out, c) and not lagged and not clipped


# --------------------------------------------------------------------------- steering limit
def test_limit_steering_clips_exactly_to_the_reachable_range():
    dt = 0.05
    tau2, limited = act.limit_steering([1.0, -1.0, 0.5, -3.0], [PHI_MAX - 0.01, 0.0, 0.0,
                                                                -PHI_MAX + 0.02], dt, PHI_MAX)
    np.testing.assert_allclose(tau2, [0.2, -1.0, 0.5, -0.4], rtol=1e-12)
    assert limited.tolist() == [True, False, False, True]


@settings(deadline=None, max_examples=150)
@given(phi0=st.floats(-PHI_MAX, PHI_MAX), dt=st.floats(1e-3, 0.2),
       substeps=st.integers(1, 5), mode=st.sampled_from(["exact", "paper", "none"]),
       seq=st.lists(st.tuples(finite, st.one_of(finite, st.sampled_from([1e9, -1e9]))),
                    min_size=1, max_size=40))
def test_phi_never_exceeds_phi_max_under_adversarial_tau2(phi0, dt, substeps, mode, seq):
    """actuate -> integrators.step -> clamp_steering keeps |phi| <= phi_max exactly.

    The integrated phi itself may pass phi_max only by a few ulps (rounding of phi + tau2 dt in
    the RK4 stages and substeps); clamp_steering removes those.
    """
    ap = ActuatorParams(tau2_max=1e9, lag_mode=mode)  # let adversarial tau2 reach the limit
    vp = VehicleParams()
    s = np.array([0.0, 0.0, 0.2, phi0, 0.5])
    lag = act.lag_init(np.zeros(2))
    ulp = np.spacing(ap.phi_max)
    for cmd in seq:
        applied, lag, report = act.actuate(np.array(cmd), lag, s[3], dt, ap)
        raw = integ.step(s, applied, dt, vp, substeps=substeps)
        assert abs(raw[3]) <= ap.phi_max + 8 * ulp
        s = act.clamp_steering(raw, ap.phi_max)
        assert abs(s[3]) <= ap.phi_max
        assert np.array_equal(np.delete(s, 3), np.delete(raw, 3))


def test_clamp_steering_removes_the_rounding_excess_of_the_tau2_clip():
    rng = np.random.default_rng(3)
    n = 20000
    vp = VehicleParams()
    phi = rng.uniform(-PHI_MAX, PHI_MAX, n)
    tau2, _ = act.limit_steering(rng.choice([-1e3, 1e3], n), phi, 0.033, PHI_MAX)
    s = np.column_stack([np.zeros((n, 3)), phi, np.ones(n)])
    raw = integ.step(s, np.column_stack([np.zeros(n), tau2]), 0.033, vp, substeps=3)
    # the excess is rounding only
    assert (np.abs(raw[:, 3]) - PHI_MAX).max() <= 8 * np.spacing(PHI_MAX)
    out = act.clamp_steering(raw, PHI_MAX)
    assert np.abs(out[:, 3]).max() <= PHI_MAX
    # and the clamp is a no-op inside the range, and does not touch its input
    inside = np.abs(raw[:, 3]) <= PHI_MAX
    assert np.array_equal(out[inside], raw[inside])
    assert not np.shares_memory(out, raw)


# --------------------------------------------------------------------------- report flags
def test_actuator_report_flags():
    p = ActuatorParams()  # limits 1, tau_f 0.1 exact
    dt = 0.05
    cmd = np.array([[2.0, 0.0],    # 0: saturated (tau1)
                    [0.5, 0.5],    # 1: plain, lag at rest at the command: nothing acts
                    [0.5, 0.5],    # 2: plain, lag at rest elsewhere: lagged
                    [0.0, 1.0]])   # 3: steering limited (phi at the limit)
    lag = act.LagState(np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 0.0], [0.0, 1.0]]),
                       np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 0.0], [0.0, 1.0]]))
    phi = np.array([0.0, 0.0, 0.0, PHI_MAX])
    applied, new_lag, rep = act.actuate(cmd, lag, phi, dt, p)
    assert rep.saturated.tolist() == [True, False, False, False]
    assert rep.lagged.tolist() == [False, False, True, False]
    assert rep.lag_clipped.tolist() == [False, False, False, False]
    assert rep.steering_limited.tolist() == [False, False, False, True]
    assert applied[3, 1] == 0.0
    assert new_lag.output[3, 1] == 1.0  # the lag keeps its output; the limit is a plant clip
    np.testing.assert_array_equal(applied[1], [0.5, 0.5])
    # eq (15) clipping is flagged only in "paper" mode
    pp = ActuatorParams(lag_mode="paper")
    lag_p = act.lag_init(np.array([[1.0, 1.0]]))
    _, _, rep_p = act.actuate(np.array([[1.0, 1.0]]), lag_p, np.zeros(1), dt, pp)
    assert rep_p.lag_clipped.tolist() == [True]
    assert all(f.shape == (4,) and f.dtype == bool for f in rep)


def test_steering_torque_uses_the_damping_coefficient():
    np.testing.assert_allclose(act.steering_torque(np.array([1.0, -0.3])), [2.0, -0.6])
    p = ActuatorParams(steering_damping=0.25)
    assert act.steering_torque(0.5, p) == 2.0


# --------------------------------------------------------------------------- batches
def test_actuate_batch_of_64_equals_single_calls():
    rng = np.random.default_rng(9)
    for mode in ("exact", "paper"):
        p = ActuatorParams(lag_mode=mode)
        cmd = rng.uniform(-3, 3, (64, 2))
        lag = act.LagState(rng.uniform(-1, 1, (64, 2)), rng.uniform(-1, 1, (64, 2)))
        phi = rng.uniform(-PHI_MAX, PHI_MAX, 64)
        out_b, lag_b, rep_b = act.actuate(cmd, lag, phi, 0.05, p)
        for i in range(64):
            out_i, lag_i, rep_i = act.actuate(cmd[i], act.LagState(lag.output[i],
                                                                   lag.previous_input[i]),
                                              phi[i], 0.05, p)
            assert_close(out_b[i], out_i)  # batch and single calls: to 1e-9
            assert_close(lag_b.output[i], lag_i.output)
            assert_close(lag_b.previous_input[i], lag_i.previous_input)
            for fb, fi in zip(rep_b, rep_i, strict=True):
                assert fb[i] == fi
    # (B, N, 2) batch axes
    p = ActuatorParams()
    cmd = rng.uniform(-3, 3, (8, 7, 2))
    out, lag_new, rep = act.actuate(cmd, act.lag_init(np.zeros((8, 7, 2))), np.zeros((8, 7)),
                                    0.05, p)
    flat, _, rep_flat = act.actuate(cmd.reshape(56, 2), act.lag_init(np.zeros((56, 2))),
                                    np.zeros(56), 0.05, p)
    assert out.shape == (8, 7, 2) and rep.saturated.shape == (8, 7)
    assert_close(out.reshape(56, 2), flat)
    assert np.array_equal(rep.saturated.reshape(56), rep_flat.saturated)


# --------------------------------------------------------------------------- errors
LAG0 = act.lag_init(np.zeros(2))


@pytest.mark.parametrize("bad", [[1.0, 2.0, 3.0], [[1.0]], 1.0])
def test_bad_command_shape_names_command(bad):
    with pytest.raises(ValueError, match="command must have shape"):
        act.actuate(bad, LAG0, 0.0, 0.05)
    with pytest.raises(ValueError, match="command must have shape"):
        act.saturate(bad, (1.0, 1.0))


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_inputs_name_the_argument(value):
    with pytest.raises(ValueError, match="command must be finite"):
        act.actuate([value, 0.0], LAG0, 0.0, 0.05)
    with pytest.raises(ValueError, match="command must be finite"):
        act.saturate([0.0, value], (1.0, 1.0))
    with pytest.raises(ValueError, match="phi must be finite"):
        act.actuate([0.1, 0.0], LAG0, value, 0.05)
    with pytest.raises(ValueError, match="tau2 must be finite"):
        act.limit_steering(value, 0.0, 0.05, PHI_MAX)
    with pytest.raises(ValueError, match="state.output must be finite"):
        act.lag_step(act.LagState(np.array([value, 0.0]), np.zeros(2)), [0.1, 0.1], 0.05,
                     ActuatorParams())
    with pytest.raises(ValueError, match="state must be finite"):
        act.clamp_steering([0.0, 0.0, 0.0, value, 0.0], PHI_MAX)


@pytest.mark.parametrize("limits", [(0.0, 1.0), (1.0, -1.0), (np.inf, 1.0), (np.nan, 1.0),
                                    (1.0,), (1.0, 1.0, 1.0)])
def test_bad_limits_name_limits(limits):
    with pytest.raises(ValueError, match="limits"):
        act.saturate([0.5, 0.5], limits)


@pytest.mark.parametrize("dt", [0.0, -0.05, np.nan, np.inf])
def test_bad_dt_names_dt(dt):
    with pytest.raises(ValueError, match="dt"):
        act.actuate([0.1, 0.1], LAG0, 0.0, dt)
    with pytest.raises(ValueError, match="dt"):
        act.lag_step(LAG0, [0.1, 0.1], dt, ActuatorParams())
    with pytest.raises(ValueError, match="dt"):
        act.limit_steering(0.1, 0.0, dt, PHI_MAX)


@pytest.mark.parametrize("phi_max", [0.0, -0.1, math.pi / 2, 2.0, np.nan])
def test_bad_phi_max_names_phi_max(phi_max):
    with pytest.raises(ValueError, match="phi_max"):
        act.limit_steering(0.1, 0.0, 0.05, phi_max)
    with pytest.raises(ValueError, match="phi_max"):
        act.clamp_steering([0.0, 0.0, 0.0, 0.1, 0.0], phi_max)


def test_mismatched_shapes_name_the_argument():
    with pytest.raises(ValueError, match="phi shape"):
        act.actuate(np.zeros((7, 2)), act.lag_init(np.zeros((7, 2))), np.zeros((7, 1)), 0.05)
    with pytest.raises(ValueError, match="phi shape"):
        act.actuate(np.zeros((7, 2)), act.lag_init(np.zeros((7, 2))), np.zeros(5), 0.05)
    with pytest.raises(ValueError, match="state.output shape"):
        act.actuate(np.zeros((7, 2)), act.lag_init(np.zeros((3, 2))), np.zeros(7), 0.05)
    with pytest.raises(ValueError, match=r"state must have shape \(\.\.\., 5\)"):
        act.clamp_steering(np.zeros((3, 7)), PHI_MAX)
