"""Body rectangles: separating-axis overlap, centre distances, obstacle clearance."""

from __future__ import annotations

import numpy as np

from carformation_env.geometry import (
    body_corners,
    body_overlap,
    center_distances,
    nearest_obstacle_clearance,
    nearest_robot_distance,
)
from tests.control.test_field import circles

L, W = 0.3, 0.2


def _ov(p, th):
    return body_overlap(np.asarray(p, float), np.asarray(th, float), L, W)


def test_corners():
    c = body_corners(np.array([[1.0, 2.0]]), np.array([np.pi / 2]), L, W)[0]
    assert np.allclose(c, [[0.9, 2.15], [0.9, 1.85], [1.1, 1.85], [1.1, 2.15]])


def test_axis_aligned_cases():
    assert _ov([[0, 0], [0.29, 0]], [0, 0])[0, 1]  # 1 cm overlap end to end
    assert not _ov([[0, 0], [0.31, 0]], [0, 0])[0, 1]
    assert _ov([[0, 0], [0, 0.19]], [0, 0])[0, 1]
    assert not _ov([[0, 0], [0, 0.21]], [0, 0])[0, 1]
    assert not _ov([[0, 0], [0, 0]], [0, 0])[0, 0]  # diagonal is False


def test_rotated_cases_need_both_bodies_axes():
    # Centres 0.33 m apart on a diagonal: the circumscribed circles (r = 0.18 m) overlap, the
    # bodies do not (0.21 m > the width apart laterally).
    assert not _ov([[0, 0], [0.25, 0.21]], [0, 0])[0, 1]
    assert _ov([[0, 0], [0.25, 0.19]], [0, 0])[0, 1]
    # A body turned 45 deg pokes its corner into an axis-aligned one.
    assert _ov([[0, 0], [0.2, 0.2]], [0, np.pi / 4])[0, 1]
    # Crossed at right angles, centres 0.24 m apart: overlap (0.15 + 0.1 > 0.24).
    assert _ov([[0, 0], [0.24, 0]], [0, np.pi / 2])[0, 1]
    assert not _ov([[0, 0], [0.26, 0]], [0, np.pi / 2])[0, 1]


def test_symmetric_and_batched():
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.6, 0.6, (5, 8, 2))
    th = rng.uniform(-np.pi, np.pi, (5, 8))
    ov = body_overlap(p, th, L, W)
    assert np.array_equal(ov, np.swapaxes(ov, -1, -2))
    for b in range(5):
        assert np.array_equal(ov[b], body_overlap(p[b], th[b], L, W))
    # Overlap implies circumscribed circles intersect; centres closer than the width imply overlap.
    d = center_distances(p)
    assert np.all(d[ov] <= np.hypot(L, W) + 1e-12)
    assert np.all(ov[d < W])


def test_distances_and_clearance():
    p = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 1.0]])
    assert np.allclose(nearest_robot_distance(p), [1.0, np.hypot(3, 3), 1.0])
    c = circles(p, np.array([[0.0, 2.0]]), np.zeros((1, 2)), np.array([0.5])).clearance
    assert np.allclose(c[:, 0], [1.5, np.hypot(3, 2) - 0.5, 0.5])
    assert np.allclose(nearest_obstacle_clearance(c), c[:, 0])
    assert np.all(np.isinf(nearest_obstacle_clearance(np.zeros((3, 0)))))
