"""Issue 16: the default reward's episode returns rank fixed policies (scripted, lagcomp with
k = 1, 1.5, 3, 5, a low-pass residual) as the evaluation's mean RMS formation error does."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import reward_ranking as rr
from baselines.evaluate import SUITES

ENTRIES = {e["name"]: e for e in SUITES["default"]}


@pytest.mark.parametrize("name", ["paper", "lag_0.2", "lag_0.3"])
def test_returns_rank_fixed_policies_as_the_mean_rms_error(name):
    res = rr.run_scenario(ENTRIES[name], seeds=range(6))
    bad, total = rr.discordant_pairs(res, margin=0.10)
    assert total >= 5  # the policies differ enough to be ranked
    assert bad == [], bad
    rms = {p: np.mean(v["rms"]) for p, v in res["policies"].items()}
    assert rms["lowpass:0.5"] > rms["scripted"]  # the low-pass residual is worse, and ranked so


def test_lagcomp_from_the_observation_is_the_envs_lagcomp_base():
    import carformation_env

    kw = dict(actuator={"lag_time_constant": 0.2}, max_episode_steps=200, residual_scale=1.0)
    env = carformation_env.parallel_env(residual_base="saturated", **kw)
    ref = carformation_env.parallel_env(residual_base="lagcomp", lagcomp_gain=3.0, **kw)
    obs, _ = env.reset(seed=0)
    ref.reset(seed=0)
    sl = env.env_spec.layout.slices()
    while env.agents:
        a = {k: rr.policy_actions("lagcomp:3", o, sl) for k, o in obs.items()}
        obs, *_ = env.step(a)
        ref.step({k: np.zeros(2) for k in ref.agents})
        # the observation is float32: the two agree to its rounding, not bit for bit
        np.testing.assert_allclose(env.world_state.robots, ref.world_state.robots, atol=1e-4)


def test_discordant_pairs_count_only_resolved_pairs_without_a_collision_trade_off():
    def pol(rms, ret, collision=0.0):
        return {"rms": list(rms), "return": [ret] * len(rms),
                "terms": {"collision": [collision] * len(rms), "overlap": [0.0] * len(rms)}}

    good, bad = [1.0, 1.1, 0.9, 1.0], [2.0, 2.1, 1.9, 2.0]
    res = {"policies": {"a": pol(good, -100.0), "b": pol(bad, -50.0)}}
    assert rr.discordant_pairs(res) == ([("a", "b")], 1)  # lower error, lower return
    res = {"policies": {"a": pol(good, -50.0), "b": pol(bad, -200.0, collision=-30.0)}}
    assert rr.discordant_pairs(res) == ([], 1)  # ordered as the error (the better: no collision)
    res = {"policies": {"a": pol(good, -100.0, collision=-30.0), "b": pol(bad, -50.0)}}
    assert rr.discordant_pairs(res) == ([], 0)  # lower error but more collisions: a trade-off
    noisy = {"policies": {"a": pol([1.0, 3.0, 1.0, 3.0], -100.0), "b": pol([2.2, 2.0, 2.2, 2.0],
                                                                              -50.0)}}
    assert rr.discordant_pairs(noisy) == ([], 0)  # 2.0 vs 2.1: not 10 % apart
