"""The kernel's cell lists (``kernel.build_cells``, ``kernel.cell_run``) against brute force:
every cell's robots, in increasing index, whatever the table size (hash collisions included)."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env.compiled import core, kernel


def _cells(points: np.ndarray, h: float, slots: int):
    """build_cells of one environment of ``points`` (N, 2) on a grid of side h."""
    n = points.shape[0]
    par = np.zeros(kernel.N_PAR)
    par[kernel.P_CELL] = h
    robots = np.zeros((1, n, 5))
    robots[0, :, :2] = points
    env_out = np.zeros((1, kernel.N_ENV))
    keys, order = np.empty((1, n), dtype=np.int64), np.empty((1, n), dtype=np.int64)
    starts = np.empty((1, slots + 1), dtype=np.int64)
    kernel.build_cells(par, robots, env_out, keys, order, starts, 0)
    return par, env_out, keys, order, starts


def _points(kind: str, n: int, rng) -> np.ndarray:
    if kind == "cluster":  # many robots per cell
        return rng.normal(0.0, 1.5, (n, 2))
    if kind == "line":  # a long thin formation: a few cells occupied among very many
        return np.stack((np.linspace(-400.0, 300.0, n), rng.uniform(-0.5, 0.5, n)), axis=-1)
    return rng.uniform(-60.0, 60.0, (n, 2))  # spread: about one robot per cell


@pytest.mark.parametrize("kind", ["cluster", "line", "spread"])
@pytest.mark.parametrize("slots", [None, 2], ids=["default_slots", "two_slots"])
def test_each_cell_lists_exactly_its_robots_in_index_order(kind, slots):
    rng = np.random.default_rng(3)
    n, h = 500, 0.9
    pts = _points(kind, n, rng)
    size = core.cell_slots(n) if slots is None else slots
    par, env_out, keys, order, starts = _cells(pts, h, size)
    st = starts[0]
    assert st[0] == 0 and st[-1] == n and (np.diff(st) >= 0).all()  # a partition of the robots
    assert sorted(order[0]) == list(range(n))
    rows = int(env_out[0, kernel.E_GRID + 2])
    cx = ((pts[:, 0] - env_out[0, kernel.E_GRID]) / h).astype(int) + 1
    cy = ((pts[:, 1] - env_out[0, kernel.E_GRID + 1]) / h).astype(int) + 1
    assert (cy >= 1).all() and (cy <= rows - 2).all()  # room for the neighbouring rows
    for c in set(zip(cx.tolist(), cy.tolist(), strict=True)):
        key, lo, hi = kernel.cell_run(starts, 0, c[0], c[1], rows)
        found = [int(order[0, r]) for r in range(lo, hi) if keys[0, r] == key]
        expected = np.nonzero((cx == c[0]) & (cy == c[1]))[0].tolist()
        assert found == expected
    # an empty cell next to an occupied one lists no robot
    key, lo, hi = kernel.cell_run(starts, 0, int(cx.max()) + 1, 1, rows)
    assert not any(keys[0, r] == key for r in range(lo, hi))


def test_slots_are_a_power_of_two_at_least_twice_the_robots():
    for n in (1, 2, 3, 64, 65, 1000, 4096, 100_000):
        s = core.cell_slots(n)
        assert s >= 2 * n and s & (s - 1) == 0 and s < 4 * max(n, 1)
