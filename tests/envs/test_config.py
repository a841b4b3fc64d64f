"""EnvConfig: routing of keys, unknown keys, invalid values, files."""

from __future__ import annotations

import json

import pytest

from carformation_env.envs.config import EnvConfig, RewardWeights


def test_keys_route_to_env_and_scenario():
    cfg = EnvConfig.from_kwargs(n_robots=5, action_mode="torque", rewards={"formation": 2.0})
    assert cfg.scenario.n_robots == 5
    assert cfg.action_mode == "torque"
    assert cfg.rewards == RewardWeights(formation=2.0)


def test_round_trip_through_a_dict_and_json(tmp_path):
    cfg = EnvConfig.from_kwargs(n_robots=4, residual_scale=(0.2, 0.3),
                                random_obstacles={"count": 2})
    again = EnvConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(cfg.to_dict()))
    assert EnvConfig.from_file(path) == cfg


def test_yaml_file(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_text("action_mode: torque\nscenario:\n  n_robots: 3\n")
    cfg = EnvConfig.from_file(path)
    assert cfg.action_mode == "torque" and cfg.scenario.n_robots == 3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_robot": 3}, "n_robot"),
        ({"action_mode": "force"}, "action_mode"),
        ({"residual_scale": (0.1,)}, "residual_scale"),
        ({"residual_scale": (0.1, -1.0)}, "residual_scale"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"n_obstacles_observed": -1}, "n_obstacles_observed"),
        ({"rewards": {"colision": 1.0}}, "colision"),
        ({"rewards": {"collision": -1.0}}, "collision"),
        ({"obstacle_sensing_range": 0.0}, "obstacle_sensing_range"),
    ],
)
def test_bad_config_names_the_key(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        EnvConfig.from_kwargs(**kwargs)


def test_episode_steps_default_is_duration_over_dt():
    assert EnvConfig().episode_steps == 1400
    assert EnvConfig.from_kwargs(max_episode_steps=10).episode_steps == 10


@pytest.mark.parametrize("name", ["leader_is_agent", "terminate_on_collision"])
@pytest.mark.parametrize("value", ["no", 1, None])
def test_flags_must_be_booleans(name, value):
    with pytest.raises(ValueError, match=name):
        EnvConfig.from_kwargs(**{name: value})


def test_one_residual_scale_sets_both_channels_and_a_bad_one_names_it():
    assert EnvConfig.from_kwargs(residual_scale=0.3).residual_scale == (0.3, 0.3)
    assert EnvConfig(residual_scale=0.2).residual_scale == (0.2, 0.2)
    assert EnvConfig(residual_scale=[0.2, 0.4]) == EnvConfig(residual_scale=(0.2, 0.4))
    with pytest.raises(ValueError, match="residual_scale"):
        EnvConfig.from_kwargs(residual_scale="big")


def test_numpy_scalars_and_parameter_objects_are_plain_values():
    np = pytest.importorskip("numpy")
    from carformation_env import ActuatorParams, VehicleParams
    from carformation_env.scenario import ObstacleSpec

    cfg = EnvConfig.from_kwargs(
        n_robots=np.int64(5), max_episode_steps=np.int64(9), n_robots_observed=np.int32(3),
        acceleration_scale=np.float32(0.5), vehicle=VehicleParams(mass=7.0),
        actuator=ActuatorParams(), obstacles=[ObstacleSpec((1.0, 2.0), 0.3),
                                              {"position": [3, 4], "radius": np.float32(0.25)}],
        leader_is_agent=np.bool_(True))
    plain = EnvConfig.from_kwargs(
        n_robots=5, max_episode_steps=9, n_robots_observed=3, acceleration_scale=0.5,
        vehicle={"mass": 7.0}, obstacles=[{"position": [1.0, 2.0], "radius": 0.3},
                                          {"position": [3, 4], "radius": float(np.float32(0.25))}],
        leader_is_agent=True)
    assert cfg == plain
    assert type(cfg.scenario.n_robots) is int and type(cfg.max_episode_steps) is int
    assert type(cfg.acceleration_scale) is float and cfg.leader_is_agent is True
