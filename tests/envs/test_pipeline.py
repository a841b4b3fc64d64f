"""The env step pipeline: compiled (one kernel call) against the numpy reference.

Each setup runs the numpy pipeline (``envs.pipeline.step`` on a numpy ``EnvSpec``) and, at every
step, the compiled one from the numpy run's :class:`StepState` (so that the chaos of long
chains does not amplify rounding), with a copy of the same generators (the sensor noise is
drawn outside the kernel in the numpy order). Every observation, reward, info array and every
field of the next state (world, ControlInfo, scripted command, residual base and its flags,
history) must agree within ``tests/tolerance.py``'s one-step tolerance (booleans and integers
exactly) at each step; the observations are float32 (the same rounding of values equal to
about 1e-15).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from carformation_env import batched, compiled, world
from carformation_env.envs import pipeline
from carformation_env.envs.spec import make_spec
from tests.tolerance import STEP_RTOL

ATOL = 1e-11
"""[units of the quantity] near zero (forces that cancel to rounding, as tests/compiled)."""
_LATE = {"leader_path": {"kind": "line", "start": [5.0, 0.0], "speed": 0.5}}
"""The paper run from 5 m on: switching, blends, saturation and the steering limit early."""
_NOISE = {"sensor_noise": {"position": 0.02, "velocity": 0.02, "heading": 0.0175,
                           "acceleration": 0.05}}
_PERTURBED = {"perturbation": {"position": 0.3, "heading": 0.17}}


def _same(c, n, where: str) -> None:
    if n is None or c is None:
        assert n is None and c is None, where
        return
    if isinstance(n, tuple) and not isinstance(n, np.ndarray):
        assert type(c) is type(n), where
        for name, a, b in zip(getattr(n, "_fields", range(len(n))), c, n, strict=True):
            if name != "neighbors":  # the compiled kernel keeps its cell lists inside
                _same(a, b, f"{where}.{name}")
        return
    if isinstance(n, dict):
        assert list(c) == list(n), where
        for k in n:
            _same(c[k], n[k], f"{where}[{k}]")
        return
    a, b = np.asarray(c), np.asarray(n)
    assert a.shape == b.shape, f"{where}: shape {a.shape} != {b.shape}"
    if b.dtype.kind in "biu":
        assert np.array_equal(a, b), f"{where}: {a} != {b}"
    else:
        assert a.dtype == b.dtype, where
        np.testing.assert_allclose(a, b, rtol=STEP_RTOL, atol=ATOL, err_msg=where)


def lockstep(steps: int, *, seeds=(0,), actions=None, resets=None, **kw) -> dict:
    """Step the numpy pipeline and, from its state each step, the compiled one; compare.

    ``seeds``: one environment (a single state) for one seed, else a batch. ``actions(k, shape)``
    (default: a zero action). ``resets``: ``{step: [env, ...]}`` partial resets of a batch.
    Returns counts of what happened (to check that the setup exercises what it names)."""
    ref = make_spec(backend="numpy", **kw)
    com = make_spec(backend="compiled", **kw)
    sc = ref.scenario
    single = len(seeds) == 1
    rngs = [np.random.default_rng(s) for s in seeds]
    rng = rngs[0] if single else rngs
    if single:
        W = world.reset(sc, rngs[0], ref.constants)
    else:
        W = batched.reset(sc, rngs)
    state, _, _ = pipeline.reset(ref, W, rng)
    shape = ((len(seeds),) if not single else ()) + (ref.n_agents, 2)
    seen = dict.fromkeys(("switched", "saturated", "residual_saturated", "collision",
                          "obs_clipped", "action_clipped", "steering_limited"), 0)
    for k in range(steps):
        if resets and k in resets:
            idx = np.asarray(resets[k])
            sub = batched.reset_envs(state.world, sc, rngs, idx)
            state, _, _ = pipeline.reset(ref, sub, rngs)  # every env from its own generator
        a = np.zeros(shape) if actions is None else actions(k, shape)
        mode = state.world.mode
        rng_c = copy.deepcopy(rng)
        got = pipeline.step(com, state, a, ref.rows, rng_c)
        state, out = pipeline.step(ref, state, a, ref.rows, rng)
        _same(got[1], out, f"step {k} output")
        _same(got[0], state, f"step {k} state")
        assert np.array_equal(copy.deepcopy(rng_c if single else rng_c[0]).random(3),
                              copy.deepcopy(rng if single else rng[0]).random(3))
        for key in ("saturated", "residual_saturated", "collision", "action_clipped",
                    "steering_limited"):
            seen[key] += int(np.sum(out.infos[key]))
        seen["obs_clipped"] += int(np.sum(out.n_clipped))
        seen["switched"] += int(np.sum(state.world.mode != mode))
    seen["final_mode"] = state.world.mode
    return seen


def _uniform(scale: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    return lambda k, shape: rng.uniform(-scale, scale, shape)


def test_paper_run_residual_through_the_obstacles():
    seen = lockstep(200, actions=_uniform(0.3), **_LATE)
    assert seen["saturated"] > 0 and seen["switched"] >= 1


def test_actuator_lag_and_the_lagcomp_base_with_plant_and_history():
    seen = lockstep(200, actions=_uniform(0.5), residual_base="lagcomp", observe_plant=True,
                    history_length=3, actuator={"lag_mode": "paper", "lag_time_constant": 0.2},
                    **_LATE)
    assert seen["saturated"] > 0


def test_sensor_noise_and_model_mismatch():
    lockstep(200, seeds=(3,), actions=_uniform(0.3),
             vehicle={"mass": 7.8, "inertia": 0.0845}, controller_vehicle={}, **_NOISE,
             **_PERTURBED, **_LATE)


def test_random_moving_obstacles():
    lockstep(200, seeds=(5,), config="random_obstacles", actions=_uniform(0.3),
             random_obstacles={"count": 6, "region": [2.0, 12.0, -3.0, 3.0],
                               "speed_range": [0.0, 0.3]})


def test_crossing_obstacle():
    lockstep(200, config="crossing", actions=_uniform(0.3))


def test_circle_path():
    lockstep(200, config="circle", actions=_uniform(0.3))


def test_saturated_base_and_residual_saturation():
    seen = lockstep(200, actions=_uniform(1.5, 2), residual_base="saturated",
                    rewards={"effort": 0.1, "residual_saturation": 1.0}, **_LATE)
    assert seen["residual_saturated"] > 0 and seen["action_clipped"] > 0


def test_torque_mode_with_clipped_actions():
    seen = lockstep(200, seeds=(1,), action_mode="torque", actions=_uniform(1.2, 3),
                    **_PERTURBED)
    assert seen["action_clipped"] > 0


def test_acceleration_mode_with_the_leader_as_an_agent():
    lockstep(200, seeds=(2,), action_mode="acceleration", leader_is_agent=True,
             actions=_uniform(0.5, 4), **_PERTURBED, **_LATE)


def test_observation_clipping_and_far_sensing():
    """Sensing ranges beyond the observation bounds: clipped entries counted the same."""
    seen = lockstep(100, seeds=(6,), config="random_obstacles", actions=_uniform(0.3),
                    obstacle_sensing_range=60.0, robot_sensing_range=30.0,
                    n_obstacles_observed=5, n_robots_observed=6,
                    random_obstacles={"count": 6, "region": [12.0, 40.0, -3.0, 3.0],
                                      "speed_range": [0.0, 0.3]})
    assert seen["obs_clipped"] > 0


@pytest.mark.parametrize("n,steps", [(30, 60), (100, 20)])
def test_larger_formations(n, steps):
    lockstep(steps, seeds=(n,), actions=_uniform(0.3), n_robots=n,
             formations=["arrowhead", "convoy"], obstacles=[{"position": [6.0, 0.5],
                                                             "radius": 0.4}], **_PERTURBED)


@pytest.mark.parametrize("threads", [False, True], ids=["serial", "robot_chunks"])
def test_3000_robots_cell_lists(threads, monkeypatch):
    if threads:  # the drivers over robot chunks of one environment (prange)
        monkeypatch.setattr(compiled.core, "PARALLEL_FROM", 1)
    lockstep(3, seeds=(7,), actions=_uniform(0.3), n_robots=3000, formations=["arrowhead"],
             obstacles=[{"position": [3.0, 0.5], "radius": 0.4}], **_PERTURBED)


def test_batch_of_8_with_partial_resets():
    lockstep(60, seeds=tuple(range(10, 18)), actions=_uniform(0.4), resets={
        15: [1, 6], 30: [0, 2, 3], 45: [7]}, **_NOISE, **_PERTURBED, **_LATE)


def test_batch_on_threads_is_bit_identical_to_serial(monkeypatch):
    """The same backend, two drivers: ``pipeline_batch_parallel`` (``prange`` over environments)
    runs the same machine code of ``pipeline_env`` per environment as ``pipeline_serial``, and
    each environment writes only its own rows (its scratch too), so a noisy batch with partial
    resets gives the same bits on threads as on one thread (asserted exactly, not to a
    tolerance)."""
    spec = make_spec(backend="compiled", **_NOISE, **_PERTURBED, **_LATE)
    calls = []
    threaded = compiled.pipeline.pipeline_batch_parallel

    def spy(*args):
        calls.append(args[compiled.pipeline.ROBOTS_ARG].shape[0])
        return threaded(*args)

    monkeypatch.setattr(compiled.pipeline, "pipeline_batch_parallel", spy)

    def run(threads: bool) -> list:
        monkeypatch.setattr(compiled.core, "BATCH_PARALLEL_FROM", 1 if threads else 10 ** 9)
        rngs = [np.random.default_rng(s) for s in range(20, 28)]
        state, obs, _ = pipeline.reset(spec, batched.reset(spec.scenario, rngs), rngs)
        act = _uniform(0.4, 5)
        out = [obs]
        for k in range(40):
            if k == 20:
                sub = batched.reset_envs(state.world, spec.scenario, rngs, np.array([2, 5]))
                state, obs, _ = pipeline.reset(spec, sub, rngs)
                out.append(obs)
            state, o = pipeline.step(spec, state, act(k, (8, spec.n_agents, 2)), spec.rows,
                                     rngs)
            out += [o.obs, o.reward, o.n_clipped, state.world.robots, state.ctl.V, state.base]
        return out

    one, two = run(False), run(True)
    assert calls == [8] * 40  # the threaded driver ran every step of the second run
    assert all(np.array_equal(x, y) for x, y in zip(one, two, strict=True))


def test_compiled_pipeline_same_seed_is_bit_identical_and_zero_residual_is_scripted():
    spec = make_spec(backend="compiled", **_NOISE, **_LATE)

    def run(actions):
        rng = np.random.default_rng(9)
        state, obs, _ = pipeline.reset(spec, world.reset(spec.scenario, rng), rng)
        out = [obs]
        for _ in range(60):
            state, o = pipeline.step(spec, state, actions, spec.rows, rng)
            out += [o.obs, o.reward, state.world.robots]
        return out

    zero = np.zeros((spec.n_agents, 2))
    a, b = run(zero), run(zero)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    # the scripted run: every robot on the scripted command (no agent acts)
    rng = np.random.default_rng(9)
    state, _, _ = pipeline.reset(spec, world.reset(spec.scenario, rng), rng)
    for k in range(60):
        state, _ = pipeline.step(spec, state, np.zeros((0, 2)), slice(0, 0), rng)
        assert np.array_equal(state.world.robots, a[3 * k + 3]), k


def test_the_kernel_branches_by_the_action_table_codes():
    from carformation_env.envs.actions import ACTIONS

    assert {name: m.code for name, m in ACTIONS.items()} == compiled.pipeline.ACTION_CODES
