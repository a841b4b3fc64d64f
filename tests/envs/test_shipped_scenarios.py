"""Every scenario file shipped in carformation_env/scenarios loads and runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import carformation_env
from carformation_env.envs.config import EnvConfig
from carformation_env.scenario import paper_scenario

SHIPPED = sorted((Path(carformation_env.__file__).parent / "scenarios").glob("*.yaml"))


def test_there_are_shipped_scenarios():
    assert {p.stem for p in SHIPPED} >= {"paper", "open_field", "random_obstacles", "crossing",
                                      "walls"}


def test_paper_file_is_the_paper_scenario():
    assert EnvConfig.from_file("paper").scenario == paper_scenario()
    assert EnvConfig().scenario == paper_scenario()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenario_runs_scripted_without_collision(path):
    env = carformation_env.parallel_env(config=path, max_episode_steps=80)
    obs, _ = env.reset(seed=0)
    assert env.scenario.name == path.stem
    while env.agents:
        obs, _, _, _, info = env.step({a: np.zeros(2) for a in env.agents})
        assert not any(i["collision"] for i in info.values())
        assert all(env.observation_space(a).contains(o) for a, o in obs.items())
