"""The batched core equals B independent environments (world and env level), and the sparse
neighbour path equals the dense one, to the tolerances of :mod:`tests.tolerance`."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import carformation_env
from carformation_env import batched, world
from carformation_env.envs.vector import INFO_KEYS, BatchedCore
from carformation_env.params import VehicleParams
from carformation_env.scenario import (
    PerturbationSpec,
    RandomObstacleSpec,
    SensorNoiseSpec,
    paper_scenario,
)
from tests.tolerance import RUN_ATOL, RUN_RTOL, STEP_ATOL, STEP_RTOL, assert_close

# Random (moving) obstacles and a perturbation make every environment different; the blend,
# the switching and the field all act within the first 120 steps.
SCEN = paper_scenario(perturbation=PerturbationSpec(0.2, 0.1),
                      random_obstacles=RandomObstacleSpec(count=2, region=(2, 8, -2, 2),
                                                          speed_range=(0.0, 0.3)))
# The same with model mismatch (true M, I +30% of what the controller assumes) and sensor noise
# drawn from each environment's generator.
NOISY = SCEN.replace(vehicle=VehicleParams(mass=7.8, inertia=0.0845),
                     controller_vehicle=VehicleParams(),
                     sensor_noise=SensorNoiseSpec(0.02, 0.02, 0.0175, 0.05))
_NOISY_KW = dict(vehicle={"mass": 7.8, "inertia": 0.0845}, controller_vehicle={},
                 sensor_noise={"position": 0.02, "velocity": 0.02, "heading": 0.0175,
                               "acceleration": 0.05})


def _close_state(a: world.WorldState, b: world.WorldState, rtol=STEP_RTOL, atol=STEP_ATOL):
    for name in world.WorldState._fields:
        x, y = getattr(a, name), getattr(b, name)
        assert type(x) is type(y) or isinstance(x, np.ndarray) or name == "lag", name
        assert_close(x, y, rtol, atol, name)


def _step_from(state, sc, rng):
    """The scripted command and one step from ``state``."""
    cmd, ci = world.scripted_command(state, sc, rng=rng)
    new, si = world.step(state, cmd, sc, ci)
    return cmd, new, si


def _check_step_against_singles(before, sc, rngs, cmd, after, si):
    """Each environment of a batch step equals the single step from the same state (with a
    copy of its generator as it was before the step) to 1e-9 relative."""
    for b in range(before.robots.shape[0]):
        c1, s1, si1 = _step_from(batched.unstack(before, b), sc, rngs[b])
        assert_close(cmd[b], c1, name="command")
        _close_state(batched.unstack(after, b), s1)
        for name in world.StepInfo._fields:
            if name != "neighbors":
                assert_close(getattr(si, name)[b], getattr(si1, name), name=name)


@pytest.mark.parametrize("sc", [SCEN, NOISY], ids=["exact", "noisy_mismatched"])
def test_world_batch_equals_single_steps_with_partial_reset(sc):
    # A batch and a single environment are different code paths (numpy may round them apart):
    # every step of the batch is checked against the single steps from the same states.
    B = 3
    rngs = [np.random.default_rng(s) for s in range(B)]
    bs = batched.reset(sc, rngs)
    for b in range(B):  # resets are the same code either way: exact
        _close_state(batched.unstack(bs, b), world.reset(sc, np.random.default_rng(b)), 0, 0)
    switched = np.zeros(B, dtype=bool)
    for k in range(140):
        if k == 70:  # env 1 restarts from its own generator; the others go on
            ref = copy.deepcopy(rngs[1])
            bs = batched.reset_envs(bs, sc, rngs, [1])
            _close_state(batched.unstack(bs, 1), world.reset(sc, ref), 0, 0)
        before, snap = bs, [copy.deepcopy(r) for r in rngs]
        cmd, bs, si = _step_from(bs, sc, rngs)
        _check_step_against_singles(before, sc, snap, cmd, bs, si)
        switched |= si.switched
    assert switched.any()
    assert bs.step_count.tolist() == [140, 70, 140]
    assert len({tuple(batched.unstack(bs, b).obstacle_origin.ravel()) for b in range(B)}) == B


def _rollout_pair(kw, B, steps, reset_at=(), seed=0):
    """The BatchedCore and B ParallelEnvs driven by the same actions, closed loop: equal to
    the run tolerances (a batch and single environments are different code paths)."""
    core = BatchedCore(B, **kw)
    envs = [carformation_env.parallel_env(**kw) for _ in range(B)]
    obs, _ = core.reset([seed + b for b in range(B)])
    for b, e in enumerate(envs):
        o, _ = e.reset(seed=seed + b)
        assert np.array_equal(obs[b], np.stack([o[a] for a in e.possible_agents]))
    rng = np.random.default_rng(1)
    for k in range(steps):
        for b, s in reset_at:
            if k == s:
                ro, _ = core.reset([100 + b], [b])
                o, _ = envs[b].reset(seed=100 + b)
                assert np.array_equal(ro[0], np.stack([o[a] for a in envs[b].possible_agents]))
        act = rng.uniform(-1.2, 1.2, (B, core.n_agents, 2))
        obs, rew, term, trunc, info = core.step(act)
        for b, e in enumerate(envs):
            o, r, te, tr, inf = e.step({a: act[b, j] for j, a in enumerate(e.possible_agents)})
            for j, a in enumerate(e.possible_agents):
                assert obs.dtype == o[a].dtype
                assert_close(obs[b, j], o[a], RUN_RTOL, RUN_ATOL, "obs")
                assert_close(rew[b, j], r[a], RUN_RTOL, RUN_ATOL, "reward")
                assert term[b, j] == te[a] and trunc[b] == tr[a]
                mine = core.agent_info(info, b, j)
                assert mine.keys() == inf[a].keys() == set(INFO_KEYS)
                for key in INFO_KEYS:
                    assert_close(mine[key], inf[a][key], RUN_RTOL, RUN_ATOL, key)
        _close_state(batched.unstack(core.world, 0), envs[0]._world, RUN_RTOL, RUN_ATOL)
    return core, envs


@pytest.mark.parametrize("mode", ["residual", "torque", "acceleration"])
def test_env_core_equals_parallel_envs(mode):
    kw = dict(action_mode=mode, perturbation={"position": 0.2, "heading": 0.1},
              random_obstacles={"count": 2, "region": [2, 8, -2, 2], "speed_range": [0, 0.3]},
              max_episode_steps=1000)
    _rollout_pair(kw, 3, 40 if mode != "residual" else 90, reset_at=((2, 25),))


@pytest.mark.parametrize("mode", ["residual", "acceleration"])
def test_env_core_equals_parallel_envs_with_noise_and_mismatch(mode):
    kw = dict(action_mode=mode, perturbation={"position": 0.2, "heading": 0.1},
              max_episode_steps=1000, **_NOISY_KW)
    core, envs = _rollout_pair(kw, 3, 40, reset_at=((1, 15),))
    assert core.scenario.noisy and core.scenario.assumed_vehicle.mass == 6.0
    assert not np.array_equal(core.world.robots[0], core.world.robots[2])


def test_env_core_equals_parallel_envs_on_the_lagcomp_base_with_plant_and_history():
    kw = dict(residual_base="lagcomp", lagcomp_gain=2.5, observe_plant=True, history_length=3,
              actuator={"lag_time_constant": 0.2}, perturbation={"position": 0.2},
              rewards={"effort": 0.01, "residual_saturation": 0.5}, max_episode_steps=1000)
    core, _ = _rollout_pair(kw, 3, 40, reset_at=((1, 20),))
    assert core.history.shape == (3, 7, 3, 4)


def test_env_core_large_formation_sparse_path_equals_parallel_env():
    kw = dict(n_robots=80, perturbation={"position": 0.3}, max_episode_steps=100)
    core, _ = _rollout_pair(kw, 2, 6, reset_at=((0, 3),))
    assert core.world.robots.shape == (2, 80, 5)


def test_batched_core_never_touches_the_global_rng():
    np.random.seed(5)  # noqa: NPY002 - the legacy global RNG is what we check
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    core = BatchedCore(2, random_obstacles={"count": 2}, max_episode_steps=5)
    core.reset([1, 2])
    for _ in range(6):
        core.step(np.zeros((2, core.n_agents, 2)))
    core.reset(None, [0])
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_bad_actions_and_reset_order():
    core = BatchedCore(2, max_episode_steps=5)
    with pytest.raises(RuntimeError, match="reset"):
        core.step(np.zeros((2, 6, 2)))
    with pytest.raises(RuntimeError, match="every environment"):
        core.reset(None, [0])
    core.reset([0, 1])
    with pytest.raises(ValueError, match="shape"):
        core.step(np.zeros((3, 6, 2)))
    bad = np.zeros((2, 6, 2))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        core.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        BatchedCore(0)
    with pytest.raises(ValueError, match="acton_mode"):
        BatchedCore(1, acton_mode="torque")


# ------------------------------------------------------------------ large formations: sparse
def _crowd(n, seed=0):
    rng = np.random.default_rng(seed)
    side = np.sqrt(n) * 0.8  # ~0.6 robots per m^2: many pairs inside every cut-off
    pos = rng.uniform(0, side, (2, n, 2))
    th = rng.uniform(-np.pi, np.pi, (2, n))
    pos[1, 5] = pos[1, 4] + [0.05, 0.02]  # a touching pair
    pos[0, 7] = [side + 30.0, side + 30.0]  # an isolated robot: nearest found by the fallback
    return pos, th, rng.normal(0, 0.5, (2, n, 2))


def test_field_from_pairs_equals_dense():
    from carformation_env.control.field import field_acceleration
    from carformation_env.presets import get_preset
    from tests.control.test_field import circles

    fp = get_preset("paper-calibrated").field
    pos, _, vel = _crowd(300)
    obst = circles(pos, np.array([[3.0, 3.0]]), np.zeros((1, 2)), np.array([0.4]))
    dense = field_acceleration(pos, vel, obst, fp, 6.0)
    sparse = field_acceleration(pos, vel, obst, fp, 6.0,
                                pairs=world.neighbor_pairs(pos, fp.robot_cutoff))
    assert np.abs(dense.robot_acc).max() > 1.0  # the crowd pushes
    # the same per-pair terms, summed per robot in the order the pairs come
    assert_close(tuple(sparse), tuple(dense))


def test_contacts_from_pairs_equal_dense():
    from carformation_env import geometry

    pos, th, _ = _crowd(300)
    dense = geometry.robot_contacts(pos, th, 0.3, 0.2)
    sparse = geometry.robot_contacts(pos, th, 0.3, 0.2, world.neighbor_pairs(pos, 0.4))
    assert dense[0].any() and np.isfinite(dense[1]).all()
    # a minimum and flags of the same per-pair formulas: exact in any order
    assert np.array_equal(dense[0], sparse[0]) and np.array_equal(dense[1], sparse[1])
    ov = geometry.body_overlap(pos, th, 0.3, 0.2)
    assert np.array_equal(ov.any(-1), dense[0])


def test_world_step_sparse_equals_dense(monkeypatch):
    # Dense tables and cell lists are different code paths: each step from the same state
    # agrees to 1e-9 relative.
    sc = paper_scenario(n_robots=90, perturbation=PerturbationSpec(0.3, 0.1))
    st = world.reset(sc, np.random.default_rng(0))
    for _ in range(5):
        out = []
        for limit in (10**6, 8):
            monkeypatch.setattr(world, "SPARSE_ABOVE", limit)
            out.append(_step_from(st, sc, None))
        (c0, s0, i0), (c1, s1, i1) = out
        assert i0.neighbors is None and i1.neighbors is not None
        assert_close(c1, c0, name="command")
        _close_state(s1, s0)
        for name in world.StepInfo._fields:
            if name != "neighbors":
                assert_close(getattr(i1, name), getattr(i0, name), name=name)
        st = s0


@pytest.mark.parametrize("changes", [
    dict(preset="paper-literal", integrator="euler"),  # no cut-offs: dense field at any N
    dict(schedule=((0.5, "convoy"), (2.0, "double_line")), substeps=2),  # forced switching
    dict(obstacles=(), leader_path=__import__(
        "carformation_env.control.paths", fromlist=["PathSpec"]).PathSpec(
        "sinusoid", amplitude=1.0, period=8.0)),
])
def test_world_batch_equals_single_for_other_scenarios(changes):
    sc = SCEN.replace(**changes)
    bs = batched.reset(sc, [np.random.default_rng(s) for s in range(2)])
    for _ in range(60):
        before = bs
        cmd, bs, si = _step_from(bs, sc, None)
        _check_step_against_singles(before, sc, [None, None], cmd, bs, si)
    if sc.schedule:
        assert bs.mode.tolist() == [1, 1]  # double_line, the schedule's last, by t = 3 s


def test_stable_baselines3_ppo_runs_on_the_batched_vecenv():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from training.vec_env import BACKENDS

    venv = BACKENDS["batched"](2, dict(n_robots=3, max_episode_steps=10), 0, None, True)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0)
    model.learn(32)
    assert model.num_timesteps >= 32
