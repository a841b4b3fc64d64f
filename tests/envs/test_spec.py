"""``EnvSpec``: one frozen object of an env's constants, shared by the ParallelEnv and
``BatchedCore`` (issue 12 item 3)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import carformation_env
from carformation_env.envs import spec as spec_mod
from carformation_env.envs.parallel import CarFormationParallelEnv
from carformation_env.envs.spec import EnvSpec, make_spec
from carformation_env.envs.vector import BatchedCore


def test_spec_holds_what_the_envs_expose():
    s = make_spec(n_robots=5, leader_is_agent=True, action_mode="torque", history_length=2,
                  backend="numpy")
    assert s.agent_names == tuple(f"robot_{i}" for i in range(5))
    assert s.agent_rows.tolist() == list(range(5)) and s.rows == slice(0, 5)
    assert s.prep is None and s.backend == "numpy"
    assert list(s.observation_layout)[-1] == "history"
    assert s.observation_space.shape == (s.layout.size,)
    np.testing.assert_array_equal(s.limits, s.scenario.actuator.limits)
    assert s.body_radius == pytest.approx(0.5 * np.hypot(s.scenario.vehicle.length,
                                                         s.scenario.vehicle.width))
    env = carformation_env.parallel_env(config=s.config, backend="numpy")
    assert env.possible_agents == list(s.agent_names)
    assert dict(env.observation_layout) == dict(s.observation_layout)
    assert env.observation_space("robot_1") == s.observation_space
    assert env.state_space == s.state_space


def test_spec_is_frozen_and_its_arrays_read_only():
    s = make_spec(n_robots=3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.backend = "numpy"
    for a in (s.agent_rows, s.limits, s.residual_scale):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0
    assert s.prep is not None  # the compiled default's tables


def test_batched_core_builds_no_parallel_env(monkeypatch):
    def forbidden(*a, **k):
        raise AssertionError("BatchedCore built a ParallelEnv")

    monkeypatch.setattr(CarFormationParallelEnv, "__init__", forbidden)
    core = BatchedCore(2, n_robots=4, backend="numpy")
    assert isinstance(core.env_spec, EnvSpec)
    assert core.possible_agents == ["robot_1", "robot_2", "robot_3"]
    assert core.observation_space("robot_2") is core.single_observation_space
    with pytest.raises(ValueError, match="robot_9"):
        core.action_space("robot_9")
    obs, _ = core.reset(seeds=0)
    assert obs.shape == (2, 3, core.env_spec.layout.size)


def test_bad_backend_and_config_are_errors():
    with pytest.raises(ValueError, match="backend must be one of"):
        make_spec(backend="cuda")
    with pytest.raises(ValueError, match="config must be None"):
        spec_mod.make_config(3)
