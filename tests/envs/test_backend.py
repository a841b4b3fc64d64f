"""``backend="numpy" | "compiled"`` on the ParallelEnv, ``gymnasium.make`` and ``BatchedCore``.

Compiled against numpy one env step at a time from the numpy env's world (so that chaos does
not amplify rounding): observations, rewards and every info within 1e-9 relative; the same
backend and seed twice: bit for bit."""

from __future__ import annotations

import copy

import gymnasium
import numpy as np
import pytest

import carformation_env
from carformation_env.envs.vector import INFO_KEYS, BatchedCore

RTOL, ATOL = 1e-9, 1e-11
_KW = dict(perturbation={"position": 0.2, "heading": 0.1},
           sensor_noise={"position": 0.02, "velocity": 0.02, "heading": 0.0175,
                         "acceleration": 0.05})


def _close(a, b, where):
    a, b = np.asarray(a), np.asarray(b)
    if b.dtype == bool or np.issubdtype(b.dtype, np.integer) or b.dtype.kind in "US":
        assert np.array_equal(a, b), where
    else:
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=ATOL, err_msg=where)


_CORE_STATE = ("state", "rngs", "steps")  # the step state is one pipeline.StepState


def _sync(dst, src, names):
    for name in names:
        setattr(dst, name, copy.deepcopy(getattr(src, name)))


@pytest.mark.parametrize("vehicle", ["dynamic_car", "kinematic_bicycle"])
@pytest.mark.parametrize("mode", ["residual", "torque", "acceleration"])
def test_parallel_env_compiled_equals_numpy_step_by_step(mode, vehicle):
    kw = dict(_KW, action_mode=mode, vehicle={"model": vehicle})
    ref = carformation_env.parallel_env(backend="numpy", **kw)
    env = carformation_env.parallel_env(backend="compiled", **kw)
    assert (ref.backend, env.backend) == ("numpy", "compiled")
    ref.reset(seed=4)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for k in range(200):
        _sync(env, ref, ("_state", "_rng", "_steps"))
        acts = {a: rng.uniform(-1.0, 1.0, 2) * 0.3 for a in ref.agents}
        o1, r1, te1, tr1, i1 = ref.step(acts)
        o2, r2, te2, tr2, i2 = env.step(acts)
        for a in ref.agents:
            _close(o2[a], o1[a], f"step {k} obs {a}")
            _close(r2[a], r1[a], f"step {k} reward {a}")
            assert (te2[a], tr2[a]) == (te1[a], tr1[a])
            for key in INFO_KEYS:
                _close(i2[a][key], i1[a][key], f"step {k} info {a} {key}")


_WALLS = dict(obstacles=[
    {"shape": "rectangle", "position": [4.0, 1.5], "size": [6.0, 0.2], "angle": -0.2},
    {"shape": "rectangle", "position": [6.0, -1.7], "size": [3.0, 0.3], "angle": 0.3,
     "velocity": [0.0, 0.1]},
    {"position": [9.0, 0.2], "radius": 0.3}])


@pytest.mark.parametrize("kw", [_KW, dict(_KW, **_WALLS)], ids=["circles", "rectangles"])
def test_batched_core_compiled_equals_numpy_step_by_step(kw):
    ref = BatchedCore(4, backend="numpy", **kw, max_episode_steps=60)
    core = BatchedCore(4, backend="compiled", **kw, max_episode_steps=60)
    ref.reset(seeds=10)
    core.reset(seeds=10)
    rng = np.random.default_rng(1)
    for k in range(150):
        _sync(core, ref, _CORE_STATE)
        a = rng.uniform(-1.0, 1.0, (4, ref.n_agents, 2)) * 0.3
        out_ref, out = ref.step(a), core.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated"), out[:4], out_ref[:4],
                              strict=True):
            _close(x, y, f"step {k} {name}")
        for key in INFO_KEYS:
            _close(out[4][key], out_ref[4][key], f"step {k} info {key}")
        done = np.flatnonzero(out_ref[3])
        if done.size:  # partial resets, from the same generators
            ref.reset(indices=done)
            _sync(core, ref, _CORE_STATE)


