"""The reward's terms (envs/rewards.py): each reported, bounded, and charged to what caused it."""

from __future__ import annotations

import math

import numpy as np
import pytest

import carformation_env
from carformation_env.actuators import saturate
from carformation_env.envs.config import EnvConfig, RewardWeights
from carformation_env.envs.rewards import REWARD_TERMS

LAG = {"actuator": {"lag_time_constant": 0.2}, "perturbation": {"position": 0.1},
       "max_episode_steps": 400}


def _zero(env):
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


def _run(env, seed, policy=_zero):
    obs, _ = env.reset(seed=seed)
    out = []
    while env.agents:
        obs, rew, _, _, info = env.step(policy(env))
        out.append((rew, info))
    return out


def test_terms_are_reported_and_sum_to_the_reward_and_the_formation_term_is_bounded():
    w = RewardWeights(formation=2.0, formation_cap=0.1, effort=0.1)
    env = carformation_env.parallel_env(rewards=w, **LAG)
    rng = np.random.default_rng(0)
    steps = _run(env, 3, lambda e: {a: rng.uniform(-1, 1, 2) for a in e.agents})
    capped = 0
    for rew, info in steps:
        for a, r in rew.items():
            i = info[a]
            assert r == pytest.approx(sum(i[f"reward_{t}"] for t in REWARD_TERMS), abs=1e-12)
            assert i["reward_formation"] == -2.0 * min(i["formation_error"], 0.1)
            assert i["reward_collision"] == -w.collision * i["collision"]
            assert i["reward_overlap"] == -w.overlap * i["body_overlap"]
            assert i["reward_effort"] < 0  # random actions cost effort
            capped += i["formation_error"] > 0.1
    assert capped > 0  # the bound acted


def test_defaults_make_a_collision_cost_more_than_the_worst_formation_step():
    w = RewardWeights()
    assert w.collision > w.formation * w.formation_cap and w.effort == 0.0
    assert w.residual_saturation == 0.0


@pytest.mark.parametrize("bad, match", [
    ({"formation_cap": 0.0}, "formation_cap"),
    ({"collision": -1.0}, "collision"),
])
def test_bad_weights_are_rejected(bad, match):
    with pytest.raises(ValueError, match=match):
        RewardWeights(**bad)


def test_the_old_saturation_key_is_an_unknown_key_that_lists_the_new_ones():
    with pytest.raises(ValueError, match="residual_saturation"):
        EnvConfig.from_kwargs(rewards={"saturation": 0.1})


def test_saturation_of_the_base_is_free_and_a_residual_that_saturates_is_charged():
    w = RewardWeights(residual_saturation=1.0)
    env = carformation_env.parallel_env(residual_base="saturated", rewards=w, **LAG)
    n_sat = 0
    for _, info in _run(env, 5):  # zero residual: the scripted command saturates, for free
        for i in info.values():
            n_sat += i["saturated"]
            assert not i["residual_saturated"] and i["reward_residual_saturation"] == 0.0
    assert n_sat > 100
    env = carformation_env.parallel_env(residual_base="saturated", residual_scale=1.0,
                                        rewards=w, **LAG)
    charged = sum(i["residual_saturated"] for _, info in _run(
        env, 5, lambda e: {a: np.ones(2) for a in e.agents}) for i in info.values())
    assert charged >= 50  # 100 of 2,800 robot-steps (102 before the blend speed limit)
    for _, info in _run(env, 5, lambda e: {a: np.ones(2) for a in e.agents})[:50]:
        for i in info.values():
            assert i["reward_residual_saturation"] == -1.0 * i["residual_saturated"]


def test_the_lagcomp_base_is_the_lead_compensation_and_k0_is_the_scripted_run():
    kw = dict(LAG, residual_scale=1.0)
    lc = carformation_env.parallel_env(residual_base="lagcomp", lagcomp_gain=3.0, **kw)
    ref = carformation_env.parallel_env(residual_base="saturated", **kw)
    lim = np.asarray(ref.scenario.actuator.limits)
    assert np.array_equal(lim, [1.0, 1.0])  # so that a residual of scale 1 is the same command

    def by_hand(e):  # k (sat(tau_s) - tau_applied), clipped to the limits, in float64
        res = 3.0 * (saturate(e.base_command, lim)[0] - e.world_state.applied)
        res = np.clip(res, -lim, lim)
        return {a: res[e.agent_name_mapping[a]] for a in e.agents}

    lc.reset(seed=2)
    ref.reset(seed=2)
    while lc.agents:
        _, r1, _, _, i1 = lc.step(_zero(lc))
        _, r2, _, _, i2 = ref.step(by_hand(ref))
        assert np.array_equal(lc.world_state.robots, ref.world_state.robots)
        assert r1 == r2
    k0 = carformation_env.parallel_env(residual_base="lagcomp", lagcomp_gain=0.0, **kw)
    scripted = carformation_env.parallel_env(**kw)
    k0.reset(seed=2)
    scripted.reset(seed=2)
    for _ in range(200):
        k0.step(_zero(k0))
        scripted.step(_zero(scripted))
        assert np.array_equal(k0.world_state.robots, scripted.world_state.robots)


@pytest.mark.parametrize("bad", [-1.0, math.inf, True, "3"])
def test_lagcomp_gain_is_checked(bad):
    with pytest.raises(ValueError, match="lagcomp_gain"):
        EnvConfig.from_kwargs(lagcomp_gain=bad)
