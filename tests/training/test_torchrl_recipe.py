"""The TorchRL recipe: PettingZooWrapper over the ParallelEnv, a short rollout (skip without
torchrl)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl.envs.libs.pettingzoo", reason="needs the torchrl extra")

import carformation_env  # noqa: E402
from training.torchrl_recipe import INFO_KEYS, NumericInfos, main, make_torchrl_env  # noqa: E402

KW = {"n_robots": 4, "max_episode_steps": 10}
N_FOLLOWERS = 3


def _zero_policy(env):
    spec = env.full_action_spec["robot", "action"]

    def policy(td):
        td["robot", "action"] = torch.zeros(spec.shape, dtype=spec.dtype)
        return td

    return policy


@pytest.fixture(scope="module")
def env():
    e = make_torchrl_env(KW, seed=0)
    yield e
    e.close()


def test_specs_group_all_followers(env):
    from torchrl.envs.utils import check_env_specs

    assert env.group_map == {"robot": ["robot_1", "robot_2", "robot_3"]}
    ref = carformation_env.parallel_env(**KW)
    d_obs = ref.observation_space("robot_1").shape[0]
    assert env.observation_spec["robot", "observation"].shape == (N_FOLLOWERS, d_obs)
    assert env.full_action_spec["robot", "action"].shape == (N_FOLLOWERS, 2)
    assert env.observation_spec["state"].shape == ref.state_space.shape
    check_env_specs(env, seed=0)


def test_rollout_shapes_finite_rewards_and_auto_reset(env):
    steps = 25
    td = env.rollout(steps, policy=_zero_policy(env), break_when_any_done=False)
    assert td.batch_size == (steps,)
    assert td["robot", "observation"].shape[:2] == (steps, N_FOLLOWERS)
    assert td["robot", "action"].shape == (steps, N_FOLLOWERS, 2)
    reward = td["next", "robot", "reward"]
    assert reward.shape == (steps, N_FOLLOWERS, 1)
    assert torch.isfinite(reward).all() and (reward <= 0).all()
    assert torch.isfinite(td["next", "robot", "observation"]).all()
    assert set(td["next", "robot", "info"].keys()) == set(INFO_KEYS)
    # 10-step episodes: truncated (not terminated) at steps 10 and 20, then reset
    done = td["next", "done"].squeeze(-1)
    assert done.nonzero().squeeze(-1).tolist() == [9, 19]
    assert td["next", "truncated"].squeeze(-1)[[9, 19]].all()
    assert not td["next", "terminated"].any()


def test_zero_rollout_is_the_envs_zero_action_run():
    env = make_torchrl_env({**KW, "action_mode": "residual"}, seed=5)
    td = env.rollout(8, policy=_zero_policy(env), break_when_any_done=False)
    ref = carformation_env.parallel_env(**KW, action_mode="residual")
    obs, _ = ref.reset(seed=5)
    for t in range(8):
        np.testing.assert_allclose(td["robot", "observation"][t].numpy(),
                                   np.stack([obs[a] for a in ref.possible_agents]), rtol=0,
                                   atol=0)
        obs, rew, *_ = ref.step({a: np.zeros(2, dtype=np.float32) for a in ref.agents})
        np.testing.assert_allclose(td["next", "robot", "reward"][t, :, 0].numpy(),
                                   [rew[a] for a in ref.possible_agents], rtol=1e-6)
    env.close()


def test_numeric_infos_same_keys_at_reset_and_step():
    env = NumericInfos(carformation_env.parallel_env(**KW))
    _, infos = env.reset(seed=0)
    assert all(set(i) == set(INFO_KEYS) for i in infos.values())
    _, _, _, _, infos2 = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    for a in infos:
        assert {k: type(v) for k, v in infos[a].items()} == \
            {k: type(v) for k, v in infos2[a].items()}
    with pytest.raises(ValueError, match="formation_mode"):
        NumericInfos(carformation_env.parallel_env(**KW), ("formation_mode",))


def test_terminate_on_collision_uses_a_mask():
    env = make_torchrl_env({**KW, "terminate_on_collision": True}, seed=0)
    td = env.reset()
    assert td["robot", "mask"].shape == (N_FOLLOWERS,) and td["robot", "mask"].all()
    env.close()


def test_cli(capsys):
    assert main(["--steps", "5", "--n-robots", "3"]) == 0
    out = capsys.readouterr().out
    assert "reward (5, 2, 1)" in out and "finite True" in out
