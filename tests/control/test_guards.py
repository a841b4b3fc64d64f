"""The robustness terms of issue 15: heading guard, steady path-rate feed-forward, swirl, the
leader reference that waits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carformation_env.control.guards import (
    heading_guard,
    leader_reference_time,
    nearest_path_time,
    obstacle_swirl,
    path_heading_rate,
    path_rate_terms,
    steady_path_rate,
    wrap_angle,
)
from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.presets import ControllerParams, FieldParams


def _guard(dev_deg, V=(0.0, 1.0), th=0.0, start=30.0, width=40.0, u=None, rate=0.0):
    return heading_guard(np.array(V), math.cos(th), math.sin(th), math.radians(dev_deg), start,
                         width, u, rate)


def test_heading_guard_fades_only_the_outward_turn():
    # heading +x, V pushes left (+y): turns towards +deviation
    assert np.allclose(_guard(10.0), [0.0, 1.0])  # below start: unchanged
    assert np.allclose(_guard(50.0), [0.0, 0.5])  # half way through the 40 deg fade
    assert np.allclose(_guard(75.0), [0.0, 0.0])  # past start + width: no outward turn
    assert np.allclose(_guard(-75.0), [0.0, 1.0])  # the same V turns back: kept
    # the tangential part (braking/driving) is never touched
    assert np.allclose(_guard(75.0, V=(-0.3, 1.0)), [-0.3, 0.0])
    # a rotated frame: heading 90 deg, V to its left is -x
    assert np.allclose(_guard(75.0, V=(-1.0, 0.2), th=math.pi / 2), [0.0, 0.2], atol=1e-12)
    assert np.array_equal(_guard(75.0, start=math.inf), [0.0, 1.0])  # off


def test_forward_guard_floors_the_backward_push_of_a_robot_turned_away():
    # heading +x, V brakes at 1 m/s^2 (and pushes left); wheel speed u = 0.5 m/s, rate 1 1/s:
    # floor -rate u = -0.5 m/s^2
    back = (-1.0, 0.4)
    assert np.allclose(_guard(10.0, back, u=0.5, rate=1.0), [-1.0, 0.4])  # below start
    assert np.allclose(_guard(75.0, back, u=0.5, rate=1.0), [-0.5, 0.0])  # full fade
    assert np.allclose(_guard(-75.0, back, u=0.5, rate=1.0), [-0.5, 0.4])  # V_n turns back
    assert np.allclose(_guard(50.0, back, u=0.5, rate=1.0), [-0.75, 0.2])  # half: -1 + (0.5)/2
    # a reversing robot turned away is driven forward: floor -rate u = +0.2
    assert np.allclose(_guard(75.0, back, u=-0.2, rate=1.0), [0.2, 0.0])
    # driving (V_t above the floor) is never touched; rate 0 is off
    assert np.allclose(_guard(75.0, (0.3, 0.0), u=0.5, rate=1.0), [0.3, 0.0])
    assert np.allclose(_guard(75.0, back, u=0.5, rate=0.0), [-1.0, 0.0])
    # a rotated frame: heading 90 deg, braking is -y
    assert np.allclose(_guard(75.0, (0.0, -1.0), th=math.pi / 2, u=0.5, rate=1.0),
                       [0.0, -0.5], atol=1e-12)
    # batched: one row per robot, u per robot
    out = heading_guard(np.array([back, back]), 1.0, 0.0, np.radians([75.0, 10.0]), 30.0, 40.0,
                        np.array([0.5, 0.5]), 1.0)
    assert np.allclose(out, [[-0.5, 0.0], [-1.0, 0.4]])
    # continuous in the deviation: the floor enters with the fade
    devs = np.linspace(0.0, 90.0, 9001)
    vt = np.array([_guard(d, back, u=0.5, rate=1.0)[0] for d in devs])
    assert np.abs(np.diff(vt)).max() <= 0.5 * (devs[1] - devs[0]) / 40.0 + 1e-12


def test_heading_guard_is_continuous_in_the_deviation():
    devs = np.linspace(-179.0, 179.0, 20001)
    out = np.array([_guard(d, V=(0.2, -0.7)) for d in devs])
    # Lipschitz in the deviation: |dV| <= |V| * d(dev)/width everywhere (no jump at start,
    # start + width, or dev = 0 where the outward side changes)
    step = np.abs(np.diff(out, axis=0)).max()
    assert step <= np.hypot(0.2, 0.7) * (devs[1] - devs[0]) / 40.0 + 1e-12


def test_heading_guard_parameters_are_checked():
    with pytest.raises(ValueError, match="heading_guard"):
        ControllerParams(heading_guard=170.0, heading_guard_width=20.0)
    with pytest.raises(ValueError, match="heading_guard_width"):
        ControllerParams(heading_guard_width=0.0)
    with pytest.raises(ValueError, match="path_rate_feedforward"):
        ControllerParams(path_rate_feedforward=-1.0)
    with pytest.raises(ValueError, match="forward_guard"):
        ControllerParams(heading_guard=30.0, forward_guard=-1.0)
    with pytest.raises(ValueError, match="forward_guard needs a finite heading_guard"):
        ControllerParams(forward_guard=1.0)  # the guard is off: nothing to fade with


@pytest.mark.parametrize("name", ["obstacle_swirl", "obstacle_lookahead"])
def test_field_robustness_parameters_are_checked(name):
    with pytest.raises(ValueError, match=name):
        FieldParams(**{name: -1.0})


def test_swirl_turns_a_head_on_push_sideways_only_when_the_obstacle_is_ahead():
    c, s = 1.0, 0.0  # heading +x
    # obstacle dead ahead: the field pushes straight back; the swirl pushes left, |a| * gain
    assert np.allclose(obstacle_swirl(np.array([-2.0, 0.0]), c, s, 0.5), [0.0, 1.0])
    # obstacle ahead and to the left: the field pushes back and right; the swirl goes right
    assert np.allclose(obstacle_swirl(np.array([-2.0, -1.0]), c, s, 1.0), [0.0, -2.0])
    # beside or behind: no braking part, no swirl
    assert np.allclose(obstacle_swirl(np.array([0.0, 3.0]), c, s, 1.0), 0.0)
    assert np.allclose(obstacle_swirl(np.array([1.0, 0.5]), c, s, 1.0), 0.0)
    # mirror symmetric away from the line of travel
    a = np.array([[-1.0, 0.4], [-1.0, -0.4]])
    sw = obstacle_swirl(a, c, s, 1.0)
    assert np.allclose(sw[0], -sw[1] * [1, 1]) and sw[0, 1] > 0


def test_path_rate_terms_are_the_rigid_rotation():
    r = np.array([[0.0, 0.0], [-1.6, 0.5]])
    dv, da = path_rate_terms(r, 0.1, 1.0)
    assert np.allclose(dv[1], 0.1 * np.array([-0.5, -1.6]))  # omega x r
    assert np.allclose(da[1], -0.01 * r[1])  # centripetal
    dv0, da0 = path_rate_terms(r, 0.1, 0.0)
    assert np.allclose(dv0, 0.0) and np.allclose(da0, 0.0)


def test_steady_path_rate_is_the_arc_rate_and_zero_on_a_wavering_path():
    arc = PathSpec("circle", center=(0.0, 12.0), radius=12.0, speed=0.5,
                   start_angle=-math.pi / 2)
    assert steady_path_rate(arc, 30.0, 15.0) == pytest.approx(0.5 / 12.0)
    psi, w = path_heading_rate(*path_eval(arc, 0.0)[1:])
    assert psi == pytest.approx(0.0) and w == pytest.approx(0.5 / 12.0)
    line = PathSpec("line", speed=0.5)
    assert steady_path_rate(line, 10.0, 15.0) == 0.0
    sine = PathSpec("sinusoid", speed=0.5, amplitude=1.0, period=20.0)
    t = np.linspace(20.0, 60.0, 801)
    raw = path_heading_rate(*path_eval(sine, t)[1:])[1]
    steady = steady_path_rate(sine, t, 15.0)
    assert np.abs(raw).max() > 0.1 and np.abs(steady).max() == 0.0
    # with no window the rate itself
    assert np.allclose(steady_path_rate(sine, t, 0.0), raw)


def test_wrap_angle():
    assert np.allclose(wrap_angle([0.0, 3 * math.pi / 2, -3 * math.pi / 2, 7.0]),
                       [0.0, -math.pi / 2, math.pi / 2, 7.0 - 2 * math.pi])


def test_leader_reference_waits_for_a_leader_held_behind_its_point():
    circle = PathSpec("circle", center=(0.0, 5.0), radius=5.0, speed=0.4)
    p10 = np.asarray(path_eval(circle, 10.0)[0])
    outward = (p10 - np.array([0.0, 5.0])) / 5.0
    # held up at the path point of t = 10 (or 0.3 m outside it) while the clock is at 30:
    # the reference is 5 s of path ahead of the leader, not 20
    assert float(leader_reference_time(circle, 30.0, p10, 5.0, 30.0)) == pytest.approx(15.0,
                                                                                        abs=1e-9)
    assert float(leader_reference_time(circle, 30.0, p10 + 0.3 * outward, 5.0, 30.0)) == \
        pytest.approx(15.0, abs=1e-9)
    # a leader on (or near) its point: the clock, the paper's reference
    p30 = np.asarray(path_eval(circle, 30.0)[0])
    assert float(leader_reference_time(circle, 30.0, p30, 5.0, 30.0)) == 30.0
    assert float(leader_reference_time(circle, 30.0, p10, math.inf, 30.0)) == 30.0  # off
    # batch axes; the search reaches back only over the window
    line = PathSpec("line", speed=0.5)
    got = leader_reference_time(line, np.array([10.0, 10.0, 40.0]),
                                np.array([[2.0, 0.1], [4.9, 0.0], [0.0, 0.0]]), 2.0, 30.0)
    assert np.allclose(got, [6.0, 10.0, 12.0], atol=1e-9)


def test_nearest_path_time_searches_only_the_window_behind_t():
    circle = PathSpec("circle", center=(0.0, 5.0), radius=5.0, speed=0.4)
    c = np.array([0.0, 5.0])
    p10 = np.asarray(path_eval(circle, 10.0)[0])
    inside = c + 0.2 * (p10 - c)  # 1 m from the centre, on p(10)'s radius
    got = nearest_path_time(circle, np.array([30.0, 30.0, 12.0]),
                            np.stack((p10, inside, inside)), 30.0)
    assert np.allclose(got, [10.0, 10.0, 10.0], atol=1e-9)
    # p(10) outside the window [15, 30]: the window's end nearest it, not the other branch
    assert float(nearest_path_time(circle, 30.0, p10, 15.0)) == pytest.approx(15.0, abs=1e-9)


def test_leader_wait_parameters_are_checked():
    for bad in (-1.0, math.nan):
        with pytest.raises(ValueError, match="leader_wait"):
            ControllerParams(leader_wait=bad)
    with pytest.raises(TypeError, match="leader_wait"):
        ControllerParams(leader_wait="5")
    with pytest.raises(ValueError, match="leader_wait_window"):
        ControllerParams(leader_wait_window=0.0)
    assert ControllerParams(leader_wait=0.0).leader_wait == 0.0
    assert ControllerParams().leader_wait == math.inf  # off unless a preset sets it
