"""Generality: the environments outside the shipped configurations, through the public API only.

Robot counts from 2 to 150 (across the dense/sparse neighbour limit of 64), every registered
formation with switching on and off and odd/even follower counts, obstacle layouts (none, one,
many, overlapping, on a robot's start, moving slow/fast/along a path, random), every action mode
with leader_is_agent, residual_base, sensor noise, actuator lag and perturbations, the Farama
checkers, the Gymnasium vector entry point, and clear errors for bad input. Episodes are short
(40-200 steps) so the whole file runs in well under a minute on two cores.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import carformation_env
from carformation_env.control.formations import formation_names
from tests.tolerance import RUN_ATOL, RUN_RTOL, assert_close

ENV_IDS = [k for k in gym.registry if "arformation" in k or "CarFormation" in k]
FORMATIONS = formation_names()
INFO_KEYS = {"formation_error", "nearest_robot_distance", "nearest_obstacle_clearance",
             "collision", "body_overlap", "too_close", "obstacle_collision", "base_command",
             "applied_command", "saturated", "lagged", "steering_limited", "action_clipped",
             "obs_clipped", "formation_mode", "time"}
PERTURB = {"position": 0.3, "heading": 0.1745}


def _zero(env):
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


def _rollout(env, steps, seed=0, policy="zero", action_seed=123):
    """Run ``steps`` steps (or until the episode ends); check every step's observations,
    rewards and infos; return per-step formation errors (steps, agents), the robots' states and
    the concatenated observations (for determinism checks)."""
    obs, infos = env.reset(seed=seed)
    for a, o in obs.items():
        assert env.observation_space(a).contains(o), a
    rng = np.random.default_rng(action_seed)
    errors, states, flat = [], [], [np.concatenate([obs[a] for a in env.agents])]
    for _ in range(steps):
        if not env.agents:
            break
        if policy == "zero":
            act = _zero(env)
        else:
            act = {a: rng.uniform(-1.2, 1.2, 2) for a in env.agents}
        obs, rew, term, trunc, info = env.step(act)
        for a, o in obs.items():
            assert o.dtype == np.float32
            assert not np.isnan(o).any(), a
            assert env.observation_space(a).contains(o), (a, o)
        assert all(np.isfinite(r) for r in rew.values()), rew
        assert set(rew) == set(obs) == set(term) == set(trunc) == set(info)
        for i in info.values():
            assert INFO_KEYS <= set(i)
            assert np.isfinite(i["formation_error"])
            assert np.all(np.isfinite(i["applied_command"]))
        errors.append([info[a]["formation_error"] for a in info])
        states.append(env.world_state.robots.copy())
        flat.append(np.concatenate([obs[a] for a in obs]) if obs else np.zeros(0, np.float32))
    assert np.isfinite(np.asarray(states)).all()
    return np.asarray(errors, dtype=float), np.asarray(states), np.concatenate(flat)


def _rms(e):
    return float(np.sqrt(np.mean(np.square(e))))


# --------------------------------------------------------------------------- robot counts
@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 8, 9, 12, 20, 65, 150])
def test_robot_counts_zero_residual_obstacle_free(n):
    env = carformation_env.parallel_env(n_robots=n, obstacles=[])
    assert env.possible_agents == [f"robot_{i}" for i in range(1, n)]
    e, states, _ = _rollout(env, 40)
    assert states.shape == (40, n, 5)
    # Started in the formation's slots, the scripted controller holds them.
    assert e.max() < 0.05, e.max()
    assert env.state_space.contains(env.state())


@pytest.mark.parametrize("n", [2, 3, 20, 66])
def test_robot_counts_leader_is_agent(n):
    env = carformation_env.parallel_env(n_robots=n, obstacles=[], leader_is_agent=True,
                                        max_episode_steps=40)
    assert env.possible_agents[0] == "robot_0" and len(env.possible_agents) == n
    e, _, _ = _rollout(env, 60)
    assert e.shape == (40, n)  # truncated at max_episode_steps
    assert not env.agents
    assert e.max() < 0.05


@pytest.mark.parametrize("leader_is_agent", [False, True])
def test_one_robot_is_a_clear_error(leader_is_agent):
    with pytest.raises(ValueError, match="n_robots"):
        carformation_env.parallel_env(n_robots=1, leader_is_agent=leader_is_agent)


@pytest.mark.parametrize("n", [20, 64, 65, 66, 150])
def test_robot_neighbour_masks_match_world_dense_and_sparse(n):
    """Across the dense/sparse limit, the observed robots are the K nearest within range."""
    k = 4
    env = carformation_env.parallel_env(n_robots=n, obstacles=[], n_robots_observed=k,
                                        robot_sensing_range=2.0, perturbation=PERTURB)
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        obs, *_ = env.step(_zero(env))
    pos = env.world_state.robots[:, :2]
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    lo = env.env_spec.layout.slices()["robots"].start
    for a in env.agents:
        i = env.agent_name_mapping[a]
        expect = min(k, int(np.sum(d[i] <= 2.0)))
        rows = obs[a][lo:lo + 6 * k].reshape(k, 6)
        assert int(rows[:, 5].sum()) == expect, (a, rows)
        seen = np.sort(np.hypot(rows[:expect, 0], rows[:expect, 1]))
        np.testing.assert_allclose(seen, np.sort(d[i])[:expect], atol=1e-4)


# --------------------------------------------------------------------------- formations
@pytest.mark.parametrize("formation", FORMATIONS)
@pytest.mark.parametrize("n", [4, 5, 6, 9])  # 3, 4, 5, 8 followers: odd and even
def test_fixed_formation_recovers_from_perturbation(formation, n):
    env = carformation_env.parallel_env(n_robots=n, obstacles=[], formations=[formation],
                                        initial_formation=formation, perturbation=PERTURB)
    e, _, _ = _rollout(env, 150)
    assert _rms(e) < 0.4, _rms(e)
    assert e.max() < 1.2
    assert e[-1].max() < 0.5 * e[0].max() + 0.02
    assert e[-1].max() < 0.25
    assert env.world_state.mode == 0  # switching off: one formation


@pytest.mark.parametrize("n", [4, 7])
def test_switching_loosens_to_arrowhead_without_obstacles(n):
    env = carformation_env.parallel_env(n_robots=n, obstacles=[], initial_formation="convoy")
    env.reset(seed=0)

    def check(obs, rew, info):
        assert all(np.isfinite(i["formation_error"]) for i in info.values())

    seen, info = _mode_sequence(env, 160, check)
    assert seen == ["convoy", "double_line", "arrowhead"]
    assert max(i["formation_error"] for i in info.values()) < 0.4


def _mode_sequence(env, steps, check):
    """Step with zero actions; the formation modes in the order they appeared (consecutive
    repeats dropped) and the last infos; ``check(obs, rew, info)`` runs at every step."""
    seen, info = [], {}
    for _ in range(steps):
        obs, rew, _, _, info = env.step(_zero(env))
        m = info["robot_1"]["formation_mode"]
        if not seen or seen[-1] != m:
            seen.append(m)
        check(obs, rew, info)
    return seen, info


_NEAR = [{"position": [4.0, 0.1], "radius": 0.3}, {"position": [6.0, 2.3], "radius": 0.4},
         {"position": [6.0, -2.3], "radius": 0.4}]  # the paper's layout, 4.4 m closer


@pytest.mark.parametrize("formations, n", [(("arrowhead", "double_line", "convoy"), 7),
                                           (("arrowhead", "double_line", "convoy"), 4),
                                           (("arrowhead", "convoy"), 5),
                                           (("double_line", "convoy"), 6),
                                           (("convoy", "arrowhead"), 7)])
def test_switching_on_tightens_at_obstacles(formations, n):
    env = carformation_env.parallel_env(n_robots=n, formations=list(formations),
                                        initial_formation=formations[0], obstacles=_NEAR)
    env.reset(seed=0)

    def check(obs, rew, info):
        assert all(env.observation_space(a).contains(o) for a, o in obs.items())
        assert all(np.isfinite(r) for r in rew.values())
        assert not any(i["collision"] for i in info.values())
        assert max(i["formation_error"] for i in info.values()) < 0.5
        # the one-hot mode block of the observation names the info's mode
        mode_block = obs["robot_1"][env.env_spec.layout.slices()["mode"]]
        assert formations[int(np.argmax(mode_block))] == info["robot_1"]["formation_mode"]

    seen, _ = _mode_sequence(env, 160, check)
    # tightened level by level up to the tightest formation
    assert seen == list(formations)


def test_scheduled_switches_follow_the_schedule():
    sched = [[1.0, "double_line"], [2.0, "convoy"], [3.0, "arrowhead"]]
    env = carformation_env.parallel_env(n_robots=6, obstacles=[], schedule=sched)
    env.reset(seed=0)
    got = {}
    for _ in range(70):
        _, _, _, _, info = env.step(_zero(env))
        got[round(info["robot_1"]["time"], 2)] = info["robot_1"]["formation_mode"]
    assert got[0.95] == "arrowhead" and got[1.0] == "double_line"
    assert got[2.0] == "convoy" and got[3.0] == "arrowhead" and got[3.5] == "arrowhead"


def test_unknown_formation_is_a_clear_error():
    with pytest.raises(ValueError, match="wedge.*arrowhead"):
        carformation_env.parallel_env(formations=["arrowhead", "wedge"])
    with pytest.raises(ValueError, match="initial_formation"):
        carformation_env.parallel_env(initial_formation="wedge")


# --------------------------------------------------------------------------- obstacles
_RNG = np.random.default_rng(0)
_MANY = [{"position": [float(x), float(y)], "radius": 0.3}
         for x, y in zip(_RNG.uniform(5, 40, 35), _RNG.uniform(-6, 6, 35), strict=True)]
# robot_1's start in the 7-robot arrowhead: 1.6 m at 135 deg from the leader at the origin; an
# obstacle 0.45 m to its left (r = 0.3 m) is in collision (clearance 0.15 m < R_o = 0.2 m) without
# overlapping its body (0.35 m from the body's side); one on a start is an error (test_errors)
_R1 = [-1.6 / np.sqrt(2), 1.6 / np.sqrt(2)]
_BESIDE_R1 = [_R1[0], _R1[1] + 0.45]
OBSTACLES = {
    "none": dict(obstacles=[]),
    "one": dict(obstacles=[{"position": [3.0, 0.1], "radius": 0.3}]),
    "many35": dict(obstacles=_MANY),
    "overlapping": dict(obstacles=[{"position": [3.0, 0.1], "radius": 0.5},
                                   {"position": [3.2, 0.2], "radius": 0.5},
                                   {"position": [3.0, 0.1], "radius": 0.3}]),
    "beside_robot_1_start": dict(obstacles=[{"position": _BESIDE_R1, "radius": 0.3}]),
    "beside_leader_start": dict(obstacles=[{"position": [0.0, -0.45], "radius": 0.3}]),
    "beside_everyone": dict(obstacles=[{"position": [0.0, -14.0], "radius": 10.0}]),
    "moving_slow": dict(obstacles=[{"position": [4.0, -2.0], "radius": 0.3,
                                    "velocity": [0.0, 0.2]}]),
    "moving_fast": dict(obstacles=[{"position": [3.0, -12.0], "radius": 0.3,
                                    "velocity": [0.0, 4.0]}]),
    "head_on": dict(obstacles=[{"position": [8.0, 0.0], "radius": 0.3,
                                "velocity": [-1.5, 0.0]}]),
    "on_a_path": dict(obstacles=[{"radius": 0.3, "path": {"kind": "circle", "center": [3.0, 0.0],
                                                          "radius": 2.0, "speed": 1.0}}]),
    "random_0": dict(obstacles=[], random_obstacles={"count": 0}),
    "random_5": dict(random_obstacles={"count": 5}),
    "random_40": dict(obstacles=[], random_obstacles={"count": 40, "region": [2, 30, -8, 8]}),
    "random_moving": dict(random_obstacles={"count": 10, "speed_range": [0.2, 1.5],
                                            "region": [2, 20, -5, 5]}),
    "random_tiny_region": dict(random_obstacles={"count": 3, "region": [3, 3.5, -0.2, 0.2],
                                                 "min_start_clearance": 0.0}),
}


def _n_obstacles(kw):
    n = len(kw.get("obstacles", [None, None, None]))  # default: the paper's three
    return n + (kw["random_obstacles"]["count"] if "random_obstacles" in kw else 0)


@pytest.mark.parametrize("layout, n", [(name, (4, 7)[k % 2]) for k, name in
                                       enumerate(OBSTACLES)])
def test_obstacle_layouts(layout, n):
    kw = OBSTACLES[layout]
    env = carformation_env.parallel_env(n_robots=n, max_episode_steps=100, **kw)
    k = _n_obstacles(kw)
    # state: 7 per robot, 8 per obstacle (5 before the obstacle kinds: the geometry's kind,
    # second shape parameter and angle were added), the mode one-hot and the time
    assert env.state_space.shape == (7 * n + 8 * k + 3 + 1,)
    e, states, _ = _rollout(env, 100, seed=1)
    assert env.world_state.obstacle_positions.shape == (k, 2)
    assert np.isfinite(env.world_state.obstacle_positions).all()
    assert env.state_space.contains(env.state())
    assert not env.agents and len(e) == 100
    if k == 0:
        env.reset(seed=1)
        _, _, _, _, info = env.step(_zero(env))
        assert all(i["nearest_obstacle_clearance"] == np.inf for i in info.values())


def test_obstacle_on_a_robot_start_is_reported_at_once():
    kw = OBSTACLES["beside_robot_1_start"]
    env = carformation_env.parallel_env(n_robots=7, **kw)
    env.reset(seed=0)
    _, rew, _, _, info = env.step(_zero(env))
    assert info["robot_1"]["obstacle_collision"] and info["robot_1"]["collision"]
    assert info["robot_1"]["nearest_obstacle_clearance"] < 0.2  # R_o
    assert not info["robot_2"]["obstacle_collision"]
    w = carformation_env.RewardWeights()
    assert rew["robot_1"] <= -w.collision  # the collision penalty
    assert info["robot_1"]["reward_collision"] == -w.collision


def test_terminate_on_collision_removes_only_the_colliding_agent():
    env = carformation_env.parallel_env(n_robots=7, terminate_on_collision=True,
                                        **OBSTACLES["beside_robot_1_start"])
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(_zero(env))
    assert term["robot_1"] and not any(v for a, v in term.items() if a != "robot_1")
    assert not any(trunc.values())
    assert "robot_1" not in env.agents and len(env.agents) == 5
    live = list(env.agents)
    obs, _, _, _, info = env.step(_zero(env))
    assert set(obs) == set(info) == set(live) and "robot_1" not in obs


def test_random_obstacles_that_cannot_be_placed_is_a_clear_error():
    env = carformation_env.parallel_env(random_obstacles={"count": 3, "region": [-1, 1, -1, 1],
                                                          "min_start_clearance": 5.0})
    with pytest.raises(ValueError, match="min_start_clearance"):
        env.reset(seed=0)


@pytest.mark.parametrize("count", [1, 6, 30])
def test_random_obstacles_are_seeded(count):
    kw = dict(obstacles=[], random_obstacles={"count": count, "region": [3, 25, -6, 6],
                                              "speed_range": [0.0, 0.5]})
    a = carformation_env.parallel_env(**kw)
    b = carformation_env.parallel_env(**kw)
    a.reset(seed=11)
    b.reset(seed=11)
    pa = a.world_state.obstacle_positions
    np.testing.assert_array_equal(pa, b.world_state.obstacle_positions)
    assert pa.shape == (count, 2)
    assert (pa[:, 0] >= 3).all() and (pa[:, 0] <= 25).all() and (np.abs(pa[:, 1]) <= 6).all()
    b.reset(seed=12)
    assert not np.array_equal(pa, b.world_state.obstacle_positions)


# --------------------------------------------------------------------------- modes, determinism
MODES = [
    dict(action_mode="residual"),
    dict(action_mode="residual", residual_base="saturated"),
    dict(action_mode="torque"),
    dict(action_mode="acceleration"),
]
VARIANTS = {
    "plain": dict(),
    "leader_agent": dict(leader_is_agent=True),
    "noise": dict(sensor_noise={"position": 0.05, "velocity": 0.05, "heading": 0.02,
                                "acceleration": 0.1}),
    "lag0.3": dict(actuator={"lag_time_constant": 0.3}),
    "perturbed_random_obstacles": dict(perturbation=PERTURB, random_obstacles={"count": 4}),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("mode", MODES, ids=lambda m: "-".join(m.values()))
def test_action_modes_random_actions_are_deterministic(mode, variant):
    kw = dict(n_robots=5, max_episode_steps=30, **mode, **VARIANTS[variant])
    e1, s1, o1 = _rollout(carformation_env.parallel_env(**kw), 30, seed=4, policy="random")
    e2, s2, o2 = _rollout(carformation_env.parallel_env(**kw), 30, seed=4, policy="random")
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(e1, e2)
    assert len(e1) == 30


@pytest.mark.parametrize("variant", ["noise", "perturbed_random_obstacles"])
def test_other_seed_gives_other_trajectory(variant):
    kw = dict(n_robots=5, **VARIANTS[variant])
    _, s1, _ = _rollout(carformation_env.parallel_env(**kw), 30, seed=4)
    _, s2, _ = _rollout(carformation_env.parallel_env(**kw), 30, seed=5)
    assert not np.array_equal(s1, s2)


@pytest.mark.parametrize("n", [3, 12, 66])
def test_zero_residual_is_the_same_run_for_either_base_and_leader_agent(n):
    kw = dict(n_robots=n, random_obstacles={"count": 6}, actuator={"lag_time_constant": 0.2})
    _, raw, _ = _rollout(carformation_env.parallel_env(**kw), 60)
    _, sat, _ = _rollout(carformation_env.parallel_env(residual_base="saturated", **kw), 60)
    _, lead, _ = _rollout(carformation_env.parallel_env(leader_is_agent=True, **kw), 60)
    np.testing.assert_array_equal(raw, sat)
    np.testing.assert_array_equal(raw, lead)


@pytest.mark.parametrize("kw", [dict(action_mode="torque"), dict(action_mode="acceleration"),
                                dict(action_mode="residual", residual_base="saturated")],
                         ids=["torque", "acceleration", "saturated"])
def test_clipped_actions_are_reported(kw):
    env = carformation_env.parallel_env(n_robots=3, **kw)
    env.reset(seed=0)
    act = {"robot_1": np.array([3.0, -3.0]), "robot_2": np.array([0.5, -0.5])}
    _, _, _, _, info = env.step(act)
    assert info["robot_1"]["action_clipped"] and not info["robot_2"]["action_clipped"]


PHYSICS = {
    "dt0.1": dict(dt=0.1),
    "dt0.2_euler": dict(dt=0.2, integrator="euler"),
    "substeps4": dict(substeps=4),
    "paper_literal": dict(preset="paper-literal"),
    "lag_paper": dict(actuator={"lag_mode": "paper"}),
    "lag_none": dict(actuator={"lag_mode": "none"}),
    "lag2s": dict(actuator={"lag_time_constant": 2.0}),
    "mismatch": dict(controller_vehicle={"mass": 9.0, "inertia": 0.1}),
    "big_noise": dict(sensor_noise={"position": 2.0, "velocity": 2.0, "heading": 1.0,
                                    "acceleration": 5.0}),
    "circle": dict(leader_path={"kind": "circle", "radius": 3.0, "speed": -0.5}),
    "sinusoid": dict(leader_path={"kind": "sinusoid", "amplitude": 2.0, "period": 10.0}),
    "polyline": dict(leader_path={"kind": "polyline",
                                  "waypoints": [[0, 0], [3, 0], [3, 3], [0, 3]]}),
    "leader_still": dict(leader_path={"kind": "line", "speed": 0.0}),
    "leader_backwards": dict(leader_path={"kind": "line", "speed": -0.5}),
    "leader_fast": dict(leader_path={"kind": "line", "speed": 2.0}),
    "big_perturbation": dict(perturbation={"position": 2.0, "heading": 1.5}),
}


@pytest.mark.parametrize("name", list(PHYSICS))
def test_physics_and_path_variants_stay_finite_and_in_the_box(name):
    env = carformation_env.parallel_env(n_robots=6, obstacles=[], max_episode_steps=60,
                                        **PHYSICS[name])
    e, states, _ = _rollout(env, 60, seed=0)
    assert len(e) == 60 and not env.agents
    assert np.all(np.abs(states[..., 3]) <= np.radians(60.0) + 1e-9)  # steering limit


def test_large_vehicle_observations_are_clipped_and_reported():
    env = carformation_env.parallel_env(n_robots=4, obstacles=[],
                                        vehicle={"length": 12.0, "width": 8.0})
    env.reset(seed=0)
    obs, _, _, _, info = env.step(_zero(env))
    assert info["robot_1"]["obs_clipped"] > 0  # the robots' body radius is above its bound
    assert all(env.observation_space(a).contains(o) for a, o in obs.items())


@pytest.mark.parametrize("n", [2, 150])
def test_rgb_render_at_extreme_robot_counts(n):
    env = carformation_env.parallel_env(render_mode="rgb_array", n_robots=n, obstacles=[])
    env.reset(seed=0)
    env.step(_zero(env))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn
    env.close()


# --------------------------------------------------------------------------- episode end
@pytest.mark.parametrize("steps", [1, 7, 50])
def test_truncation_at_max_episode_steps(steps):
    env = carformation_env.parallel_env(n_robots=4, max_episode_steps=steps)
    env.reset(seed=0)
    for t in range(steps):
        _, _, term, trunc, _ = env.step(_zero(env))
        assert all(trunc.values()) == (t == steps - 1)
        assert not any(term.values())
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


@pytest.mark.parametrize("duration, dt, expect", [(2.0, 0.05, 40), (1.0, 0.1, 10),
                                                  (0.05, 0.05, 1)])  # dt > duration: an error
def test_truncation_from_duration(duration, dt, expect):
    env = carformation_env.parallel_env(n_robots=3, duration=duration, dt=dt)
    env.reset(seed=0)
    n = 0
    while env.agents:
        env.step(_zero(env))
        n += 1
    assert n == expect
    g = gym.make("CarFormation-v0", n_robots=3, duration=duration, dt=dt)
    g.reset(seed=0)
    for _ in range(expect):
        _, r, term, trunc, _ = g.step(np.zeros(g.action_space.shape, np.float32))
        assert np.isfinite(r) and not term
    assert trunc


# --------------------------------------------------------------------------- Farama checkers
CHECK_CONFIGS = {
    "default": dict(),
    "n2": dict(n_robots=2),
    "n3_leader": dict(n_robots=3, leader_is_agent=True),
    "torque_no_obstacles": dict(n_robots=5, action_mode="torque", obstacles=[]),
    "accel_random": dict(n_robots=8, action_mode="acceleration", random_obstacles={"count": 5}),
    "saturated_noise": dict(n_robots=4, residual_base="saturated",
                            sensor_noise={"position": 0.05}),
    "sparse66": dict(n_robots=66, obstacles=[], max_episode_steps=30),
    "terminate": dict(n_robots=9, terminate_on_collision=True, **OBSTACLES["beside_robot_1_start"]),
    "no_sensing_blocks": dict(n_obstacles_observed=0, n_robots_observed=0,
                              formations=["convoy"], initial_formation="convoy"),
}


def test_registered_ids():
    assert "CarFormation-v0" in ENV_IDS
    for env_id in ENV_IDS:
        assert gym.spec(env_id).vector_entry_point is not None


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("name", list(CHECK_CONFIGS))
def test_gymnasium_check_env(env_id, name):
    env = gym.make(env_id, **CHECK_CONFIGS[name])
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()


@pytest.mark.parametrize("name", list(CHECK_CONFIGS))
def test_pettingzoo_parallel_api_and_seed(name):
    kw = CHECK_CONFIGS[name]
    parallel_api_test(carformation_env.parallel_env(**kw), num_cycles=30)
    parallel_seed_test(lambda render_mode=None: carformation_env.parallel_env(**kw),
                       num_cycles=10)


@pytest.mark.parametrize("name", ["default", "n3_leader", "sparse66", "terminate"])
def test_pettingzoo_aec_api_and_seed(name):
    kw = CHECK_CONFIGS[name]
    api_test(carformation_env.env(**kw), num_cycles=5)
    seed_test(lambda render_mode=None: carformation_env.env(**kw), num_cycles=10)


# --------------------------------------------------------------------------- vector env
@pytest.mark.parametrize("kw", [
    dict(),
    dict(n_robots=4, action_mode="torque", random_obstacles={"count": 5},
         perturbation=PERTURB),
    dict(n_robots=66, obstacles=[], action_mode="acceleration"),
    dict(n_robots=5, sensor_noise={"position": 0.05}, residual_base="saturated",
         leader_is_agent=True),
], ids=["default", "torque_random", "sparse_accel", "noise_leader"])
def test_make_vec_matches_single_envs(kw):
    B = 3
    v = gym.make_vec("CarFormation-v0", num_envs=B, vectorization_mode="vector_entry_point",
                     **kw)
    singles = [gym.make("CarFormation-v0", **kw) for _ in range(B)]
    ov, _ = v.reset(seed=10)
    np.testing.assert_array_equal(ov, np.stack([s.reset(seed=10 + k)[0]
                                                for k, s in enumerate(singles)]))
    assert v.observation_space.contains(ov)
    rng = np.random.default_rng(0)
    for _ in range(25):
        a = rng.uniform(-1, 1, v.action_space.shape).astype(np.float32)
        ov, rv, tv, trv, iv = v.step(a)
        outs = [s.step(a[k]) for k, s in enumerate(singles)]
        # a batch and single envs (different code paths): equal to the run tolerances
        assert_close(ov, np.stack([o[0] for o in outs]), RUN_RTOL, RUN_ATOL, "obs")
        assert_close(rv, np.array([o[1] for o in outs]), RUN_RTOL, RUN_ATOL, "reward")
        assert_close(iv["formation_error"], np.stack([o[4]["formation_error"] for o in outs]),
                     RUN_RTOL, RUN_ATOL, "formation_error")
        assert not tv.any() and not trv.any()
        assert v.observation_space.contains(ov) and np.isfinite(rv).all()
    v.close()


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
def test_make_vec_max_episode_steps(mode):
    v = gym.make_vec("CarFormation-v0", num_envs=2, vectorization_mode=mode,
                     max_episode_steps=30, n_robots=3, obstacles=[])
    v.reset(seed=0)
    for t in range(30):
        _, r, term, trunc, _ = v.step(np.zeros(v.action_space.shape, np.float32))
        assert trunc.all() == (t == 29) and not term.any() and np.isfinite(r).all()
    v.close()


# --------------------------------------------------------------------------- shipped scenarios
@pytest.mark.parametrize("name", ["paper", "open_field", "random_obstacles", "crossing",
                                  "circle"])
@pytest.mark.parametrize("n", [3, 10])
def test_shipped_scenarios_with_other_robot_counts(name, n):
    env = carformation_env.parallel_env(config=name, n_robots=n, max_episode_steps=60)
    assert env.n_robots == n and len(env.possible_agents) == n - 1
    e, _, _ = _rollout(env, 60, seed=2)
    assert len(e) == 60 and e.max() < 2.0


# --------------------------------------------------------------------------- bad input
BAD_CONFIG = [
    (dict(foo=1), "foo"),
    (dict(n_robots=0), "n_robots"),
    (dict(n_robots=-3), "n_robots"),
    (dict(n_robots=2.5), "n_robots"),
    (dict(dt=0), "dt"),
    (dict(dt=-0.05), "dt"),
    (dict(dt=float("nan")), "dt"),
    (dict(duration=0), "duration"),
    (dict(max_episode_steps=0), "max_episode_steps"),
    (dict(max_episode_steps=-1), "max_episode_steps"),
    (dict(residual_scale=[-1, 1]), "residual_scale"),
    (dict(residual_scale=[0, 1]), "residual_scale"),
    (dict(residual_scale=[1, 1, 1]), "residual_scale"),
    (dict(acceleration_scale=0), "acceleration_scale"),
    (dict(acceleration_scale=-1), "acceleration_scale"),
    (dict(action_mode="velocity"), "action_mode.*torque.*residual.*acceleration"),
    (dict(residual_base="clipped"), "residual_base.*raw.*saturated"),
    (dict(n_obstacles_observed=-1), "n_obstacles_observed"),
    (dict(robot_sensing_range=-1), "robot_sensing_range"),
    (dict(obstacle_sensing_range=0), "obstacle_sensing_range"),
    (dict(rewards={"foo": 1}), "foo"),
    (dict(rewards={"formation": -1}), "formation"),
    (dict(preset="nope"), "preset.*paper-calibrated"),
    (dict(formations="convoy"), "formations"),
    (dict(formations=[]), "formations"),
    (dict(obstacles=[{"position": [1, 1], "radius": 0}]), "radius"),
    (dict(obstacles=[{"position": [1, 1], "radius": -1}]), "radius"),
    (dict(obstacles=[{"pos": [1, 1]}]), "pos"),
    (dict(random_obstacles={"count": -1}), "count"),
    (dict(random_obstacles={"region": [5, 1, 0, 1]}), "region"),
    (dict(random_obstacles={"cnt": 3}), "cnt"),
    (dict(perturbation={"position": -1}), "position"),
    (dict(perturbation={"heading": 2.0}), "heading"),
    (dict(vehicle={"mass": 0}), "mass"),
    (dict(vehicle={"mass": -1}), "mass"),
    (dict(vehicle={"weight": 1}), "weight"),
    (dict(actuator={"lag_time_constant": -0.1}), "lag_time_constant"),
    (dict(actuator={"tau1_max": 0}), "tau1_max"),
    (dict(sensor_noise={"position": -0.1}), "position"),
    (dict(integrator="rk45"), "integrator.*rk4.*euler"),
    (dict(substeps=0), "substeps"),
    (dict(leader_path={"kind": "spiral"}), "kind"),
    (dict(schedule=[[5, "wedge"]]), "wedge"),
    (dict(schedule=[[5, "convoy"], [2, "arrowhead"]]), "sorted"),
]


@pytest.mark.parametrize("kw, match", BAD_CONFIG, ids=[str(k) for k, _ in BAD_CONFIG])
def test_bad_config_is_a_value_error_naming_it(kw, match):
    with pytest.raises(ValueError, match=match):
        carformation_env.parallel_env(**kw)
    if "max_episode_steps" not in kw:  # gym.make consumes that one itself (TimeLimit)
        with pytest.raises(ValueError, match=match):
            gym.make("CarFormation-v0", **kw)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_rejected_everywhere(bad):
    env = carformation_env.parallel_env(n_robots=4)
    env.reset(seed=0)
    act = _zero(env)
    act["robot_2"] = np.array([0.0, bad])
    with pytest.raises(ValueError, match="robot_2"):
        env.step(act)
    g = gym.make("CarFormation-v0", n_robots=4, action_mode="torque")
    g.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        g.step(np.array([0, 0, bad, 0, 0, 0], dtype=np.float64))
    v = gym.make_vec("CarFormation-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     n_robots=4)
    v.reset(seed=0)
    a = np.zeros(v.action_space.shape)
    a[1, 3] = bad
    with pytest.raises(ValueError, match="finite"):
        v.step(a)
    aec = carformation_env.env(n_robots=4)
    aec.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        for _ in range(3):
            aec.step(np.array([bad, 0.0]))


@pytest.mark.parametrize("shape", [(3,), (1, 2), (2, 1), (), (4,)])
def test_wrong_action_shapes_are_rejected(shape):
    env = carformation_env.parallel_env(n_robots=4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step({a: np.zeros(shape) for a in env.agents})
    g = gym.make("CarFormation-v0", n_robots=4)
    g.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        g.step(np.zeros(shape if len(shape) != 1 else (shape[0] * 2 + 1,)))
    v = gym.make_vec("CarFormation-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     n_robots=4)
    v.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((2,) + shape))


def test_missing_unknown_and_non_dict_actions_are_rejected():
    env = carformation_env.parallel_env(n_robots=4)
    env.reset(seed=0)
    act = _zero(env)
    del act["robot_1"]
    with pytest.raises(ValueError, match="missing: \\['robot_1'\\]"):
        env.step(act)
    act = _zero(env)
    act["robot_0"] = np.zeros(2)
    with pytest.raises(ValueError, match="robot_0"):
        env.step(act)
    with pytest.raises(ValueError, match="dict"):
        env.step(np.zeros((3, 2)))
    # the env is still usable after rejected actions
    obs, *_ = env.step(_zero(env))
    assert set(obs) == {"robot_1", "robot_2", "robot_3"}
