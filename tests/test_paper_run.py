"""The paper's run and the claims of section 8, other robot counts, a moving obstacle, the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from baselines.paper_run import (
    TRAJECTORY_KEYS,
    clock_heading_deviation,
    compute_metrics,
    heading_deviation,
    main,
)
from baselines.scripted import ScriptedPolicy, rollout
from carformation_env import world
from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.scenario import ObstacleSpec, PerturbationSpec, Scenario, paper_scenario


@pytest.fixture(scope="module")
def paper():
    sc = paper_scenario()
    log = rollout(sc)  # 1400 steps at dt = 0.05 s
    return sc, log, compute_metrics(log, sc)


def test_no_collision(paper):
    sc, log, m = paper
    assert m["min_center_distance_m"] > 0.1  # R_R
    assert m["body_overlap_steps"] == 0  # 0.3 x 0.2 m bodies never overlap
    assert m["min_obstacle_clearance_m"] > 0.2  # R_o


def test_formation_passes_arrowhead_double_line_convoy_and_back(paper):
    _, _, m = paper
    names = [nm for nm, _ in m["mode_sequence"]]
    assert names[0] == "arrowhead" and names[-1] == "arrowhead"
    i_dl = names.index("double_line")
    assert "convoy" in names[i_dl:]
    # The first obstacle is met around t = 16.8 s: the group tightens before it.
    t_convoy = dict((nm, t) for nm, t in reversed(m["mode_sequence"]))["convoy"]
    assert 10.0 < t_convoy < 16.8


def test_steering_limit_forward_driving_and_saturation(paper):
    _, log, m = paper
    assert m["max_abs_phi_deg"] <= 60.0 + 1e-9
    assert m["max_abs_phi_deg"] > 55.0  # the limit is reached, as in figure 7
    assert m["max_abs_theta_deg"] < 90.0
    assert log["saturated"].any()
    assert np.abs(log["applied"]).max() <= 1.0 + 1e-12


def test_formation_errors_settle_within_30s_of_the_last_switch(paper):
    _, log, m = paper
    assert m["settled_at_s"] is not None
    assert m["settled_at_s"] - m["last_switch_s"] <= 30.0
    assert log["formation_error"][-1, 1:].max() < 0.05
    assert np.abs(log["dist_error"][-1]).max() < 0.05
    assert m["all_claims_met"]


def _perturbed(n, **kw):
    return Scenario(n_robots=n, perturbation=PerturbationSpec(0.3, math.radians(10)), **kw)


@pytest.mark.parametrize("n", [3, 5, 9, 15])
def test_other_n_recover_from_a_perturbed_start(n):
    sc = _perturbed(n, duration=20.0)
    log = rollout(sc, seed=n)
    ferr = log["formation_error"][:, 1:].max(axis=1)
    assert ferr[0] > 0.1
    assert ferr[int(15.0 / sc.dt):].max() < 0.05  # recovered within 15 s
    assert not log["body_overlap"].any() and log["nearest_robot_distance"].min() > 0.1


@pytest.mark.parametrize("n", [3, 5, 9, 15])
def test_other_n_survive_a_forced_schedule(n):
    sched = ((5.0, "double_line"), (20.0, "convoy"), (40.0, "arrowhead"))
    sc = _perturbed(n, duration=55.0, schedule=sched)
    log = rollout(sc, seed=n)
    m = compute_metrics(log, sc)
    assert [nm for nm, _ in m["mode_sequence"]] == ["arrowhead", "double_line", "convoy",
                                                     "arrowhead"]
    assert m["min_center_distance_m"] > 0.1 and m["body_overlap_steps"] == 0
    assert m["max_abs_phi_deg"] <= 60.0 + 1e-9


def test_moving_obstacle_crossing_at_0_3_m_s_is_avoided():
    # r = 0.3 m, moving +y at 0.3 m/s, crossing the leader's path at x = 10 m at t = 18 s
    # (spec section 7; docs/paper-reproduction.md shows other crossing times, some fail).
    ob = ObstacleSpec((10.0, -0.3 * 18.0), 0.3, velocity=(0.0, 0.3))
    sc = Scenario(obstacles=(ob,), duration=40.0)
    log = rollout(sc)
    m = compute_metrics(log, sc)
    assert m["min_obstacle_clearance_m"] > 0.2
    assert m["min_center_distance_m"] > 0.1 and m["body_overlap_steps"] == 0
    assert log["switch_signal"].max() > 0.25  # the group did react to it
    # It crosses the path 1 m ahead of the leader's nominal position, r + half a body away:
    # undisturbed, the leader would have driven into it.
    y = log["obstacles"][:, 0, 1]
    k = np.argmin(np.abs(y))
    assert abs(0.5 * log["t"][k] - 10.0) <= 1.0 + 1e-9


def test_scripted_policy_matches_world_command():
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    pol = ScriptedPolicy()
    assert np.array_equal(pol(st, sc), world.scripted_command(st, sc)[0])
    assert np.all(pol.action(st, sc, "residual") == 0)
    a = pol.action(st, sc, "torque")
    assert a.shape == (7, 2) and np.abs(a).max() <= 1.0
    with pytest.raises(ValueError, match="mode"):
        pol.action(st, sc, "velocity")


def test_cli_writes_metrics_and_trajectory(tmp_path):
    assert main(["--out", str(tmp_path), "--duration", "2.0", "--no-figures"]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(m["claims"]) >= {"no_body_overlap", "drives_forward"}
    with np.load(tmp_path / "trajectory.npz") as z:
        assert set(TRAJECTORY_KEYS) <= set(z.files)
        T = z["t"].shape[0]
        assert T == 40 and z["robots"].shape == (T, 7, 5) and z["obstacles"].shape == (T, 3, 3)
        assert z["saturated"].dtype == bool and z["mode_names"].shape == (3,)
        assert z["dist_error"].shape == (T, 7) and z["wheelbase"].shape == ()


def _circle_log(offsets, turn=None, duration=60.0, dt=0.05):
    """A constructed log of robots rigidly turning with the shipped 5 m circle: robot i at
    ``offsets[i] = (ahead, left)`` [m] in the leader's path frame, heading along the tangent of
    its own circle about the centre (the heading of a rigid rotation); ``turn[i]`` [rad/s]
    adds a body rotation on top."""
    sc = Scenario(name="circle", n_robots=len(offsets), leader_path=PathSpec(
        "circle", center=(0.0, 5.0), radius=5.0, speed=0.4), obstacles=())
    t = np.arange(0.0, duration, dt)
    p, v, _ = (np.asarray(a) for a in path_eval(sc.leader_path, t))
    tau = v / np.linalg.norm(v, axis=-1, keepdims=True)
    left = np.stack((-tau[:, 1], tau[:, 0]), axis=-1)
    off = np.asarray(offsets, dtype=np.float64)
    xy = p[:, None] + off[None, :, :1] * tau[:, None] + off[None, :, 1:] * left[:, None]
    rad = xy - np.array([0.0, 5.0])
    theta = np.unwrap(np.arctan2(rad[..., 1], rad[..., 0]), axis=0) + math.pi / 2
    if turn is not None:
        theta = theta + np.asarray(turn)[None, :] * t[:, None]
    robots = np.zeros((len(t), len(offsets), 5))
    robots[..., :2], robots[..., 2] = xy, theta
    return sc, {"t": t, "robots": robots}


def test_heading_is_judged_at_each_robots_own_place_on_a_circle():
    # a rigid arrowhead turning with the 5 m circle moves every robot along its own circle's
    # tangent: 0 deg off the path's heading at its own place; against the path's heading at the
    # clock's time (the leader's place) it is off by its angle about the centre
    offsets = [(0.0, 0.0), (-1.2, 0.85), (-1.2, -0.85), (-3.6, 2.55), (-3.6, -2.55),
               (-4.8, 3.4), (-4.8, -3.4)]
    sc, log = _circle_log(offsets)
    dev = heading_deviation(log, sc)
    assert np.abs(dev).max() < 1e-6
    old = clock_heading_deviation(log, sc)
    geo = np.array([math.atan2(a, 5.0 - b) for a, b in offsets])  # closed form, rigid rotation
    assert np.allclose(old, geo[None, :], atol=1e-9)
    assert math.degrees(abs(geo[5])) > 65.0  # the rear inner wing robot


def test_a_robot_turned_round_on_a_circle_is_still_caught():
    # robot 1 drives along its circle turned round (180 deg off), robot 2 spins at 1 turn per
    # 10 s: both are judged off the path's heading as before; robot 0 is on the path
    sc, log = _circle_log([(0.0, 0.0), (-1.2, 0.85), (-2.4, -0.3)])
    log["robots"][:, 1, 2] += math.pi
    log["robots"][:, 2, 2] += 2 * math.pi / 10.0 * log["t"]
    dev = np.degrees(np.abs(heading_deviation(log, sc)))
    assert dev[:, 0].max() < 1e-4
    assert np.allclose(dev[:, 1], 180.0, atol=1e-4)
    assert dev[-1, 2] == pytest.approx(36.0 * log["t"][-1], abs=1e-3) and dev[-1, 2] > 2000


def test_heading_on_a_straight_path_is_the_clock_measure_bit_for_bit(paper):
    sc, log, m = paper
    assert np.array_equal(heading_deviation(log, sc), clock_heading_deviation(log, sc))
    assert m["max_heading_deviation_deg"] == pytest.approx(m["max_abs_theta_deg"], abs=1e-9)
