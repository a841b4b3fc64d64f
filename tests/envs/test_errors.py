"""Mistakes a new user makes get an error (or a warning) that names the cause (issue 13)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import carformation_env
from carformation_env.control import formations
from carformation_env.envs.config import EnvConfig, load_mapping
from carformation_env.envs.single import CarFormationEnv
from carformation_env.envs.vector import CarFormationVectorEnv

SMALL = {"n_robots": 3, "max_episode_steps": 5}


# --------------------------------------------------------------------------- scenario files
def test_malformed_yaml_names_the_file_and_the_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("n_robots: 3\nobstacles: [{position: [1, 2], radius: 0.3}\ndt: 0.05\n")
    with pytest.raises(ValueError, match=r"broken\.yaml: line \d+, column \d+: invalid YAML"):
        load_mapping(p)
    with pytest.raises(ValueError, match="broken.yaml"):
        carformation_env.parallel_env(config=str(p))


def test_malformed_json_names_the_file_and_the_line(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"n_robots": 3,\n "dt": }\n')
    with pytest.raises(ValueError, match=r"broken\.json: line 2, column \d+: invalid JSON"):
        EnvConfig.from_file(p)


# --------------------------------------------------------------------------- seeds
def _parallel(seed):
    return carformation_env.parallel_env(**SMALL).reset(seed=seed)


def _aec(seed):
    return carformation_env.env(**SMALL).reset(seed=seed)


def _gym(seed):
    return gym.make("CarFormation-v0", **SMALL).reset(seed=seed)


def _gym_direct(seed):
    return CarFormationEnv(**SMALL).reset(seed=seed)


def _vector(seed):
    return CarFormationVectorEnv(2, **SMALL).reset(seed=seed)


def _vector_list(seed):
    return CarFormationVectorEnv(2, **SMALL).reset(seed=[0, seed])


RESETS = [_parallel, _aec, _gym, _gym_direct, _vector, _vector_list]


@pytest.mark.parametrize("reset", RESETS, ids=lambda f: f.__name__[1:])
@pytest.mark.parametrize("seed", [-1, 1.5, True, "3", np.float64(2.0)], ids=repr)
def test_a_bad_seed_is_an_error_naming_seed(reset, seed):
    with pytest.raises((TypeError, ValueError), match=r"seed(\[1\])? must be None or an integer"):
        reset(seed)


@pytest.mark.parametrize("reset", RESETS, ids=lambda f: f.__name__[1:])
def test_numpy_integer_seeds_are_accepted(reset):
    reset(np.int64(3))
    reset(np.uint8(0))


def test_a_numpy_seed_gives_the_same_episode_as_the_int():
    a, _ = carformation_env.parallel_env(**SMALL).reset(seed=np.int32(7))
    b, _ = carformation_env.parallel_env(**SMALL).reset(seed=7)
    assert all(np.array_equal(a[k], b[k]) for k in a)


# --------------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [np.array([0.1 + 0.5j, 0.0]), np.array([True, False]),
                                 [True, False], [0.1 + 0j, 0.2]], ids=repr)
def test_complex_and_boolean_actions_are_a_type_error_naming_the_agent(bad):
    env = carformation_env.parallel_env(**SMALL)
    env.reset(seed=0)
    actions = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    actions["robot_2"] = bad
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's ComplexWarning used to be all there was
        with pytest.raises(TypeError, match=r"robot_2") as info:
            env.step(actions)
    assert "robot_1" not in str(info.value)


@pytest.mark.parametrize("dtype", [np.complex128, bool])
def test_complex_and_boolean_actions_in_the_gymnasium_and_vector_envs(dtype):
    env = CarFormationEnv(**SMALL)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="robot_1, robot_2"):
        env.step(np.zeros(env.action_space.shape, dtype=dtype))
    venv = CarFormationVectorEnv(2, **SMALL)
    venv.reset(seed=0)
    with pytest.raises(TypeError, match=r"real numbers.*robot_1, robot_2 \(every env\)"):
        venv.step(np.zeros(venv.action_space.shape, dtype=dtype))


def test_a_string_action_is_still_the_value_error_of_a_wrong_action():
    env = carformation_env.parallel_env(**SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="robot_1"):
        env.step({a: ["x", "y"] for a in env.agents})


# --------------------------------------------------------------------------- time step
def test_dt_larger_than_the_duration_is_an_error_naming_dt():
    with pytest.raises(ValueError, match=r"dt \(0\.5 s\) must not exceed.*duration \(0\.2 s\)"):
        carformation_env.parallel_env(dt=0.5, duration=0.2)
    carformation_env.parallel_env(dt=0.2, duration=0.2, **SMALL)  # one step is fine


def test_dt_far_above_the_lag_time_constant_warns():
    with pytest.warns(UserWarning, match=r"dt = 0\.6 s.*lag_time_constant = 0\.1 s"):
        carformation_env.parallel_env(dt=0.6, **SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        carformation_env.parallel_env(**SMALL)  # the default 0.05 s with tau_f = 0.1 s
        carformation_env.parallel_env(dt=0.6, actuator={"lag_time_constant": 0.0}, **SMALL)
        carformation_env.parallel_env(dt=0.6, actuator={"lag_mode": "none"}, **SMALL)


# --------------------------------------------------------------------------- obstacles
_R1 = [-1.6 / np.sqrt(2), 1.6 / np.sqrt(2)]  # robot_1's start in the arrowhead


@pytest.mark.parametrize("obstacles, robot", [
    ([{"position": [3.0, 0.1], "radius": 0.3}, {"position": _R1, "radius": 0.3}], "robot_1"),
    ([{"position": [0.0, 0.0], "radius": 0.3}], "robot_0"),
    ([{"position": [0.0, 0.0], "radius": 10.0}], "robot_0"),
    ([{"position": [0.0, 0.3], "radius": 0.25}], "robot_0"),  # 0.2 m into the 0.1 m half-width
    ([{"radius": 0.3, "path": {"kind": "line", "start": _R1, "heading": 0.0, "speed": 1.0}}],
     "robot_1"),
], ids=["robot_1", "leader", "everyone", "side", "on_a_path"])
def test_a_fixed_obstacle_on_a_robot_start_is_an_error_naming_both(obstacles, robot):
    k = len(obstacles) - 1
    with pytest.raises(ValueError, match=rf"obstacles\[{k}\].*overlaps {robot}'s body"):
        carformation_env.parallel_env(obstacles=obstacles)
    with pytest.raises(ValueError, match="overlaps"):
        gym.make("CarFormation-v0", obstacles=obstacles)


def test_an_obstacle_near_but_not_on_a_start_is_allowed():
    # 0.05 m beside the leader's body (half-width 0.1 m): in collision range, not overlapping
    env = carformation_env.parallel_env(obstacles=[{"position": [0.0, 0.45], "radius": 0.3}],
                                        **SMALL)
    env.reset(seed=0)


# --------------------------------------------------------------------------- agents, order
@pytest.mark.parametrize("which", ["action_space", "observation_space"])
def test_an_unknown_agent_names_it_and_lists_the_possible_ones(which):
    env = carformation_env.parallel_env(**SMALL)
    with pytest.raises(KeyError) as info:
        getattr(env, which)("nope")
    assert isinstance(info.value, ValueError)
    assert str(info.value) == "unknown agent 'nope'; possible agents: ['robot_1', 'robot_2']"
    aec = carformation_env.env(**SMALL)
    with pytest.raises(ValueError, match="possible agents"):
        getattr(aec, which)("robot_0")


def test_gymnasium_step_before_reset_says_call_reset_first():
    env = CarFormationEnv(**SMALL)
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        env.step(env.action_space.sample())


def test_a_formation_builder_that_raises_fails_at_construction(monkeypatch):
    calls = []

    def broken(n, params):
        calls.append(n)
        raise RuntimeError("builder bug")

    monkeypatch.setitem(formations._REGISTRY, "broken", broken)
    with pytest.raises(RuntimeError, match="builder bug") as info:
        carformation_env.parallel_env(formations=["arrowhead", "broken"])
    assert calls == [7]
    if hasattr(info.value, "__notes__"):
        assert "'broken'" in info.value.__notes__[0]
    monkeypatch.setitem(formations._REGISTRY, "short",
                        lambda n, p: ([-1], [1.0], [0.0]))  # a table of the wrong size
    with pytest.raises(ValueError, match="short"):
        CarFormationVectorEnv(2, formations=["arrowhead", "short"])
