"""Neighbour search by cut-off with cell lists, in pure numpy (no Python loop over points).

For N points and a cut-off r, :func:`radius_pairs` returns every ordered pair (i, j), i != j,
with |p_i - p_j| <= r. The plane is cut into square cells of side r; each point's candidates are
the points of its own and the 8 surrounding cells, so the work is O(N * density) instead of the
O(N^2) of all pairs. The result is exact (candidates are filtered by the true distance) and does
not depend on the input order beyond the order of the output pairs, which is sorted by (i, j).

Used for large formations (thousands of robots), where (N, N) pairwise arrays do not fit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["radius_pairs", "brute_force_pairs"]

_OFFSETS = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)


def brute_force_pairs(points, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (i, j), i != j, within ``radius``, from the full (N, N) distance table."""
    p = np.asarray(points, dtype=np.float64)
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    np.fill_diagonal(d, np.inf)
    i, j = np.nonzero(d <= radius)
    return i, j


def radius_pairs(points, radius: float, groups=None) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (i, j), i != j, with |p_i - p_j| <= ``radius``, by cell lists.

    Args:
        points: ``(N, 2)`` positions [m]; NaN rows are ignored.
        radius: cut-off [m], > 0.
        groups: optional ``(N,)`` non-negative ints; only points of the same group pair up
            (e.g. the environment index when B environments are flattened into one array).

    Returns:
        ``(i, j)``: int arrays of equal length, sorted by i then j.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    if not (radius > 0 and np.isfinite(radius)):
        raise ValueError(f"radius must be finite and > 0, got {radius!r}")
    valid = np.isfinite(p).all(axis=1)
    idx = np.nonzero(valid)[0]
    if idx.size < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    q = p[idx]
    cell = np.floor((q - q.min(axis=0)) / radius).astype(np.int64) + 1  # >= 1: room for -1
    width = int(cell[:, 1].max()) + 2
    key = cell[:, 0] * width + cell[:, 1]
    if groups is not None:
        g = np.asarray(groups, dtype=np.int64)
        if g.shape != (p.shape[0],) or (g.size and g.min() < 0):
            raise ValueError(f"groups must be ({p.shape[0]},) non-negative ints, got {g.shape}")
        height = int(cell[:, 0].max()) + 2
        key = key + g[idx] * (height * width)  # a group's cells never neighbour another's
    order = np.argsort(key, kind="stable")
    skey = key[order]
    ukeys, starts, counts = np.unique(skey, return_index=True, return_counts=True)

    # For each point and each of the 9 neighbouring cells: the run of candidates in that cell.
    nkey = key[:, None] + (_OFFSETS[:, 0] * width + _OFFSETS[:, 1])[None, :]  # (M, 9)
    pos = np.searchsorted(ukeys, nkey)
    pos_c = np.minimum(pos, ukeys.size - 1)
    hit = ukeys[pos_c] == nkey
    run_start = np.where(hit, starts[pos_c], 0).ravel()
    run_len = np.where(hit, counts[pos_c], 0).ravel()
    owner = np.repeat(np.arange(q.shape[0]), 9)
    total = int(run_len.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    # Expand the runs: candidate k of run r sits at sorted index run_start[r] + k.
    rep_owner = np.repeat(owner, run_len)
    first = np.repeat(np.cumsum(run_len) - run_len, run_len)
    within = np.arange(total) - first
    cand = order[np.repeat(run_start, run_len) + within]
    d = q[rep_owner] - q[cand]
    keep = (rep_owner != cand) & (d[:, 0] ** 2 + d[:, 1] ** 2 <= radius * radius)
    i = idx[rep_owner[keep]]
    j = idx[cand[keep]]
    srt = np.lexsort((j, i))
    return i[srt], j[srt]
