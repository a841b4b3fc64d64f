"""Scenario: validation, dict round trip, unknown keys, paper scenario, random obstacles."""

from __future__ import annotations

import json

import numpy as np
import pytest

from carformation_env import world
from carformation_env.control.paths import PathSpec
from carformation_env.scenario import (
    ObstacleSpec,
    PerturbationSpec,
    RandomObstacleSpec,
    Scenario,
    paper_scenario,
)


def test_paper_scenario_layout():
    sc = paper_scenario()
    assert sc.n_robots == 7 and sc.initial_formation == "arrowhead"
    assert sc.formations == ("arrowhead", "double_line", "convoy")
    assert sc.dt == 0.05 and sc.duration == 70.0 and sc.n_steps == 1400
    centres = [ob.position for ob in sc.obstacles]
    assert centres == [(8.4, 0.1), (10.5, 2.3), (10.5, -2.3)]
    assert [ob.radius for ob in sc.obstacles] == [0.3, 0.4, 0.4]
    # The nominal leader path reaches the first obstacle's x at t = 16.8 s.
    assert 8.4 / sc.leader_path.speed == pytest.approx(16.8)


def _rich() -> Scenario:
    return Scenario(
        name="rich", n_robots=5, formations=("arrowhead", "convoy"), initial_formation="convoy",
        leader_path=PathSpec("polyline", waypoints=((0, 0), (10, 0), (10, 10)), speed=0.4),
        obstacles=(ObstacleSpec((3.0, 1.0), 0.2, velocity=(0.0, -0.3)),
                   ObstacleSpec(radius=0.25, path=PathSpec("circle", center=(5, 5), radius=2))),
        random_obstacles=RandomObstacleSpec(count=2, speed_range=(0.0, 0.2)),
        preset="paper-literal", dt=0.1, duration=12.0, integrator="euler", substeps=2,
        perturbation=PerturbationSpec(position=0.2, heading=0.1),
        schedule=((2.0, "arrowhead"), (5.0, "convoy")),
    )


def test_round_trip_through_json():
    sc = _rich()
    d = json.loads(json.dumps(sc.to_dict()))
    assert Scenario.from_dict(d) == sc
    assert Scenario.from_dict(paper_scenario().to_dict()) == paper_scenario()


@pytest.mark.parametrize(
    "path, key",
    [((), "colour"), (("leader_path",), "sped"), (("vehicle",), "mas"),
     (("perturbation",), "yaw"), (("obstacles", 0), "radus")],
)
def test_unknown_key_is_an_error_naming_it(path, key):
    d = paper_scenario().to_dict()
    node = d
    for p in path:
        node = node[p]
    node[key] = 1
    with pytest.raises(ValueError, match=key) as exc:
        Scenario.from_dict(d)
    assert "allowed" in str(exc.value)


@pytest.mark.parametrize(
    "field, value",
    [("n_robots", 1), ("dt", -0.1), ("duration", float("nan")), ("preset", "nope"),
     ("integrator", "rk45"), ("initial_formation", "wedge"), ("formations", ("arrowhead", "x")),
     ("substeps", 0)],
)
def test_invalid_values_name_the_field(field, value):
    d = paper_scenario().to_dict()
    d[field] = value
    with pytest.raises(ValueError, match=field.split("_")[0]):
        Scenario.from_dict(d)


def test_schedule_must_use_allowed_formations():
    with pytest.raises(ValueError, match="schedule"):
        paper_scenario(schedule=((1.0, "convoy"), (0.5, "arrowhead")))
    with pytest.raises(ValueError, match="schedule"):
        Scenario(formations=("convoy",), initial_formation="convoy",
                 schedule=((1.0, "arrowhead"),))


def test_random_obstacles_use_only_the_passed_generator():
    sc = paper_scenario(random_obstacles=RandomObstacleSpec(count=4, speed_range=(0.1, 0.3)))
    np.random.seed(123)  # noqa: NPY002 (checking the legacy global RNG is untouched)
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a = world.reset(sc, np.random.default_rng(7))
    b = world.reset(sc, np.random.default_rng(7))
    c = world.reset(sc, np.random.default_rng(8))
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    assert a.obstacle_positions.shape == (7, 2)
    assert np.array_equal(a.obstacle_positions, b.obstacle_positions)
    assert not np.array_equal(a.obstacle_positions, c.obstacle_positions)
    r = a.obstacle_radii[3:]
    assert np.all((r >= 0.2) & (r <= 0.4))
    speed = np.hypot(*a.obstacle_velocities[3:].T)
    assert np.all((speed >= 0.1 - 1e-12) & (speed <= 0.3 + 1e-12))
    clear = np.hypot(*(a.robots[:, None, :2] - a.obstacle_positions[None, 3:]).transpose(2, 0, 1))
    assert np.all(clear - r >= 1.0)


def test_presets_named_and_validated():
    import math

    from carformation_env.presets import (
        ControllerParams,
        FieldParams,
        SwitchingParams,
        get_preset,
    )

    cal = get_preset()
    assert cal.name == "paper-calibrated"
    assert (cal.field.k_po, cal.field.k_do, cal.field.obstacle_cutoff) == (40.0, 0.04, 1.5)
    # k_p: Table 1's 3 N m in the other presets, 20 here (deviation 41)
    assert (cal.field.k_p, cal.field.k_d, cal.field.robot_cutoff, cal.field.delta) == \
        (20.0, 26.0, 0.9, 0.05)
    assert get_preset("prototype").field.k_p == get_preset("paper-literal").field.k_p == 3.0
    assert cal.switching.thresholds == (0.25, 1.0)
    lit = get_preset("paper-literal")
    assert lit.field.k_po == 0.04
    assert lit.switching.thresholds == pytest.approx((60 / 0.04, 150 / 0.04))
    assert math.isinf(lit.controller.position_error_bound)
    with pytest.raises(ValueError, match="paper-calibrated"):
        get_preset("paper")
    with pytest.raises(ValueError, match="k2"):
        ControllerParams(k2=-1.0)
    with pytest.raises(ValueError, match="robot_cutoff"):
        FieldParams(robot_cutoff=0.05)
    with pytest.raises(ValueError, match="thresholds"):
        SwitchingParams(thresholds=(1.0, 0.5))
    with pytest.raises(ValueError, match="blend_clock"):
        SwitchingParams(blend_clock="distance")
