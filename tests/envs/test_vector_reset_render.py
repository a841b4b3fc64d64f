"""The Gymnasium vector env: ``reset()`` returns per-env infos, ``render_mode="rgb_array"``
draws a frame per sub-environment (issue 13)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import carformation_env
from carformation_env.envs.vector import CarFormationVectorEnv

SMALL = {"n_robots": 3, "max_episode_steps": 4}


def test_reset_returns_per_env_infos():
    venv = CarFormationVectorEnv(3, **SMALL)
    _, info = venv.reset(seed=0)
    assert info["formation_mode"].tolist() == [0, 0, 0]  # arrowhead, index into mode_names
    assert info["_formation_mode"].tolist() == [True] * 3
    assert info["obs_clipped"].shape == (3,)
    assert info["agents"]["obs_clipped"].shape == (3, 2)
    par = carformation_env.parallel_env(**SMALL)
    _, pinfo = par.reset(seed=1)  # env 1 is seeded 0 + 1
    assert info["obs_clipped"][1] == pinfo["robot_1"]["obs_clipped"]
    assert venv.mode_names[info["formation_mode"][1]] == pinfo["robot_1"]["formation_mode"]


def test_partial_reset_infos_are_masked():
    venv = CarFormationVectorEnv(3, **SMALL)
    venv.reset(seed=0)
    _, info = venv.reset(options={"reset_mask": np.array([False, True, False])})
    assert info["_formation_mode"].tolist() == [False, True, False]
    assert info["_agents"].tolist() == [False, True, False]


def _drive(env, n):
    for _ in range(n):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))


def test_rgb_array_gives_a_frame_per_sub_env_equal_to_the_single_envs():
    venv = gym.make_vec("CarFormation-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        render_mode="rgb_array", perturbation={"position": 0.2}, **SMALL)
    venv.reset(seed=5)
    _drive(venv, 2)
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert all(f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # two different perturbed starts
    # the single env's frame without its trail: the same picture
    single = carformation_env.parallel_env(render_mode="rgb_array",
                                           perturbation={"position": 0.2}, **SMALL)
    single.reset(seed=6)
    for _ in range(2):
        single.step({a: np.zeros(2, dtype=np.float32) for a in single.agents})
    single._trail = None
    np.testing.assert_array_equal(frames[1], single.render())
    venv.close()


def test_render_modes_other_than_rgb_array_are_refused():
    with pytest.raises(ValueError, match="rgb_array"):
        CarFormationVectorEnv(2, render_mode="human")
    assert CarFormationVectorEnv(2).render() is None
    assert CarFormationVectorEnv.metadata["render_modes"] == ["rgb_array"]
