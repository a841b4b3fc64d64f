"""``env.observation_layout``: the observation's entries as named, read-only slices (issue 13)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import carformation_env
from carformation_env.envs.vector import CarFormationVectorEnv

SMALL = {"n_robots": 4, "max_episode_steps": 5}


def _check(layout, entries, size):
    assert list(layout) == [name for name, _ in entries]  # from the layout object, in order
    assert [layout[n].stop - layout[n].start for n, _ in entries] == [w for _, w in entries]
    bounds = [(s.start, s.stop) for s in layout.values()]
    assert bounds[0][0] == 0 and bounds[-1][1] == size
    assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:], strict=False))  # contiguous
    with pytest.raises(TypeError):
        layout["speed"] = slice(0, 2)  # read-only


@pytest.mark.parametrize("mode", ["residual", "torque"])
def test_parallel_env_layout_names_every_entry(mode):
    env = carformation_env.parallel_env(action_mode=mode, **SMALL)
    layout = env.observation_layout
    _check(layout, env.env_spec.layout.entries, env.observation_space("robot_1").shape[0])
    assert ("base_command" in layout) == (mode == "residual")
    obs, _ = env.reset(seed=0)
    o = obs["robot_1"]
    assert o[layout["mode"]].tolist() == [1.0, 0.0, 0.0]  # starts in arrowhead
    assert o[layout["obstacles"]].shape == (6 * env.config.n_obstacles_observed,)
    assert o[layout["speed"]][0] == pytest.approx(0.5, abs=1e-6)  # the path speed


def test_layout_follows_the_config():
    env = carformation_env.parallel_env(n_obstacles_observed=0, n_robots_observed=2, **SMALL)
    layout = env.observation_layout
    assert "obstacles" not in layout and layout["robots"].stop - layout["robots"].start == 12


def test_gymnasium_and_vector_envs_publish_the_per_agent_layout():
    par = carformation_env.parallel_env(**SMALL)
    g = gym.make("CarFormation-v0", **SMALL)
    assert dict(g.unwrapped.observation_layout) == dict(par.observation_layout)
    d = par.observation_space("robot_1").shape[0]
    obs, _ = g.reset(seed=0)
    pobs, _ = par.reset(seed=0)
    k = 1  # robot_2's block
    s = g.unwrapped.observation_layout["slot_position"]
    np.testing.assert_array_equal(obs[k * d:(k + 1) * d][s], pobs["robot_2"][s])
    v = CarFormationVectorEnv(2, **SMALL)
    assert dict(v.observation_layout) == dict(par.observation_layout)
    v2 = gym.make_vec("CarFormation-v0", num_envs=2, vectorization_mode="vector_entry_point",
                      **SMALL)
    assert dict(v2.unwrapped.observation_layout) == dict(par.observation_layout)
