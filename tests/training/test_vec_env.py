"""The parameter-sharing VecEnv: slots, seeding, truncation, termination, statistics."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

import carformation_env
from training.vec_env import ParallelVecEnv, make_vec_env

# Random obstacles and an initial perturbation make the seed matter.
SEEDED = dict(n_robots=3, obstacles=[], perturbation={"position": 0.2, "heading": 0.1},
              random_obstacles={"count": 2, "region": [3.0, 8.0, -2.0, 2.0]},
              max_episode_steps=5)


def _rollout(venv, n_steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    out = [venv.reset()]
    for _ in range(n_steps):
        a = rng.uniform(-1, 1, size=(venv.num_envs, 2)).astype(np.float32)
        obs, rew, done, infos = venv.step(a)
        out += [obs, rew, done]
    return out


def test_slot_layout_and_spaces():
    venv = make_vec_env(2, dict(n_robots=4, obstacles=[]))
    assert venv.agents_per_env == 3 and venv.num_envs == 6
    assert venv.slot(1, "robot_2") == 4
    obs = venv.reset()
    assert obs.shape == (6, *venv.observation_space.shape) and obs.dtype == np.float32
    env = venv.envs[0]
    assert venv.observation_space == env.observation_space("robot_1")


def test_two_seeded_runs_identical_and_seed_matters():
    runs = []
    for seed in (3, 3, 4):
        venv = make_vec_env(2, SEEDED)
        venv.seed(seed)
        runs.append(_rollout(venv, 12))  # crosses two episode boundaries (5 steps each)
    for a, b in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(runs[0][0], runs[2][0])


def test_env_k_is_seeded_with_seed_plus_k():
    venv = make_vec_env(3, SEEDED)
    assert venv.seed(10) == [10, 10, 11, 11, 12, 12]
    obs = venv.reset()
    for k in range(3):
        ref = carformation_env.parallel_env(**SEEDED)
        ref_obs, _ = ref.reset(seed=10 + k)
        np.testing.assert_array_equal(obs[2 * k], ref_obs["robot_1"])
        np.testing.assert_array_equal(obs[2 * k + 1], ref_obs["robot_2"])
    # a second reset() without seed() continues the generators: different placements
    assert not np.array_equal(venv.reset(), obs)


def test_truncation_flags_terminal_observation_and_autoreset():
    venv = make_vec_env(1, SEEDED)
    venv.seed(7)
    venv.reset()
    ref = carformation_env.parallel_env(**SEEDED)
    ref.reset(seed=7)
    zero = np.zeros((2, 2), dtype=np.float32)
    for t in range(1, 6):
        obs, rew, done, infos = venv.step(zero)
        ref_obs, ref_rew, _, ref_trunc, _ = ref.step({a: zero[0] for a in ref.agents})
        if t < 5:
            assert not done.any()
            assert all("TimeLimit.truncated" not in i and "terminal_observation" not in i
                       for i in infos)
            np.testing.assert_array_equal(obs[0], ref_obs["robot_1"])
    assert done.all() and all(ref_trunc.values())
    for j, a in enumerate(("robot_1", "robot_2")):
        assert infos[j]["TimeLimit.truncated"] is True
        np.testing.assert_array_equal(infos[j]["terminal_observation"], ref_obs[a])
        assert infos[j]["episode"]["l"] == 5
    # the returned observation starts the next episode: the env's generator, continued
    ref_next, _ = ref.reset()
    np.testing.assert_array_equal(obs[0], ref_next["robot_1"])
    np.testing.assert_array_equal(obs[1], ref_next["robot_2"])


def test_agent_terminated_mid_episode_ends_env_for_all_slots():
    # robot_1 starts 0.15 m from an obstacle (< R_o): collides on the first step, terminated
    kw = dict(n_robots=3, obstacles=[{"position": [-1.13, 1.58], "radius": 0.3}],
              terminate_on_collision=True, max_episode_steps=50)
    venv = make_vec_env(2, kw)
    venv.seed(0)
    first = venv.reset()
    obs, rew, done, infos = venv.step(np.zeros((4, 2), dtype=np.float32))
    assert done.all()
    assert infos[0]["collision"] and infos[0]["TimeLimit.truncated"] is False
    assert not infos[1]["collision"] and infos[1]["TimeLimit.truncated"] is True
    assert rew[0] < rew[1]  # the collision penalty
    for i in infos:
        assert "terminal_observation" in i and i["episode"]["l"] == 1
    np.testing.assert_array_equal(obs, first)  # auto-reset (no randomness in this scenario)
    assert all(len(e.agents) == 2 for e in venv.envs)


def test_episode_statistics_match_vecmonitor_and_reward_sums():
    venv = VecMonitor(make_vec_env(2, SEEDED, monitor=False))
    venv.seed(1)
    venv.reset()
    rng = np.random.default_rng(0)
    sums = np.zeros(venv.num_envs)
    seen = 0
    for _ in range(10):
        obs, rew, done, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)))
        sums += rew
        for s in np.flatnonzero(done):
            assert infos[s]["episode"]["r"] == pytest.approx(sums[s], rel=1e-5)
            assert infos[s]["episode"]["l"] == 5
            sums[s] = 0.0
            seen += 1
    assert seen == 2 * venv.num_envs


def test_adapter_episode_info_is_raw_under_vecnormalize():
    inner = make_vec_env(1, SEEDED)
    venv = VecNormalize(inner, norm_obs=True, norm_reward=True)
    venv.seed(2)
    venv.reset()
    raw = np.zeros(inner.num_envs)
    for _ in range(5):
        _, _, done, infos = venv.step(np.full((2, 2), 0.3, dtype=np.float32))
        raw += venv.get_original_reward()
    assert done.all()
    for s in range(2):
        assert infos[s]["episode"]["r"] == pytest.approx(raw[s], rel=1e-5)


def test_attr_method_wrapper_and_render():
    pytest.importorskip("pygame")
    venv = make_vec_env(2, dict(n_robots=3, obstacles=[], max_episode_steps=3),
                        render_mode="rgb_array")
    venv.reset()
    assert venv.get_attr("n_robots") == [3, 3, 3, 3]
    venv.set_attr("tag", "x", indices=[2, 3])
    assert not hasattr(venv.envs[0], "tag") and venv.envs[1].tag == "x"
    assert venv.env_method("observation_space", "robot_1", indices=[0, 1])[0] is \
        venv.envs[0].observation_space("robot_1")
    assert venv.env_is_wrapped(Monitor) == [True] * 4
    assert ParallelVecEnv([lambda: carformation_env.parallel_env(n_robots=2)],
                          monitor=False).env_is_wrapped(Monitor) == [False]
    frame = venv.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    venv.close()


def test_unknown_backend_is_an_error():
    with pytest.raises(ValueError, match="backend"):
        make_vec_env(1, {}, backend="nope")


@pytest.mark.parametrize("backend", ["python", "batched"])
def test_variants_are_their_parts_side_by_side(backend):
    variants = [{"actuator": {"lag_time_constant": 0.3}}, {"n_robots": 3, "obstacles": [
        {"position": [4.0, 0.5], "radius": 0.3}]}]
    venv = make_vec_env(2, SEEDED, backend=backend, variants=variants)
    assert venv.num_envs == 8 and venv.agents_per_env == 2
    assert venv.seed(7) == [7, 7, 8, 8, 9, 9, 10, 10]
    parts = [make_vec_env(2, {**SEEDED, **v}, backend=backend) for v in variants]
    for k, p in enumerate(parts):
        p.seed(7 + 2 * k)
    np.testing.assert_array_equal(venv.reset(), np.concatenate([p.reset() for p in parts]))
    rng = np.random.default_rng(0)
    for _ in range(12):  # crosses two episode boundaries (5 steps each)
        a = rng.uniform(-1, 1, size=(8, 2)).astype(np.float32)
        whole = venv.step(a)
        pieces = [parts[0].step(a[:4]), parts[1].step(a[4:])]
        for i in range(3):  # observations, rewards, dones
            np.testing.assert_array_equal(whole[i], np.concatenate([q[i] for q in pieces]))
        infos = pieces[0][3] + pieces[1][3]
        assert [i.get("TimeLimit.truncated") for i in whole[3]] == [
            i.get("TimeLimit.truncated") for i in infos]
    # the variants are different worlds, and the slot -> variant map is right
    lags = [s.actuator.lag_time_constant for s in venv.get_attr("scenario", [0, 3, 4, 7])]
    assert lags == [0.3, 0.3, 0.1, 0.1]
    assert venv.get_attr("scenario", 5)[0].obstacles[0].radius == 0.3
    assert venv.env_is_wrapped(Monitor) == [True] * 8


def test_variants_must_share_spaces():
    with pytest.raises(ValueError, match="same observation and action spaces"):
        make_vec_env(1, SEEDED, variants=[{}, {"n_obstacles_observed": 1}])
    with pytest.raises(ValueError, match="variants"):
        make_vec_env(1, SEEDED, variants=[])


@pytest.mark.parametrize("backend", ["python", "batched"])
def test_staggered_resets_cut_each_first_episode_once_and_keep_the_trajectories(backend):
    from training.vec_env import first_episode_lengths, make_vec_env

    kw = dict(n_robots=3, max_episode_steps=12)
    st = make_vec_env(3, kw, seed=4, backend=backend, stagger=True)
    plain = make_vec_env(3, kw, seed=4, backend=backend)
    lengths = first_episode_lengths([4, 5, 6], 12)
    assert ((1 <= lengths) & (lengths <= 12)).all() and len(set(lengths.tolist())) > 1
    o1, o2 = st.reset(), plain.reset()
    np.testing.assert_array_equal(o1, o2)
    ends: dict[int, list[int]] = {k: [] for k in range(3)}
    for t in range(1, 31):
        a = np.zeros((st.num_envs, 2), np.float32)
        o1, _, d1, i1 = st.step(a)
        o2, _, d2, _ = plain.step(a)
        for k in range(3):
            if d1[2 * k]:
                ends[k].append(t)
                assert i1[2 * k]["TimeLimit.truncated"] and i1[2 * k]["episode"]["l"] > 0
        if t <= lengths.min():  # before the first cut both run the same episodes
            np.testing.assert_array_equal(o1, o2)
    for k in range(3):  # the first episode is cut at L_k, the later ones are full length
        assert ends[k][0] == lengths[k]
        assert all(b - a == 12 for a, b in zip(ends[k], ends[k][1:], strict=False))
