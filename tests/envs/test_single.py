"""The single-agent Gymnasium view: registration, checkers, RecordVideo."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import carformation_env  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("mode", ["residual", "torque", "acceleration"])
def test_gymnasium_check_env(mode):
    env = gym.make("CarFormation-v0", action_mode=mode)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_sb3_check_env():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("CarFormation-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env.unwrapped, warn=True)
    # our action space is the symmetric, normalised Box SB3 asks for
    assert not [w for w in caught if "action space" in str(w.message).lower()]


def test_step_limit_is_the_scenarios_and_joint_spaces():
    env = gym.make("CarFormation-v0", n_robots=4)
    # no TimeLimit from the spec: the env's own limit, the scenario's duration / dt
    assert env.spec.max_episode_steps is None
    assert env.unwrapped.config.episode_steps == 1400
    longer = gym.make("CarFormation-v0", duration=100.0)
    assert longer.unwrapped.config.episode_steps == 2000
    w = longer
    while w is not w.unwrapped:
        assert not isinstance(w, gym.wrappers.TimeLimit)
        w = w.env
    assert env.action_space.shape == (6,)
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    obs, r, term, trunc, info = env.step(np.zeros(6, dtype=np.float32))
    assert isinstance(r, float) and not term and not trunc
    assert set(info["agents"]) == {"robot_1", "robot_2", "robot_3"}


def test_truncates_at_the_step_limit():
    env = gym.make("CarFormation-v0", max_episode_steps=5)
    env.reset(seed=0)
    for _ in range(5):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        assert not term
    assert trunc


def test_make_by_module_path_in_a_fresh_interpreter():
    code = (
        "import gymnasium as gym, json, os, pettingzoo\n"
        "before = dict(os.environ)  # (pettingzoo itself sets two SDL/pygame variables)\n"
        "env = gym.make('carformation_env:CarFormation-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(json.dumps({'shape': list(obs.shape), 'env_same': dict(os.environ) == before}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["shape"][0] > 0 and res["env_same"]


def test_import_prints_nothing_and_sets_no_environment_variable():
    # pettingzoo's own import sets PYGAME_HIDE_SUPPORT_PROMPT and SDL_AUDIODRIVER; ours adds none
    code = ("import os, gymnasium, pettingzoo; before = dict(os.environ); "
            "import carformation_env; assert dict(os.environ) == before")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""


def test_bad_action_shape():
    env = gym.make("CarFormation-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(env.action_space.shape, np.nan))


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gym.make("CarFormation-v0", render_mode="rgb_array", max_episode_steps=10)
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda e: True,
                      disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000
