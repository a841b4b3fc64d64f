"""The AEC conversion passes PettingZoo's API, seed and render tests."""

from __future__ import annotations

import numpy as np
from pettingzoo.test import api_test, render_test, seed_test

import carformation_env


def test_aec_api():
    api_test(carformation_env.env(max_episode_steps=40), num_cycles=60)


def test_aec_seed():
    seed_test(lambda: carformation_env.env(max_episode_steps=40), num_cycles=30)


def test_aec_render():
    render_test(lambda render_mode=None: carformation_env.env(
        render_mode=render_mode, max_episode_steps=5))


def test_aec_matches_parallel():
    aec = carformation_env.env(max_episode_steps=20)
    par = carformation_env.parallel_env(max_episode_steps=20)
    aec.reset(seed=1)
    par.reset(seed=1)
    act = np.array([0.3, -0.2], dtype=np.float32)
    for _ in range(5):
        for _agent in list(aec.agents):
            aec.step(act)
        par.step({a: act for a in par.agents})
    assert np.array_equal(aec.unwrapped._world.robots, par._world.robots)
