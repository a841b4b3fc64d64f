"""PettingZoo API conformance, determinism, bad input and pickling of the parallel env."""

from __future__ import annotations

import copy
import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import carformation_env
from carformation_env import world
from carformation_env.envs.parallel import CarFormationParallelEnv

SHORT = {"max_episode_steps": 60}


@pytest.mark.parametrize("mode", ["residual", "torque", "acceleration"])
def test_parallel_api(mode):
    env = carformation_env.parallel_env(action_mode=mode, **SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports problems as warnings
        parallel_api_test(env, num_cycles=100)
    assert env.agents == []  # truncated at the step limit: every agent removed


def test_leader_as_agent():
    env = carformation_env.parallel_env(leader_is_agent=True, n_robots=4, **SHORT)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2", "robot_3"]
    parallel_api_test(env, num_cycles=20)


def test_default_agents_are_the_followers():
    env = carformation_env.parallel_env()
    obs, infos = env.reset(seed=0)
    n = env.scenario.n_robots
    assert env.possible_agents == [f"robot_{i}" for i in range(1, n)]
    assert set(obs) == set(infos) == set(env.possible_agents)
    for a in env.possible_agents:
        assert obs[a].dtype == np.float32
        assert env.observation_space(a).contains(obs[a])
        assert env.observation_space(a) is env.observation_space(a)


def _rollout(env, seed, steps, action_seed):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        out.append((obs, rew, info))
        if not env.agents:
            break
    return out


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


def test_multistep_determinism_bit_for_bit():
    kw = {"random_obstacles": {"count": 3}, "max_episode_steps": 300}
    r1 = _rollout(carformation_env.parallel_env(**kw), 7, 300, 1)
    r2 = _rollout(carformation_env.parallel_env(**kw), 7, 300, 1)
    assert len(r1) == 301
    assert _equal(r1, r2)
    e1, e3 = carformation_env.parallel_env(**kw), carformation_env.parallel_env(**kw)
    e1.reset(seed=7)
    e3.reset(seed=8)  # another seed, another obstacle field
    assert not np.array_equal(e1._world.obstacle_positions, e3._world.obstacle_positions)


def test_env_never_touches_global_rngs():
    import random

    np.random.seed(123)  # noqa: NPY002 - the legacy global RNG is what we check
    random.seed(123)
    before_np = np.random.get_state()[1].copy()  # noqa: NPY002
    before_py = random.getstate()
    _rollout(carformation_env.parallel_env(random_obstacles={"count": 2}, **SHORT), 0, 60, 0)
    assert np.array_equal(np.random.get_state()[1], before_np)  # noqa: NPY002
    assert random.getstate() == before_py


def test_zero_residual_reproduces_the_scripted_run_bit_for_bit():
    env = carformation_env.parallel_env(action_mode="residual", max_episode_steps=200)
    env.reset(seed=3)
    sc = env.scenario
    W = world.reset(sc, np.random.default_rng(3))
    for _ in range(200):
        zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
        env.step(zeros)
        cmd, ctl = world.scripted_command(W, sc)
        W, _ = world.step(W, cmd, sc, ctl)
    assert np.array_equal(env._world.robots, W.robots)
    assert float(env._world.t) == pytest.approx(200 * sc.dt)


@pytest.mark.parametrize("base", ["raw", "saturated"])
def test_zero_residual_on_either_base_is_the_scripted_run(base):
    # lag 0.2 s: the scripted command is saturated most of the time (issue 5's suite)
    kw = {"actuator": {"lag_time_constant": 0.2}, "max_episode_steps": 400}
    ref = carformation_env.parallel_env(action_mode="residual", **kw)
    env = carformation_env.parallel_env(action_mode="residual", residual_base=base, **kw)
    ref.reset(seed=5)
    env.reset(seed=5)
    n_sat = 0
    while env.agents:
        zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
        _, _, _, _, i1 = ref.step(zeros)
        _, _, _, _, i2 = env.step(zeros)
        n_sat += sum(i["saturated"] for i in i2.values())
        assert np.array_equal(ref.world_state.robots, env.world_state.robots)
        assert [i["saturated"] for i in i1.values()] == [i["saturated"] for i in i2.values()]
    assert n_sat > 100  # the saturated branch was exercised


def test_observed_base_command_is_the_base_the_residual_is_added_to():
    from carformation_env.actuators import saturate

    kw = {"actuator": {"lag_time_constant": 0.2}, "max_episode_steps": 400}
    envs = {b: carformation_env.parallel_env(residual_base=b, **kw) for b in ("raw", "saturated")}
    for e in envs.values():
        e.reset(seed=2)
    sl = envs["raw"].env_spec.layout.slices()["base_command"]
    lim = np.asarray(envs["raw"].scenario.actuator.limits)
    seen_big = False
    for _ in range(400):
        zeros = {a: np.zeros(2, dtype=np.float32) for a in envs["raw"].agents}
        o = {b: e.step(zeros)[0] for b, e in envs.items()}
        base = envs["raw"].base_command
        for a in o["raw"]:
            i = envs["raw"].agent_name_mapping[a]
            np.testing.assert_array_equal(o["raw"][a][sl], np.clip(base[i] / lim, -5, 5)
                                          .astype(np.float32))
            np.testing.assert_array_equal(o["saturated"][a][sl],
                                          (saturate(base[i], lim)[0] / lim).astype(np.float32))
            seen_big |= bool(np.abs(base[i] / lim).max() > 5)
    assert seen_big  # raw entries were clipped, the saturated ones keep the direction


def test_residual_base_is_checked():
    with pytest.raises(ValueError, match="residual_base.*raw.*saturated"):
        carformation_env.parallel_env(residual_base="clipped")


def test_residual_changes_the_command_by_its_scale():
    env = carformation_env.parallel_env(action_mode="residual", residual_scale=(0.25, 0.5),
                                        **SHORT)
    env.reset(seed=0)
    base = {a: env._base[env.agent_name_mapping[a]].copy() for a in env.agents}
    act = {a: np.array([0.2, -0.4], dtype=np.float32) for a in env.agents}
    _, _, _, _, info = env.step(act)
    for a in act:
        assert np.allclose(info[a]["base_command"], base[a])


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        (lambda ag: {a: np.zeros(3) for a in ag}, "shape"),
        (lambda ag: {a: np.array([np.nan, 0.0]) for a in ag}, "finite"),
        (lambda ag: {a: np.array([np.inf, 0.0]) for a in ag}, "finite"),
        (lambda ag: {a: np.zeros(2) for a in ag[1:]}, "missing"),
        (lambda ag: {**{a: np.zeros(2) for a in ag}, "robot_99": np.zeros(2)}, "unknown"),
        (lambda ag: [np.zeros(2) for _ in ag], "dict"),
    ],
)
def test_bad_actions_raise_clear_errors(actions, match):
    env = carformation_env.parallel_env(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions(env.agents))


