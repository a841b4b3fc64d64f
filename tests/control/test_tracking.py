"""Feedback linearisation, eq (8)-(11): exactness, gains, regularisation, closed loop, batch."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env import actuators, dynamics, integrators
from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.control.tracking import linearizing_command, outer_loop, tracking_command
from carformation_env.params import ActuatorParams, VehicleParams
from carformation_env.presets import ControllerParams
from tests.tolerance import assert_close

VP = VehicleParams()
GAINS = ControllerParams()


def _random_states(rng, n):
    s = np.empty((n, 5))
    s[:, :2] = rng.uniform(-5, 5, (n, 2))
    s[:, 2] = rng.uniform(-np.pi, np.pi, n)
    s[:, 3] = rng.uniform(-1.0, 1.0, n)
    s[:, 4] = rng.choice([-1, 1], n) * rng.uniform(0.06, 2.0, n)  # |u| > u_min: unregularised
    return s


def test_eq11_exact_through_body_accelerations():
    rng = np.random.default_rng(0)
    s = _random_states(rng, 2000)
    V = rng.normal(0, 2, (2000, 2))
    cmd = linearizing_command(s, V, VP, GAINS.u_min)
    a_t, a_n, _ = dynamics.body_accelerations(s, cmd, VP)
    c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
    acc = np.stack((c * a_t - sn * a_n, sn * a_t + c * a_n), axis=-1)
    assert np.max(np.abs(acc - V)) < 1e-12


def test_eq11_exact_through_the_papers_seven_state_form():
    rng = np.random.default_rng(1)
    s = _random_states(rng, 500)
    V = rng.normal(0, 2, (500, 2))
    cmd = linearizing_command(s, V, VP, GAINS.u_min)
    Xd = dynamics.full_derivative(dynamics.reduced_to_full(s, VP), cmd, VP)
    assert np.max(np.abs(Xd[:, 1] - V[:, 0])) < 1e-11
    assert np.max(np.abs(Xd[:, 3] - V[:, 1])) < 1e-11


def test_gains_velocity_k1_k3_position_k2_k4():
    pos = np.array([1.0, 0.0])
    z = np.zeros(2)
    V = outer_loop(pos, z, z, z, z, GAINS)  # position error only (1 m in x)
    assert V[0] == pytest.approx(-GAINS.position_error_bound * GAINS.k2)
    V = outer_loop(z, np.array([0.0, 0.1]), z, z, z, GAINS)  # velocity error only (y)
    assert V[1] == pytest.approx(-0.1 * GAINS.k3)
    V = outer_loop(np.array([0.0, 0.2]), z, z, z, np.array([0.3, -0.1]), GAINS)
    assert V == pytest.approx([0.3, -0.1 - 0.2 * GAINS.k4])


def test_position_error_bound_keeps_direction():
    V = outer_loop(np.array([3.0, 4.0]), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2),
                   GAINS)
    e = np.array([-V[0] / GAINS.k2, -V[1] / GAINS.k4])
    assert np.linalg.norm(e) == pytest.approx(GAINS.position_error_bound)
    assert e[1] / e[0] == pytest.approx(4 / 3)


def test_speed_regularised_in_controller_only():
    s = np.array([0.0, 0.0, 0.3, 0.2, 0.0])
    before = s.copy()
    cmd = linearizing_command(s, np.array([0.1, 0.2]), VP, 0.05)
    assert np.all(np.isfinite(cmd)) and np.array_equal(s, before)
    # u = 0 uses u_reg = +u_min; u = -0.01 uses -u_min.
    ref = linearizing_command(s + [0, 0, 0, 0, 0.05], np.array([0.1, 0.2]), VP, 0.05)
    assert cmd[1] == pytest.approx(ref[1] * 1.0, rel=0.05)


def test_batch_equals_single():
    rng = np.random.default_rng(3)
    B, N = 5, 7
    s = _random_states(rng, B * N).reshape(B, N, 5)
    pd, vd, ad = (rng.normal(size=(B, N, 2)) for _ in range(3))
    cmd, V = tracking_command(s, pd, vd, ad, GAINS, VP)
    for b in range(B):
        cb, Vb = tracking_command(s[b], pd[b], vd[b], ad[b], GAINS, VP)
        assert_close(cb, cmd[b])  # batch and single calls: to 1e-9
        assert_close(Vb, V[b])


def _closed_loop(path: PathSpec, state0, seconds: float, dt: float = 0.05):
    ap = ActuatorParams()
    s = np.asarray(state0, dtype=float)[None]
    lag = actuators.lag_init(np.zeros((1, 2)))
    out = []
    for k in range(int(round(seconds / dt))):  # step cap
        p, v, a = path_eval(path, np.array([k * dt]))
        cmd, _ = tracking_command(s, p, v, a, GAINS, VP)
        applied, lag, _ = actuators.actuate(cmd, lag, s[:, 3], dt, ap)
        s = integrators.step(s, applied, dt, VP)
        out.append((s[0].copy(), path_eval(path, (k + 1) * dt)[0]))
    return out


def test_converges_onto_a_line_from_a_lateral_offset_without_overshoot():
    line = PathSpec("line", speed=0.5)
    traj = _closed_loop(line, [0.0, 0.6, 0.0, 0.0, 0.5], 50.0)
    y = np.array([s[1] for s, _ in traj])
    assert abs(y[-1]) < 0.01
    assert y.min() > -0.01  # never crosses to the other side (no overshoot)
    assert np.all(np.diff(y[int(10 / 0.05):]) <= 1e-6)  # monotone once the transient is over
    theta = np.array([s[2] for s, _ in traj])
    assert np.abs(theta).max() < np.radians(45)


def test_tracks_a_sinusoid_without_overshoot():
    sine = PathSpec("sinusoid", speed=0.5, amplitude=1.0, period=40.0)
    heading = np.arctan2(2 * np.pi / 40, 0.5)
    traj = _closed_loop(sine, [0.0, 0.4, heading, 0.0, 0.5], 80.0)
    err = np.array([np.hypot(*(s[:2] - p)) for s, p in traj])
    assert err[int(30 / 0.05):].max() < 0.02
    # Started 0.4 m to the left of the reference, the robot never ends up right of it.
    lat = np.array([s[1] - p[1] for s, p in traj])
    assert lat.min() > -0.01
