"""Observation builder: frames, nearest-neighbour selection, padding and masks."""

from __future__ import annotations

import numpy as np

from carformation_env.envs.observations import make_layout, observe
from tests.control.test_field import circles


def _obs(robots, obstacles, obst_vel=None, k=2, mode=0):
    """``obstacles (K, 3)``: circles [x, y, radius], seen through the geometry seam."""
    n = robots.shape[0]
    layout = make_layout(k, k, 3, False)
    pred = np.arange(n) - 1
    slot = robots[:, :2] + np.array([1.0, 0.0])
    vel = np.zeros((len(obstacles), 2)) if obst_vel is None else obst_vel
    surf = circles(robots[:, :2], obstacles[:, :2], vel, obstacles[:, 2])
    obs, clipped = observe(
        layout, robots, np.zeros((n, 2)), pred, slot, np.zeros((n, 2)), surf, mode,
        body_radius=0.18, wheelbase=0.3, obstacle_range=3.0, robot_range=2.0)
    return layout, obs, clipped


def test_body_frame_rotation_and_slot():
    # robot 1 faces +y (theta = 90 deg); its predecessor is 1 m to its right (-x in world... )
    robots = np.array([[1.0, 0.0, 0.0, 0.0, 0.5], [0.0, 0.0, np.pi / 2, 0.0, 0.5]])
    layout, obs, _ = _obs(robots, np.zeros((0, 3)))
    sl = layout.slices()
    # predecessor at world (+1, 0) is at body (0, -1) for a robot facing +y
    np.testing.assert_allclose(obs[1, sl["pred_position"]], [0.0, -1.0], atol=1e-6)
    # slot at world offset (+1, 0): body (0, -1)
    np.testing.assert_allclose(obs[1, sl["slot_position"]], [0.0, -1.0], atol=1e-6)
    # leader has no predecessor
    assert np.all(obs[0, sl["pred_position"]] == 0)
    np.testing.assert_allclose(obs[1, sl["pred_heading"]], [0.0, -1.0], atol=1e-6)


def test_nearest_obstacles_sorted_masked_and_padded():
    robots = np.array([[0.0, 0.0, 0.0, 0.0, 0.5]])
    obstacles = np.array([[2.0, 0.0, 0.3], [1.0, 0.0, 0.2], [50.0, 0.0, 0.2]])
    layout, obs, _ = _obs(robots, obstacles, k=3)
    rows = obs[0, layout.slices()["obstacles"]].reshape(3, 6)
    # (rows hold the nearest boundary point and the clearance since the geometry seam; before,
    # the centre and the radius: the centre minus the radius is the boundary point here)
    np.testing.assert_allclose(rows[0, :2], [1.0 - 0.2, 0.0])  # nearest first
    np.testing.assert_allclose(rows[1, :2], [2.0 - 0.3, 0.0])
    assert rows[0, 5] == 1 and rows[1, 5] == 1
    assert np.all(rows[2] == 0)  # out of range: padded, mask 0
    assert np.isclose(rows[0, 4], 1.0 - 0.2) and np.isclose(rows[1, 4], 2.0 - 0.3)


def test_values_are_clipped_into_the_box_and_counted():
    robots = np.array([[0.0, 0.0, 0.0, 0.0, 9.0], [100.0, 0.0, 0.0, 0.0, 0.0]])
    layout, obs, clipped = _obs(robots, np.zeros((0, 3)))
    assert clipped > 0
    assert np.all(obs >= layout.low) and np.all(obs <= layout.high)


def test_nan_never_reaches_an_observation():
    robots = np.array([[0.0, 0.0, 0.0, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0, 0.5]])
    layout = make_layout(2, 2, 3, True)
    obs, clipped = observe(
        layout, robots, np.zeros((2, 2)), np.array([-1, 0]), np.full((2, 2), np.nan),
        np.zeros((2, 2)), circles(robots[:, :2], np.zeros((0, 2)), np.zeros((0, 2)),
                                  np.zeros(0)), 0, body_radius=0.18,
        wheelbase=0.3, obstacle_range=3.0, robot_range=2.0,
        base_command_norm=np.array([[np.inf, 0.0], [0.0, -np.inf]]))
    assert np.isfinite(obs).all() and clipped > 0


def test_mode_one_hot():
    robots = np.zeros((2, 5))
    robots[1, 0] = -1.0
    layout, obs, _ = _obs(robots, np.zeros((0, 3)), mode=2)
    np.testing.assert_array_equal(obs[:, layout.slices()["mode"]], [[0, 0, 1], [0, 0, 1]])


def test_actuator_state_acceleration_plant_and_history_entries():
    import math

    import carformation_env

    env = carformation_env.parallel_env(observe_plant=True, history_length=2,
                                        actuator={"lag_time_constant": 0.2},
                                        perturbation={"position": 0.2})
    sl = env.env_spec.layout.slices()
    entries = env.env_spec.layout.entries
    assert [n for n, _ in entries][-4:] == ["lag_input", "acceleration", "plant", "history"]
    assert sl["history"].stop - sl["history"].start == 8
    obs, _ = env.reset(seed=1)
    lim = np.asarray(env.scenario.actuator.limits)
    past = []
    rng = np.random.default_rng(0)
    for _ in range(5):
        W = env.world_state
        past.insert(0, np.concatenate((W.lag.previous_input / lim, W.applied / lim), axis=1))
        obs, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        W, ctl = env.world_state, env.control_info
        for a, o in obs.items():
            i = env.agent_name_mapping[a]
            np.testing.assert_array_equal(o[sl["lag_input"]],
                                          (W.lag.previous_input[i] / lim).astype(np.float32))
            np.testing.assert_array_equal(o[sl["last_command"]],
                                          (W.applied[i] / lim).astype(np.float32))
            th = W.robots[i, 2]
            ax, ay = ctl.acceleration[i]
            body = [math.cos(th) * ax + math.sin(th) * ay, -math.sin(th) * ax + math.cos(th) * ay]
            np.testing.assert_allclose(o[sl["acceleration"]], np.clip(body, -5, 5), rtol=1e-6,
                                       atol=1e-7)
            assert o[sl["plant"]][0] == np.float32(math.exp(-0.05 / 0.2))
            hist = o[sl["history"]].reshape(2, 4)
            for h in range(2):  # the steps before the last one, newest first; zeros before
                want = past[h][i] if h < len(past) else np.zeros(4)
                np.testing.assert_array_equal(hist[h], want.astype(np.float32))