def test_out_of_range_actions_are_clipped_and_reported():
    env = carformation_env.parallel_env(action_mode="torque", **SHORT)
    env.reset(seed=0)
    acts = {a: np.array([5.0, 0.0]) for a in env.agents}
    _, _, _, _, info = env.step(acts)
    for a in acts:
        assert info[a]["action_clipped"]
        assert info[a]["applied_command"][0] <= env.scenario.actuator.tau1_max + 1e-12


def test_unknown_config_key_names_the_key():
    with pytest.raises(ValueError, match="acton_mode"):
        carformation_env.parallel_env(acton_mode="torque")
    with pytest.raises(ValueError, match="action_mode"):
        carformation_env.parallel_env(action_mode="force")
    with pytest.raises(ValueError, match="rewards"):
        carformation_env.parallel_env(rewards={"formaton": 1.0})


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_pickle_and_deepcopy_mid_episode_continue_identically(how):
    env = carformation_env.parallel_env(random_obstacles={"count": 2}, max_episode_steps=120)
    rng = np.random.default_rng(5)
    env.reset(seed=5)
    for _ in range(40):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    acts = [{a: rng.uniform(-1, 1, 2) for a in env.agents} for _ in range(50)]
    out1 = [env.step(a) for a in acts]
    out2 = [clone.step(a) for a in acts]
    assert _equal(out1, out2)


def test_info_reports_collisions_and_actuator_flags():
    # Two robots started on top of each other collide at once.
    env = carformation_env.parallel_env(n_robots=2, action_mode="torque", **SHORT)
    env.reset(seed=0)
    W = env._world
    robots = W.robots.copy()
    robots[1, :2] = robots[0, :2] + np.array([0.05, 0.0])
    env._world = W._replace(robots=robots)
    _, rew, _, _, info = env.step({"robot_1": np.array([1.0, 1.0])})
    i = info["robot_1"]
    assert i["collision"] and i["too_close"] and i["body_overlap"]
    assert i["nearest_robot_distance"] < 0.1
    assert rew["robot_1"] <= -env.config.rewards.collision


def test_terminate_on_collision_removes_the_agent():
    env = carformation_env.parallel_env(n_robots=3, terminate_on_collision=True, **SHORT)
    env.reset(seed=0)
    robots = env._world.robots.copy()
    robots[2, :2] = robots[1, :2] + np.array([0.02, 0.0])
    env._world = env._world._replace(robots=robots)
    _, _, term, _, _ = env.step({a: np.zeros(2) for a in env.agents})
    assert term["robot_1"] and term["robot_2"]
    assert env.agents == []


def test_state_is_in_its_space():
    env = carformation_env.parallel_env(**SHORT)
    env.reset(seed=0)
    for _ in range(5):
        s = env.state()
        assert s.shape == env.state_space.shape and env.state_space.contains(s)
        env.step({a: np.zeros(2) for a in env.agents})


def test_render_rgb_array():
    env = CarFormationParallelEnv(render_mode="rgb_array", **SHORT)
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn
    env.close()


def test_world_state_is_the_simulated_state():
    env = carformation_env.parallel_env(**SHORT)
    with pytest.raises(RuntimeError, match="reset"):
        _ = env.world_state
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})
    W = env.world_state
    assert W.robots.shape == (env.scenario.n_robots, 5)
    assert float(W.t) == pytest.approx(env.scenario.dt)


def test_one_badly_shaped_action_names_its_agent():
    env = carformation_env.parallel_env(**SHORT)
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    acts["robot_2"] = np.zeros(3, np.float32)
    with pytest.raises(ValueError, match=r"robot_2.*\(3,\)"):
        env.step(acts)


@pytest.mark.parametrize("config", [5, 2.5, ["paper"]])
def test_config_of_a_wrong_type_is_a_clear_error(config):
    with pytest.raises(ValueError, match="config must be"):
        carformation_env.parallel_env(config=config)


def test_np_random_setter_takes_a_generator_and_reset_uses_it():
    env = carformation_env.parallel_env(random_obstacles={"count": 2}, backend="numpy")
    with pytest.raises(ValueError, match="np_random must be a numpy.random.Generator"):
        env.np_random = 123
    assert not env.started
    env.np_random = np.random.default_rng(7)
    obs_a, _ = env.reset()  # seed None: the generator handed in
    other = carformation_env.parallel_env(random_obstacles={"count": 2}, backend="numpy")
    obs_b, _ = other.reset(seed=7)
    assert env.started
    for k in obs_a:
        np.testing.assert_array_equal(obs_a[k], obs_b[k])
