"""Gymnasium VectorEnv and SB3 VecEnv on the batched core: make_vec, seeding, autoreset,
and the SB3 adapter's semantics (equal to training/vec_env.py's python backend)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import carformation_env  # noqa: F401 - registers CarFormation-v0
from carformation_env.envs.vector import CarFormationVectorEnv
from tests.tolerance import RUN_ATOL, RUN_RTOL, assert_close

KW = dict(n_robots=3, obstacles=[], perturbation={"position": 0.2, "heading": 0.1},
          random_obstacles={"count": 2, "region": [3.0, 8.0, -2.0, 2.0]})


def test_make_vec_vector_entry_point_spaces_and_time_limit():
    venv = gymnasium.make_vec("CarFormation-v0", num_envs=3,
                              vectorization_mode="vector_entry_point", n_robots=4)
    base = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    assert isinstance(base, CarFormationVectorEnv) and venv.num_envs == 3
    single = gymnasium.make("CarFormation-v0", n_robots=4)
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space.shape == (3, *single.observation_space.shape)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert base.core.config.episode_steps == 1400  # the spec's max_episode_steps
    obs, info = venv.reset(seed=0)
    assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
    venv.close()


def _single_runs(kw, seeds, actions):
    out = []
    for k, s in enumerate(seeds):
        env = gymnasium.make("CarFormation-v0", **kw)
        o, _ = env.reset(seed=s)
        traj = [(o, 0.0, False, False)]
        for a in actions:
            o, r, te, tr, info = env.step(a[k])
            traj.append((o, r, te, tr))
            if te or tr:
                o, _ = env.reset()
                traj.append((o, None, None, None))  # the reset observation
        out.append(traj)
    return out


def test_next_step_autoreset_equals_single_envs():
    kw = dict(KW, max_episode_steps=4)
    venv = CarFormationVectorEnv(2, **kw)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (9, 2, 4)).astype(np.float32)
    ref = _single_runs(kw, [5, 6], actions[:4])
    obs, _ = venv.reset(seed=5)
    for k in range(2):
        np.testing.assert_array_equal(obs[k], ref[k][0][0])
    for t in range(4):
        obs, rew, term, trunc, info = venv.step(actions[t])
        for k in range(2):
            o, r, te, tr = ref[k][t + 1]  # a batch and single envs: equal to tolerance
            assert_close(obs[k], o, RUN_RTOL, RUN_ATOL, "obs")
            assert_close(rew[k], r, RUN_RTOL, RUN_ATOL, "reward")
            assert term[k] == te and trunc[k] == tr
    assert trunc.all()
    obs, rew, term, trunc, _ = venv.step(actions[4])  # NEXT_STEP: the reset step
    assert np.all(rew == 0) and not term.any() and not trunc.any()
    for k in range(2):
        np.testing.assert_array_equal(obs[k], ref[k][5][0])


def test_same_step_autoreset_and_reset_mask():
    kw = dict(KW, max_episode_steps=3)
    venv = CarFormationVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert CarFormationVectorEnv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    venv.reset(seed=1)
    for _ in range(3):
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 4), np.float32))
    assert trunc.all() and info["_final_obs"].all()
    assert not np.array_equal(info["final_obs"], obs)  # obs is the next episode's first
    first = obs.copy()
    obs, _ = venv.reset(options={"reset_mask": np.array([False, True])})
    np.testing.assert_array_equal(obs[0], first[0])
    assert not np.array_equal(obs[1], first[1])  # env 1's generator continued


def test_vector_env_leaves_the_global_rng_alone_and_seeding_reproduces():
    np.random.seed(0)  # noqa: NPY002 - the legacy global RNG is what we check
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a = CarFormationVectorEnv(3, **KW).reset(seed=9)[0]
    b = CarFormationVectorEnv(3, **KW).reset(seed=9)[0]
    c = CarFormationVectorEnv(3, **KW).reset(seed=[9, 10, 11])[0]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


# ------------------------------------------------------------------------------ SB3
sb3 = pytest.importorskip("stable_baselines3")


def _python_and_batched(n_envs, kw, seed):
    from training.vec_env import BACKENDS, make_vec_env

    py = make_vec_env(n_envs, kw, seed=seed)
    bt = BACKENDS["batched"](n_envs, dict(kw), seed, None, True)
    return py, bt


@pytest.mark.parametrize("terminate", [False, True, "saturated"])
def test_sb3_vecenv_equals_the_python_backend(terminate):
    kw = dict(KW, max_episode_steps=5)
    if terminate == "saturated":  # residual on the saturated base, lag 0.2 s: mostly saturated
        kw = dict(kw, residual_base="saturated", actuator={"lag_time_constant": 0.2})
    elif terminate:  # robot_1 starts 0.15 m from an obstacle (< R_o): terminated on the first step
        kw = dict(n_robots=3, obstacles=[{"position": [-1.13, 1.58], "radius": 0.3}],
                  terminate_on_collision=True, max_episode_steps=50)
    py, bt = _python_and_batched(2, kw, 3)
    assert bt.num_envs == py.num_envs == 4 and bt.agents_per_env == py.agents_per_env
    assert bt.observation_space == py.observation_space
    assert bt.action_space == py.action_space
    np.testing.assert_array_equal(bt.reset(), py.reset())
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = rng.uniform(-1, 1, (4, 2)).astype(np.float32)
        o1, r1, d1, i1 = py.step(a)
        o2, r2, d2, i2 = bt.step(a)
        # single envs against the batched core: equal to the run tolerances
        assert_close(o1, o2, RUN_RTOL, RUN_ATOL, "obs")
        assert_close(r1, r2, RUN_RTOL, RUN_ATOL, "reward")
        np.testing.assert_array_equal(d1, d2)
        assert r2.dtype == np.float32 and d2.dtype == bool and len(i2) == 4
        for s in np.flatnonzero(d1):
            for key in ("TimeLimit.truncated", "collision", "formation_error"):
                assert_close(i1[s][key], i2[s][key], RUN_RTOL, RUN_ATOL, key)
            assert_close(i1[s]["terminal_observation"], i2[s]["terminal_observation"],
                         RUN_RTOL, RUN_ATOL, "terminal_observation")
            assert_close(i1[s]["episode"]["r"], i2[s]["episode"]["r"], RUN_RTOL, RUN_ATOL)
            assert i1[s]["episode"]["l"] == i2[s]["episode"]["l"]
    assert bt.seed(10) == [10, 10, 11, 11]


def test_sb3_vecenv_under_vecnormalize_and_monitor_flags():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import VecNormalize

    from training.vec_env import BatchedVecEnv

    inner = BatchedVecEnv(2, dict(KW, max_episode_steps=4))
    assert inner.env_is_wrapped(Monitor) == [True] * 4
    assert inner.get_attr("n_robots") == [3] * 4
    venv = VecNormalize(inner)
    venv.seed(0)
    venv.reset()
    for _ in range(4):
        _, _, done, infos = venv.step(np.zeros((4, 2), np.float32))
    assert done.all() and all("episode" in i for i in infos)
    full = BatchedVecEnv(1, dict(KW, max_episode_steps=4), full_info=True)
    full.reset()
    _, _, _, infos = full.step(np.zeros((2, 2), np.float32))
    assert "formation_error" in infos[0] and inner.last_infos["collision"].shape == (2, 2)


def test_make_vec_does_not_import_sb3_or_torch():
    import subprocess
    import sys

    code = ("import sys, gymnasium as gym, carformation_env\n"
            "v = gym.make_vec('CarFormation-v0', num_envs=2, "
            "vectorization_mode='vector_entry_point', n_robots=3)\n"
            "v.reset(seed=0)\n"
            "print(sorted(m for m in ('stable_baselines3', 'torch') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_the_library_does_not_import_sb3():
    import subprocess
    import sys

    code = ("import sys, carformation_env.envs.vector, carformation_env.envs.parallel\n"
            "print(sorted(m for m in ('stable_baselines3', 'torch') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_vector_rewards_and_mean_errors_equal_single_envs():
    # 65 robots: 64 agents, where a sequential sum and numpy's pairwise one differ; a batch
    # and single envs are different code paths: equal to the run tolerances
    kw = dict(n_robots=65, random_obstacles={"count": 3}, max_episode_steps=50)
    B = 2
    v = gymnasium.make_vec("CarFormation-v0", num_envs=B,
                           vectorization_mode="vector_entry_point", **kw)
    singles = [gymnasium.make("CarFormation-v0", **kw) for _ in range(B)]
    v.reset(seed=10)
    for k, s in enumerate(singles):
        s.reset(seed=10 + k)
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = rng.uniform(-1, 1, (B,) + singles[0].action_space.shape).astype(np.float32)
        _, rv, _, _, iv = v.step(a)
        for k, s in enumerate(singles):
            _, r, _, _, i = s.step(a[k])
            assert_close(r, rv[k], RUN_RTOL, RUN_ATOL, "reward")
            assert_close(i["formation_error"], iv["formation_error"][k], RUN_RTOL, RUN_ATOL)
