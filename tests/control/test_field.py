"""Potential field, eq (21) corrected (erratum 21)."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env import obstacles
from carformation_env.control.field import (
    field_acceleration,
    lookahead_shift,
    obstacle_signal,
    repulsion_profile,
)
from carformation_env.presets import FieldParams
from tests.tolerance import assert_close

FP = FieldParams()
M = 6.0


def circles(p, centres, velocities, radii):
    """The seam's surface of circles at the robots ``p`` (the field's obstacle input)."""
    r = np.asarray(radii, dtype=np.float64)
    return obstacles.surface(p, np.zeros(r.shape, dtype=np.intp),
                             np.stack((r, np.zeros(r.shape)), axis=-1), np.zeros(r.shape),
                             centres, velocities)


def no_obs(p):
    return circles(p, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))


def _pair(d, fp=FP):
    p = np.array([[0.0, 0.0], [d, 0.0]])
    return field_acceleration(p, np.zeros((2, 2)), no_obs(p), fp, M)


def test_robots_repel_each_other_symmetrically():
    r = _pair(0.5)
    assert r.acc[0, 0] < 0 < r.acc[1, 0]  # pushed apart (erratum 21: not attracted)
    assert r.acc[0] == pytest.approx(-r.acc[1])
    expect = FP.k_p * (1 / (0.5 - FP.R_R) - 1 / (FP.robot_cutoff - FP.R_R)) / M
    assert r.acc[1, 0] == pytest.approx(expect)


def test_zero_and_continuous_at_cutoff_and_bounded_near_equilibrium():
    c = FP.robot_cutoff
    assert np.all(_pair(c + 1e-9).acc == 0)
    assert np.abs(_pair(c - 1e-9).acc).max() < 1e-6
    bound = FP.k_p / FP.delta / M
    for d in (0.0001, 0.05, FP.R_R, FP.R_R + 0.01):
        a = np.abs(_pair(d).acc).max()
        assert np.isfinite(a) and a <= bound
    assert repulsion_profile(np.array([np.inf]), np.inf, 0.05)[0] == 0.0


def test_every_pair_counts_so_the_last_robot_avoids_too():
    p = np.array([[0.0, 0.0], [0.4, 0.0], [0.8, 0.0]])
    r = field_acceleration(p, np.zeros((3, 2)), no_obs(p), FP, M)
    assert r.acc[2, 0] > 0  # the last robot is pushed away by robot 1 (printed j > i misses it)


def test_damping_only_in_range_and_tapered():
    v = np.array([[0.0, 0.0], [1.0, 0.0]])
    p = np.array([[0.0, 0.0], [2.0, 0.0]])
    far = field_acceleration(p, v, no_obs(p), FP, M)
    assert np.all(far.acc == 0)
    damping_only = FieldParams(k_p=0.0)
    near = [field_acceleration(np.array([[0.0, 0.0], [d, 0.0]]), v, no_obs(p), damping_only,
                               M).acc[0, 0] for d in (0.3, 0.6, 0.85)]
    assert near[0] > near[1] > near[2] > 0  # drags robot 0 along, less with distance


def test_obstacle_repulsion_and_signal():
    p = np.array([[0.0, 0.0], [5.0, 5.0]])
    obs = (np.array([[1.0, 0.0]]), np.zeros((1, 2)), np.array([0.3]))
    r = field_acceleration(p, np.zeros((2, 2)), circles(p, *obs), FP, M)
    clear = 1.0 - 0.3
    g = 1 / (clear - FP.R_o) - 1 / (FP.obstacle_cutoff - FP.R_o)
    assert r.obstacle_acc[0] == pytest.approx([-FP.k_po * g / M, 0.0])
    assert np.all(r.obstacle_acc[1] == 0)
    assert r.switch_signal == pytest.approx(g)
    assert obstacle_signal(circles(p, *obs).clearance, FP) == r.switch_signal


def test_batch_equals_single():
    rng = np.random.default_rng(0)
    B, N, K = 6, 7, 3
    p = rng.uniform(-2, 2, (B, N, 2))
    v = rng.normal(size=(B, N, 2))
    op = rng.uniform(-2, 2, (B, K, 2))
    ov = rng.normal(size=(B, K, 2))
    orad = rng.uniform(0.2, 0.4, (B, K))
    r = field_acceleration(p, v, circles(p, op, ov, orad), FP, M)
    for b in range(B):
        s = field_acceleration(p[b], v[b], circles(p[b], op[b], ov[b], orad[b]), FP, M)
        for x, y in zip(r, s, strict=True):
            assert_close(x[b], y)  # batch and single calls: to 1e-9


def test_robot_on_an_obstacle_centre_and_coincident_robots_stay_finite():
    # D = 0 (a robot on an obstacle's centre) and R = 0 (two robots at one point) take the
    # guarded divisions: finite forces, no warning.
    p = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0]])
    v = np.array([[0.5, 0.0], [0.0, 0.5], [0.0, 0.0]])
    with np.errstate(all="raise"):
        r = field_acceleration(p, v, circles(p, np.array([[2.0, 0.0]]), np.array([[0.1, 0.0]]),
                                             np.array([0.3])), FP, M)
    for x in r:
        assert np.isfinite(x).all()
    assert r.obstacle_force[2] == pytest.approx(1.0 / FP.delta - 1.0 / (FP.obstacle_cutoff
                                                                          - FP.R_o))


def _head_on(obstacle_velocity, robot_velocity=(0.5, 0.0), centre=(1.5, 0.0)):
    p = np.array([[0.0, 0.0]])
    v = np.array([robot_velocity])
    surf = circles(p, np.array([centre]), np.array([obstacle_velocity]), np.array([0.3]))
    return p, v, surf


def test_lookahead_shift_is_the_relative_motion_to_closest_approach():
    # FieldParams.obstacle_lookahead (deviation 38). Head-on, closing at 0.7 m/s from 1.2 m
    # of clearance: the boundary point meets the robot after 1.2 / 0.7 s; shift w tau
    p, v, surf = _head_on((-0.2, 0.0))
    assert lookahead_shift(surf, v, 10.0)[0, 0] == pytest.approx([-1.2, 0.0])
    assert lookahead_shift(surf, v, 1.0)[0, 0] == pytest.approx([-0.7, 0.0])  # the horizon
    # a static obstacle and one moving away (faster than the robot) are not moved
    assert np.all(lookahead_shift(_head_on((0.0, 0.0))[2], v, 4.0) == 0)
    assert np.all(lookahead_shift(_head_on((0.8, 0.0))[2], v, 4.0) == 0)
    # crossing from the right, 1 m ahead and 1 m to the side, robot at rest: the obstacle's
    # nearest boundary point is closest to the robot when it reaches the robot's side line
    p, v, surf = _head_on((0.0, 0.4), robot_velocity=(0.0, 0.0), centre=(1.0, -1.0))
    c = np.hypot(1.0, 1.0) - 0.3
    tau = c * (np.sqrt(0.5) * 0.4) / 0.16  # c (n . w) / |w|^2, n = (-1, 1)/sqrt(2)
    assert lookahead_shift(surf, v, 10.0)[0, 0] == pytest.approx([0.0, 0.4 * tau])


def test_lookahead_evaluates_the_spring_and_the_signal_on_the_predicted_geometry():
    fp = FieldParams(obstacle_lookahead=1.0)
    p, v, surf = _head_on((-0.2, 0.0))
    ahead = obstacles.surface(p, np.zeros(1, dtype=np.intp), np.array([[0.3, 0.0]]),
                              np.zeros(1), np.array([[1.5, 0.0]]), np.array([[-0.2, 0.0]]),
                              lookahead_shift(surf, v, fp.obstacle_lookahead))
    assert ahead.clearance[0, 0] == pytest.approx(0.5)  # 1.2 m now, 0.5 m in 1 s
    now = field_acceleration(p, v, surf, fp, M)
    met = field_acceleration(p, v, surf, fp, M, ahead=ahead)
    g = 1 / (0.5 - fp.R_o) - 1 / (fp.obstacle_cutoff - fp.R_o)
    damping = fp.k_do * (1 - (1.2 - fp.R_o) / (fp.obstacle_cutoff - fp.R_o)) * np.array(
        [-0.7, 0.0])  # on the current clearance
    assert met.obstacle_acc[0] == pytest.approx((-fp.k_po * g * np.array([1.0, 0.0])
                                                 + damping) / M)
    assert met.switch_signal == pytest.approx(g)
    assert obstacle_signal(ahead.clearance, fp) == met.switch_signal
    assert -met.obstacle_acc[0, 0] > 3 * -now.obstacle_acc[0, 0]  # met earlier, harder