def test_compiled_is_the_default_backend():
    assert carformation_env.parallel_env().backend == "compiled"
    assert BatchedCore(1).backend == "compiled"


def test_compiled_env_same_seed_is_bit_identical():
    def run():
        env = gymnasium.make("CarFormation-v0", backend="compiled", **_KW)
        obs, _ = env.reset(seed=3)
        out = [obs]
        for _ in range(100):
            obs, reward, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
            out.append(np.append(obs, reward))
        return np.concatenate(out)

    assert np.array_equal(run(), run())


@pytest.mark.parametrize("make", [
    lambda b: carformation_env.parallel_env(backend=b),
    lambda b: gymnasium.make("CarFormation-v0", backend=b),
    lambda b: BatchedCore(2, backend=b),
])
@pytest.mark.parametrize("bad", ["numba", "", None, 1])
def test_bad_backend_names_the_argument(make, bad):
    with pytest.raises(ValueError, match=r"backend must be one of \['numpy', 'compiled'\]"):
        make(bad)


def test_whole_paper_run_switches_at_the_same_steps():
    """The whole 70 s paper run (zero residual) on both backends: the same formation sequence,
    switching at the same steps (the issue allows one step), and the same final errors."""
    def run(backend):
        env = carformation_env.parallel_env(backend=backend)
        env.reset(seed=0)
        zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
        modes, errors = [], []
        while env.agents:
            _, _, _, _, info = env.step(zeros)
            modes.append(env.world_state.mode)
            errors.append([i["formation_error"] for i in info.values()])
        return np.array(modes), np.array(errors)

    m_num, e_num = run("numpy")
    m_com, e_com = run("compiled")
    switches = np.flatnonzero(np.diff(m_num)) + 1
    assert len(switches) == 4  # arrowhead -> double line -> convoy -> double line -> arrowhead
    np.testing.assert_array_equal(np.flatnonzero(np.diff(m_com)) + 1, switches)
    np.testing.assert_allclose(e_com, e_num, rtol=1e-6, atol=1e-9)
    assert e_num[-1].max() < 0.05  # all formation errors below 5 cm at the end (spec 7)


@pytest.mark.parametrize("kind", ["python", "batched"])
@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_trainer_config_passes_env_backend_to_every_environment(kind, backend):
    from training import train

    cfg = {**train.load_config(None), "backend": kind, "env_backend": backend, "n_envs": 2,
           "env": {"n_robots": 3, "obstacles": []}}
    train._check(cfg)
    venv = train.make_env(cfg, seed=0)
    envs = venv.envs if kind == "python" else [venv.core]
    assert [e.backend for e in envs] == [backend] * len(envs)


@pytest.mark.parametrize("bad", [{"env_backend": "gpu"}, {"env": {"backend": "numpy"}}])
def test_trainer_config_rejects_a_bad_env_backend(bad):
    from training import train

    with pytest.raises(ValueError, match="env_backend"):
        train._check({**train.load_config(None), **bad})


def test_scripted_rollout_on_the_compiled_backend_is_the_env_scripted_run():
    """``rollout(backend="compiled")`` steps as the compiled env does (bit for bit, a zero
    residual), and stays within the run tolerance of the numpy rollout."""
    from baselines.scripted import rollout

    env = carformation_env.parallel_env(backend="compiled", **_KW)
    env.reset(seed=2)
    zeros = {a: np.zeros(2) for a in env.agents}
    robots = [env.world_state.robots.copy()]
    for _ in range(39):
        env.step(zeros)
        robots.append(env.world_state.robots.copy())
    log = rollout(env.scenario, seed=2, max_steps=40, backend="compiled")
    np.testing.assert_array_equal(log["robots"], np.array(robots))
    ref = rollout(env.scenario, seed=2, max_steps=40, backend="numpy")
    np.testing.assert_allclose(log["robots"], ref["robots"], rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="backend must be one of"):
        rollout(env.scenario, max_steps=2, backend="jax")
