"""The compiled env step's Python entry (``compiled/entry.py``): the workspace that carries
the kernel arrays from one step to the next gives the same run, bit for bit, as packing every
step from the NamedTuples; nothing a step returned changes under a later step; a state
replaced by hand is packed again."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import carformation_env
from carformation_env import batched, compiled, world
from carformation_env.compiled import core
from carformation_env.envs import pipeline
from carformation_env.envs.spec import make_spec
from carformation_env.envs.vector import BatchedCore

_LATE = {"leader_path": {"kind": "line", "start": [5.0, 0.0], "speed": 0.5}}
_NOISE = {"sensor_noise": {"position": 0.02, "velocity": 0.02, "heading": 0.0175,
                           "acceleration": 0.05}}

SETUPS = {
    "paper_late": dict(**_LATE),
    "noise_lag_history_lagcomp": dict(
        residual_base="lagcomp", history_length=3, observe_plant=True,
        actuator={"lag_mode": "paper", "lag_time_constant": 0.2}, **_NOISE, **_LATE),
    "random_moving_obstacles": dict(
        config="random_obstacles", random_obstacles={
            "count": 5, "region": [2.0, 12.0, -3.0, 3.0], "speed_range": [0.1, 0.3]}),
    "crossing_path_obstacle": dict(config="crossing"),
    "saturated_base": dict(residual_base="saturated", **_LATE),
    "acceleration_leader_agent": dict(action_mode="acceleration", leader_is_agent=True,
                                      **_LATE),
}


def _flat(x, out: list) -> list:
    """Every array and scalar of nested NamedTuples / dicts / tuples, in order."""
    if isinstance(x, dict):
        for k in x:
            out.append(k)
            _flat(x[k], out)
    elif isinstance(x, tuple):
        for v in x:
            _flat(v, out)
    else:
        out.append(x)
    return out


def _identical(a, b) -> bool:
    fa, fb = _flat(a, []), _flat(b, [])
    return len(fa) == len(fb) and all(
        type(x) is type(y) and (np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y)
        for x, y in zip(fa, fb, strict=True))


def _run(spec, seeds, steps, carry: bool, counter=None):
    single = len(seeds) == 1
    rngs = [np.random.default_rng(s) for s in seeds]
    rng = rngs[0] if single else rngs
    W = world.reset(spec.scenario, rngs[0]) if single else batched.reset(spec.scenario, rngs)
    state, _, _ = pipeline.reset(spec, W, rng)
    ws = pipeline.workspace(spec) if carry else None
    act_rng = np.random.default_rng(99)
    shape = (() if single else (len(seeds),)) + (spec.n_agents, 2)
    out = []
    for k in range(steps):
        if not single and k == steps // 2:  # a partial reset: the next step packs again
            sub = batched.reset_envs(state.world, spec.scenario, rngs, np.array([1]))
            state, _, _ = pipeline.reset(spec, sub, rngs)
        state, o = pipeline.step(spec, state, act_rng.uniform(-0.6, 0.6, shape), spec.rows,
                                 rng, ws)
        out.append((state, o))
    return out


@pytest.mark.parametrize("name", sorted(SETUPS))
def test_carried_inputs_give_the_packed_run_bit_for_bit(name, monkeypatch):
    spec = make_spec(backend="compiled", **SETUPS[name])
    packed = _run(spec, (4,), 40, carry=False)
    calls = []
    pack = core.pack_step
    monkeypatch.setattr(core, "pack_step", lambda *a, **k: calls.append(1) or pack(*a, **k))
    carried = _run(spec, (4,), 40, carry=True)
    assert len(calls) == 1  # only the first step after the reset packed
    for k, (c, p) in enumerate(zip(carried, packed, strict=True)):
        assert _identical(c, p), f"step {k}"


def test_carried_batch_with_a_partial_reset_is_the_packed_one(monkeypatch):
    spec = make_spec(backend="compiled", **SETUPS["noise_lag_history_lagcomp"])
    packed = _run(spec, (1, 2, 3), 30, carry=False)
    calls = []
    pack = core.pack_step
    monkeypatch.setattr(core, "pack_step", lambda *a, **k: calls.append(1) or pack(*a, **k))
    carried = _run(spec, (1, 2, 3), 30, carry=True)
    assert len(calls) == 2  # after the first reset and after the partial one
    assert all(_identical(c, p) for c, p in zip(carried, packed, strict=True))


def _snapshot(x):
    return copy.deepcopy(x)


def test_nothing_a_parallel_env_step_returned_changes_later():
    env = carformation_env.parallel_env(**SETUPS["noise_lag_history_lagcomp"])
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    held, copies = [], []
    for _ in range(6):
        ret = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        extra = (env.world_state, env.control_info, env._state)
        held.append((ret, extra))
        copies.append(_snapshot((ret, extra)))
    for k, (h, c) in enumerate(zip(held, copies, strict=True)):
        assert _identical(h, c), f"step {k}'s results changed"


def test_nothing_a_batched_step_returned_changes_later():
    core_ = BatchedCore(3, **SETUPS["random_moving_obstacles"])
    core_.reset([0, 1, 2])
    rng = np.random.default_rng(0)
    held, copies = [], []
    for k in range(6):
        ret = core_.step(rng.uniform(-1, 1, (3, core_.n_agents, 2)))
        if k == 2:
            core_.reset([7], [1])
        held.append((ret, core_.state))
        copies.append(_snapshot((ret, core_.state)))
    for k, (h, c) in enumerate(zip(held, copies, strict=True)):
        assert _identical(h, c), f"step {k}'s results changed"


def test_a_state_replaced_mid_episode_is_stepped_from():
    """Replacing the world (as tests and tools do with ``env._world = ...``) makes the next
    step pack the new state: the same step as a fresh workspace's."""
    env = carformation_env.parallel_env(**_LATE)
    env.reset(seed=0)
    zeros = {a: np.zeros(2) for a in env.agents}
    for _ in range(5):
        env.step(zeros)
    W = env._world
    robots = W.robots.copy()
    robots[3, :2] += 0.4
    env._world = W._replace(robots=robots)
    clone = copy.deepcopy(env)
    clone._workspace = compiled.entry.Workspace()
    a = env.step(zeros)
    b = clone.step(zeros)
    assert _identical(a, b)


def test_workspace_action_index_follows_the_rows_object():
    ws = compiled.entry.Workspace()
    rows = slice(1, 7)
    first = ws.action_index(7, rows)
    assert first.tolist() == [-1, 0, 1, 2, 3, 4, 5]
    assert ws.action_index(7, rows) is first
    other = np.array([2, 5])
    assert ws.action_index(7, other).tolist() == [-1, -1, 0, -1, -1, 1, -1]
