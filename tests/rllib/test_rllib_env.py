"""The RLlib adapter: render, the constructor's reset, the ``__all__`` flags, RLlib's checker."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="needs the rllib extra (its own virtualenv)")

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv  # noqa: E402
from ray.rllib.utils.pre_checks.env import check_multiagent_environments  # noqa: E402

import carformation_env  # noqa: E402
from carformation_env.envs.parallel import CarFormationParallelEnv  # noqa: E402
from carformation_env.envs.rllib import (  # noqa: E402
    CarFormationRLlibEnv,
    episode_end_flags,
    make_rllib_env,
)

KW = {"n_robots": 4, "max_episode_steps": 5}
FOLLOWERS = ["robot_1", "robot_2", "robot_3"]


def _zero(env):
    return {a: np.zeros(2, dtype=np.float32) for a in env.par_env.agents}


def test_render_takes_no_mode_argument():
    # RLlib's wrapper calls par_env.render(render_mode): a TypeError for a PettingZoo env
    with pytest.raises(TypeError):
        ParallelPettingZooEnv(carformation_env.parallel_env(**KW)).render()
    env = make_rllib_env(KW)
    assert env.render_mode is None
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None  # the env's own answer: no mode, no frame


def test_render_rgb_array_frame():
    pytest.importorskip("pygame", reason="rendering needs the render extra")
    env = make_rllib_env({**KW, "render_mode": "rgb_array"})
    frame = env.render()
    assert env.render_mode == "rgb_array"
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()


def test_agents_spaces_and_rllib_checker():
    env = make_rllib_env(KW)
    assert env.possible_agents == FOLLOWERS and env.agents == FOLLOWERS
    assert set(env.observation_space.spaces) == set(FOLLOWERS)
    assert set(env.action_space.spaces) == set(FOLLOWERS)
    check_multiagent_environments(env)


def test_seeded_reset_after_the_constructors_reset_is_a_fresh_envs_episode():
    env = make_rllib_env(KW)  # has already reset once, unseeded
    fresh = carformation_env.parallel_env(**KW)
    obs, _ = env.reset(seed=3)
    ref, _ = fresh.reset(seed=3)
    for _ in range(3):
        assert obs.keys() == ref.keys()
        for a in ref:
            np.testing.assert_array_equal(obs[a], ref[a])
        obs, *_ = env.step(_zero(env))
        ref, *_ = fresh.step({a: np.zeros(2, dtype=np.float32) for a in fresh.agents})


def test_truncation_at_the_step_limit_ends_the_episode():
    env = make_rllib_env(KW)
    env.reset(seed=0)
    for k in range(KW["max_episode_steps"]):
        _, rew, term, trunc, _ = env.step(_zero(env))
        assert set(rew) == set(FOLLOWERS)
        last = k == KW["max_episode_steps"] - 1
        assert trunc["__all__"] is last and term["__all__"] is False
    assert env.agents == []


class _MixedEnd(CarFormationParallelEnv):
    """At the step limit robot_1 reports terminated (not truncated), the others truncated."""

    def step(self, actions):
        obs, rew, term, trunc, info = super().step(actions)
        if not self.agents:
            term["robot_1"], trunc["robot_1"] = True, False
        return obs, rew, term, trunc, info


def test_some_terminate_others_truncate_ends_the_episode():
    def run(env):
        env.reset(seed=0)
        for _ in range(KW["max_episode_steps"]):
            _, _, term, trunc, _ = env.step(_zero(env))
        return term, trunc

    term, trunc = run(ParallelPettingZooEnv(_MixedEnd(**KW)))
    assert term["__all__"] is False and trunc["__all__"] is False  # RLlib's own wrapper
    term, trunc = run(CarFormationRLlibEnv(_MixedEnd(**KW)))
    assert term["robot_1"] and not trunc["robot_1"] and trunc["robot_2"]
    assert term["__all__"] is False and trunc["__all__"] is True


def test_episode_end_flags():
    assert episode_end_flags({"a": True}, {"a": False}, ["b"]) == (False, False)
    assert episode_end_flags({"a": True, "b": True}, {"a": False, "b": True}, []) == (True, False)
    assert episode_end_flags({"a": True, "b": False}, {"a": False, "b": True}, []) == (False, True)
    assert episode_end_flags({"a": False}, {"a": True}, []) == (False, True)


def test_env_and_kwargs_are_exclusive():
    with pytest.raises(TypeError):
        CarFormationRLlibEnv(carformation_env.parallel_env(**KW), n_robots=3)
    with pytest.raises(ValueError, match="unknown config key"):
        make_rllib_env({"n_robot": 4})
