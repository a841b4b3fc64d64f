"""Cell-list neighbour search equals the brute-force all-pairs search."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from carformation_env.neighbors import brute_force_pairs, radius_pairs


def _same(a, b) -> bool:
    return np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@settings(max_examples=200, deadline=None)
@given(
    points=arrays(np.float64, st.tuples(st.integers(0, 60), st.just(2)),
                  elements=st.floats(-20, 20, allow_nan=False, width=32)),
    radius=st.floats(0.05, 5.0),
)
def test_equals_brute_force(points, radius):
    assert _same(radius_pairs(points, radius), brute_force_pairs(points, radius))


def test_dense_clusters_duplicates_and_nan_rows():
    rng = np.random.default_rng(1)
    p = np.concatenate([rng.normal(0, 0.1, (200, 2)), rng.normal(30, 3, (200, 2)),
                        np.zeros((5, 2)), [[np.nan, 0.0]]])
    got = radius_pairs(p, 0.5)
    ref = brute_force_pairs(np.where(np.isnan(p), 1e9, p), 0.5)
    assert _same(got, ref)
    assert 405 not in got[0] and 405 not in got[1]  # the NaN row has no neighbours


def test_symmetric_and_no_self_pairs():
    rng = np.random.default_rng(2)
    p = rng.uniform(0, 30, (2000, 2))
    i, j = radius_pairs(p, 0.9)
    assert np.all(i != j)
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == set(
        zip(j.tolist(), i.tolist(), strict=True))


@pytest.mark.parametrize(("pts", "r"), [(np.zeros((3, 3)), 1.0), (np.zeros((3, 2)), 0.0),
                                        (np.zeros((3, 2)), np.inf)])
def test_bad_input_names_the_argument(pts, r):
    with pytest.raises(ValueError, match="points|radius"):
        radius_pairs(pts, r)


def test_groups_only_pair_within_a_group():
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 5, (300, 2))
    g = np.repeat(np.arange(3), 100)
    i, j = radius_pairs(p, 0.9, groups=g)
    bi, bj = brute_force_pairs(p, 0.9)
    same = g[bi] == g[bj]
    assert _same((i, j), (bi[same], bj[same]))
    assert len(i) < len(bi)  # some cross-group pairs were excluded
