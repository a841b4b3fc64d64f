"""Formations as data: tables for any N, corrected geometry, registration, one-gather chain."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env.control.formations import (
    FormationTable,
    chain_sums,
    chain_targets,
    formation_names,
    formation_table,
    frame_lags,
    path_frame_heading,
    register_formation,
    rigid_offsets,
    slot_positions,
    stack_tables,
    validate_table,
)
from carformation_env.control.paths import PathSpec
from carformation_env.presets import FormationParams
from tests.tolerance import assert_close


@pytest.mark.parametrize("name", ["arrowhead", "double_line", "convoy"])
@pytest.mark.parametrize("n", [2, 3, 4, 7, 8, 15, 100])
def test_tables_for_any_n_put_followers_behind(name, n):
    t = formation_table(name, n)
    assert t.predecessor[0] == -1 and np.all(t.predecessor[1:] >= 0)
    assert np.all(t.predecessor[1:] < np.arange(1, n))
    off = rigid_offsets(t, 0.0)
    # Every follower behind its predecessor (errata 19, 20) and the leader in front.
    pred = t.predecessor[1:]
    assert np.all(off[1:, 0] < off[pred, 0] + 1e-12)
    d = np.hypot(*(off[:, None] - off[None]).transpose(2, 0, 1))
    assert d[~np.eye(n, dtype=bool)].min() > 0.9  # distinct slots


def test_paper_geometry_for_seven_robots():
    ar = rigid_offsets(formation_table("arrowhead", 7), 0.0)
    k = 1.6 / np.sqrt(2)
    assert np.allclose(ar[[1, 3, 5]], [[-k, k], [-2 * k, 2 * k], [-3 * k, 3 * k]])
    assert np.allclose(ar[[2, 4, 6]], [[-k, -k], [-2 * k, -2 * k], [-3 * k, -3 * k]])
    dl = rigid_offsets(formation_table("double_line", 7), 0.0)
    h = 1 / np.sqrt(2)
    assert np.allclose(dl[1:3], [[-h, h], [-h, -h]])
    assert np.allclose(dl[[3, 5], 1], h) and np.allclose(dl[[4, 6], 1], -h)
    assert np.allclose(np.diff(dl[[1, 3, 5], 0]), -1.6)
    cv = rigid_offsets(formation_table("convoy", 7), 0.0)
    assert np.allclose(cv, np.stack((-np.arange(7.0), np.zeros(7)), -1))


def test_offsets_turn_with_the_predecessor_heading():
    t = formation_table("convoy", 3)
    pos = np.array([[0.0, 0.0], [0.0, -1.0], [5.0, 5.0]])
    th = np.array([np.pi / 2, 0.0, 0.0])
    slot = slot_positions(pos, th, t)
    assert np.allclose(slot[1], [0.0, -1.0])  # 1 m behind a leader heading +y
    assert np.allclose(slot[2], [-1.0, -1.0])  # behind robot 1, which heads +x


def test_chain_is_one_gather_and_batch_equals_single():
    rng = np.random.default_rng(0)
    B, N = 4, 9
    tabs = stack_tables(("arrowhead", "double_line", "convoy"), N)
    pos, vel, acc = (rng.normal(size=(B, N, 2)) for _ in range(3))
    th = rng.normal(size=(B, N))
    out = chain_targets(pos, th, vel, acc, tabs)
    assert out[0].shape == (B, 3, N, 2)
    for b in range(B):
        single = chain_targets(pos[b], th[b], vel[b], acc[b], tabs)
        for x, y in zip(out, single, strict=True):
            assert np.array_equal(x[b], y)
    # The predecessor's velocity and acceleration are fed forward unchanged (no theta-dot term).
    assert np.array_equal(out[1][:, 2, 3], vel[:, 2])


def test_register_custom_formation_and_errors():
    def wedge(n, p):
        idx = np.arange(n)
        pred = np.where(idx == 0, -1, 0)
        return pred, np.where(idx == 0, 0.0, 1.0 + idx), np.full(n, np.pi)

    register_formation("test_star", wedge, overwrite=True)
    assert "test_star" in formation_names()
    t = formation_table("test_star", 4)
    assert t.predecessor.tolist() == [-1, 0, 0, 0]
    with pytest.raises(ValueError, match="already registered"):
        register_formation("test_star", wedge)
    with pytest.raises(ValueError, match="unknown formation"):
        formation_table("nope", 4)
    with pytest.raises(ValueError, match="cycle"):
        validate_table(FormationTable(np.array([-1, 2, 1]), np.ones(3), np.zeros(3)))
    with pytest.raises(ValueError, match="leader"):
        validate_table(FormationTable(np.array([0, 0]), np.ones(2), np.zeros(2)))
    with pytest.raises(ValueError, match=">= 2"):
        formation_table("convoy", 1)


def test_chain_sums_equal_a_walk_up_each_chain():
    """formations.chain_sums (pointer jumping) against walking up each robot's chain, for a
    table listed out of order, a batch of two tables, and the built-in rigid offsets."""
    rng = np.random.default_rng(7)
    pred = np.array([[-1, 3, 1, 0, 2, 4], [-1, 0, 1, 2, 3, 4]])
    vals = rng.normal(size=(2, 6, 2))
    got = chain_sums(vals, pred)
    for b in range(2):
        for i in range(1, 6):
            want, j = np.zeros(2), i
            while j > 0:
                want, j = want + vals[b, j], pred[b, j]
            assert_close(got[b, i], want)
    assert np.array_equal(got[:, 0], vals[:, 0])  # the leader's row as given
    conv = formation_table("convoy", 5)
    assert_close(rigid_offsets(conv, 0.0)[:, 0], -np.arange(5.0))


def test_frame_lags_are_the_link_midpoints_behind_the_leader():
    """``frame_lags``: how far behind the leader the rigid formation puts the midpoint between
    each predecessor and its slot (deviation 42), stacked or single."""
    convoy = formation_table("convoy", 5)
    np.testing.assert_allclose(frame_lags(convoy), [0.0, 0.5, 1.5, 2.5, 3.5])
    arrow = formation_table("arrowhead", 5)
    a = 1.6 * np.cos(np.radians(45.0))  # each link 1.6 m at 135 / 225 deg
    np.testing.assert_allclose(frame_lags(arrow), [0.0, a / 2, a / 2, 1.5 * a, 1.5 * a])
    stacked = stack_tables(("arrowhead", "convoy"), 5)
    np.testing.assert_array_equal(frame_lags(stacked), [frame_lags(arrow), frame_lags(convoy)])


def test_path_frame_heading_is_the_path_heading_that_far_back():
    line = PathSpec("line", heading=0.3, speed=0.5)
    lag = np.array([[0.0, 0.5, 2.0], [0.0, 1.0, 3.0]])
    np.testing.assert_allclose(path_frame_heading(line, np.array([1.0, 40.0]), lag), 0.3)
    R, v, t = 5.0, 0.5, 20.0
    circle = PathSpec("circle", center=(0.0, R), radius=R, speed=v, start_angle=-np.pi / 2)
    got = path_frame_heading(circle, np.asarray(t), np.array([0.0, 1.0, 2.5]))
    want = -np.pi / 2 + v / R * (t - np.array([0.0, 1.0, 2.5]) / v) + np.pi / 2
    np.testing.assert_allclose(np.unwrap(got), want, atol=1e-12)


@pytest.mark.parametrize("value", [-0.1, 1.5, float("nan"), True, "path"])
def test_slot_frame_path_must_be_a_weight(value):
    with pytest.raises(ValueError, match="slot_frame_path"):
        FormationParams(slot_frame_path=value)


def test_path_frame_heading_takes_the_velocity_at_hand():
    from carformation_env.control.paths import path_eval

    path = PathSpec("sinusoid", heading=0.2, speed=0.5, amplitude=1.0, period=20.0)
    t, lag = np.array([3.0, 7.5]), np.array([[0.5, 1.5], [0.0, 2.0]])
    given = path_frame_heading(path, t, lag, path_eval(path, t)[1])
    np.testing.assert_array_equal(given, path_frame_heading(path, t, lag))
