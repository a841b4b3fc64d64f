"""The observation builder on (B, N, ...) arrays equals B single calls; sparse equals dense."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env import obstacles as obst
from carformation_env import world
from carformation_env.envs import observations as ob


def _inputs(rng, b, n, k):
    robots = np.zeros((b, n, 5))
    robots[..., :2] = rng.uniform(0, np.sqrt(n), (b, n, 2))
    robots[..., 2] = rng.uniform(-np.pi, np.pi, (b, n))
    robots[..., 3] = rng.uniform(-1, 1, (b, n))
    robots[..., 4] = rng.uniform(-1, 1, (b, n))
    pred = np.broadcast_to(np.arange(n) - 1, (b, n))
    kind = rng.integers(0, len(obst.KINDS), (b, k))  # circles and rectangles
    surface = obst.surface(robots[..., :2], kind, rng.uniform(0.1, 0.5, (b, k, 2)),
                           rng.uniform(-np.pi, np.pi, (b, k)) * (kind == obst.RECTANGLE),
                           rng.uniform(0, np.sqrt(n), (b, k, 2)), rng.normal(0, 0.2, (b, k, 2)))
    return dict(robots=robots, last_applied_norm=rng.uniform(-1, 1, (b, n, 2)),
                predecessor=pred, slot_pos=robots[..., :2] + rng.normal(0, 0.3, (b, n, 2)),
                slot_vel=rng.normal(0, 0.3, (b, n, 2)), obstacle_surface=surface,
                mode=rng.integers(0, 3, b), base_command_norm=rng.normal(0, 1, (b, n, 2)))


def _env(inp, b):
    """Environment b of the batched inputs (the surface field by field)."""
    return {k: obst.Surface(*(a[b] for a in v)) if isinstance(v, obst.Surface) else v[b]
            for k, v in inp.items()}


KW = dict(body_radius=0.18, wheelbase=0.3, obstacle_range=3.0, robot_range=2.0)


def test_batched_equals_single_calls_bit_for_bit():
    rng = np.random.default_rng(0)
    layout = ob.make_layout(4, 4, 3, True)
    inp = _inputs(rng, 5, 7, 6)
    obs, clipped = ob.observe(layout, **inp, **KW)
    assert obs.shape == (5, 7, layout.size) and clipped.shape == (5,)
    for b in range(5):
        single = _env(inp, b)
        o, c = ob.observe(layout, **single, **KW)
        assert np.array_equal(obs[b], o) and clipped[b] == c


def test_sparse_robot_neighbours_equal_dense(monkeypatch):
    rng = np.random.default_rng(1)
    layout = ob.make_layout(2, 5, 3, False)
    inp = _inputs(rng, 2, 300, 3)
    inp.pop("base_command_norm")
    monkeypatch.setattr(world, "SPARSE_ABOVE", 10**6)
    dense, _ = ob.observe(layout, **inp, **KW)
    monkeypatch.setattr(world, "SPARSE_ABOVE", 8)
    sparse, _ = ob.observe(layout, **inp, **KW)
    sl = layout.slices()["robots"]
    # equal up to the order of exactly tied distances (none in random data)
    np.testing.assert_allclose(sparse[..., sl], dense[..., sl], rtol=0, atol=1e-6)


@pytest.mark.parametrize("n", [2, 3])
def test_fewer_robots_than_k_are_padded(n):
    rng = np.random.default_rng(2)
    layout = ob.make_layout(1, 4, 3, False)
    inp = _inputs(rng, 1, n, 1)
    inp.pop("base_command_norm")
    inp["robots"][..., :2] = np.arange(n)[None, :, None] * 0.5
    obs, _ = ob.observe(layout, **inp, **KW)
    rows = obs[0, :, layout.slices()["robots"]].reshape(n, 4, 6)
    assert np.all(rows[:, : n - 1, 5] == 1) and np.all(rows[:, n - 1:] == 0)
