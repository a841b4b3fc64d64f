"""The obstacle geometry seam (carformation_env.obstacles) and the rectangle kind through it:
clearance and normal against closed forms, the field, the reports, YAML, drawing and a run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carformation_env import obstacles, world
from carformation_env.control.field import field_acceleration
from carformation_env.presets import FieldParams
from carformation_env.scenario import ObstacleSpec, Scenario

RECT = obstacles.RECTANGLE


def _rect(points, a=2.0, b=0.5, angle=0.0, centre=(0.0, 0.0), velocity=(0.0, 0.0)):
    """The surface of one rectangle of half sides (a, b) at ``points (N, 2)``."""
    s = obstacles.surface(np.asarray(points, dtype=np.float64), [RECT], [[a, b]], [angle],
                          [centre], [velocity])
    return s.clearance[:, 0], s.normal[:, 0], s.velocity[:, 0]


def test_rectangle_outside_faces_and_corners_closed_form():
    # faces: the distance to the face along its normal; corners: the distance to the corner
    # along the diagonal offset
    pts = [[3.0, 0.2], [-2.5, -0.1], [0.3, 1.5], [1.0, -0.75], [3.0, 1.5], [-5.0, -4.5]]
    c, n, _ = _rect(pts)
    np.testing.assert_allclose(c, [1.0, 0.5, 1.0, 0.25, math.hypot(1.0, 1.0), 5.0])
    s = 1 / math.sqrt(2)
    np.testing.assert_allclose(n, [[1, 0], [-1, 0], [0, 1], [0, -1], [s, s], [-0.6, -0.8]],
                               atol=1e-15)


def test_rectangle_inside_is_negative_towards_the_nearest_face():
    c, n, _ = _rect([[1.9, 0.0], [0.0, 0.3], [-1.0, -0.4], [0.0, 0.0]])
    np.testing.assert_allclose(c, [-0.1, -0.2, -0.1, -0.5])
    np.testing.assert_allclose(n, [[1, 0], [0, 1], [0, -1], [0, 1]])


def test_nearest_boundary_point_lies_on_the_boundary_and_normals_are_unit():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-4, 4, (400, 2))
    angle, centre = 0.7, np.array([0.5, -0.3])
    s = obstacles.surface(pts, [RECT], [[2.0, 0.5]], [angle], [centre], [[0.0, 0.0]])
    q = obstacles.boundary_points(pts, s)[:, 0]
    np.testing.assert_allclose(np.hypot(*s.normal[:, 0].T), 1.0)
    # the boundary point in the rectangle's frame: on a face (|x| = a or |y| = b), inside
    c, sn = math.cos(angle), math.sin(angle)
    d = q - centre
    lx, ly = c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1]
    on_face = np.minimum(np.abs(np.abs(lx) - 2.0), np.abs(np.abs(ly) - 0.5))
    assert on_face.max() < 1e-12 and np.abs(lx).max() <= 2.0 + 1e-12
    assert np.abs(ly).max() <= 0.5 + 1e-12
    # |clearance| is the distance to that point
    np.testing.assert_allclose(np.abs(s.clearance[:, 0]), np.hypot(*(pts - q).T), atol=1e-12)


def test_rotated_rectangle_equals_the_axis_aligned_one_in_its_frame():
    rng = np.random.default_rng(4)
    local = rng.uniform(-3, 3, (100, 2))
    angle, centre = -1.1, np.array([2.0, 1.0])
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    c0, n0, _ = _rect(local)
    c1, n1, _ = _rect(local @ rot.T + centre, angle=angle, centre=centre)
    np.testing.assert_allclose(c1, c0, atol=1e-12)
    np.testing.assert_allclose(n1, n0 @ rot.T, atol=1e-12)


def test_circle_closed_form_and_its_normal_at_the_centre():
    pts = np.array([[3.0, 4.0], [0.1, 0.0], [0.0, 0.0]])
    s = obstacles.surface(pts, [obstacles.CIRCLE], [[1.0, 0.0]], [0.0], [[0.0, 0.0]],
                          [[0.3, -0.1]])
    np.testing.assert_allclose(s.clearance[:, 0], [4.0, -0.9, -1.0])
    np.testing.assert_allclose(s.normal[:, 0], [[0.6, 0.8], [1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(s.velocity[:, 0], [[0.3, -0.1]] * 3)


def test_bounding_radius_and_box_overlap():
    assert obstacles.bounding_radius([0, RECT], [[0.4, 0.0], [3.0, 4.0]]).tolist() == [0.4, 5.0]
    # a wall of half sides (2, 0.05) along x; robot bodies (0.3 x 0.2) at several centres
    centres = np.array([[0.0, 0.16], [0.0, 0.14], [2.1, 0.0], [2.2, 0.0], [0.0, -3.0]])
    hit = obstacles.overlaps_box(RECT, (2.0, 0.05), 0.0, (0.0, 0.0), centres, 0.0, 0.15, 0.1)
    assert hit.tolist() == [False, True, True, False, False]
    # the same wall turned by 90 degrees (x in [-0.05, 0.05]): a body reaching x = 0.06 is clear
    turned = obstacles.overlaps_box(RECT, (2.0, 0.05), math.pi / 2, (0.0, 0.0),
                                    np.array([[0.21, 1.0], [0.1, 1.0]]), 0.0, 0.15, 0.1)
    assert turned.tolist() == [False, True]


def test_field_pushes_away_from_the_nearest_face():
    fp = FieldParams()
    wall = dict(a=3.0, b=0.05)
    # above the wall's long face: pushed along +y only; off its end: along +x; at a corner:
    # along the diagonal away from the corner
    p = np.array([[0.5, 0.65], [3.6, 0.0], [3.4, 0.45]])
    c, n, v = _rect(p, **wall)
    surf = obstacles.Surface(c[:, None], n[:, None], v[:, None])
    r = field_acceleration(p, np.zeros((3, 2)), surf, fp, 6.0)
    a = r.obstacle_acc
    assert a[0, 1] > 0 and abs(a[0, 0]) < 1e-15
    assert a[1, 0] > 0 and abs(a[1, 1]) < 1e-15
    np.testing.assert_allclose(a[2] / np.hypot(*a[2]), [1 / math.sqrt(2)] * 2)
    g = 1 / (0.6 - fp.R_o) - 1 / (fp.obstacle_cutoff - fp.R_o)  # clearance 0.6 m
    assert a[0, 1] == pytest.approx(fp.k_po * g / 6.0)


def _wall_scenario(**kw) -> Scenario:
    wall = ObstacleSpec((6.0, 1.4), shape="rectangle", size=(8.0, 0.2), **kw)
    return Scenario(n_robots=2, formations=("convoy",), initial_formation="convoy",
                    obstacles=(wall,), duration=5.0)


def test_a_robot_touching_a_wall_is_an_obstacle_collision():
    sc = _wall_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    robots = st.robots.copy()
    robots[1, :2] = (6.0, 1.2)  # body's left side (y + 0.1 = 1.3) touches the face at 1.3
    robots[0, :2] = (9.0, -3.0)
    st = st._replace(robots=robots)
    cmd, ci = world.scripted_command(st, sc)
    _, si = world.step(st, np.zeros((2, 2)), sc, ci)
    assert si.obstacle_collision.tolist() == [False, True] and si.collision[1]
    assert si.nearest_obstacle_clearance[1] == pytest.approx(0.1, abs=1e-9)  # < R_o = 0.2
    assert ci.field_acc[1, 1] < 0  # pushed away from the wall (down)


def test_rectangles_through_the_yaml_round_trip(tmp_path):
    yaml = pytest.importorskip("yaml")
    from carformation_env.envs.parallel import make_config

    sc = _wall_scenario(angle=0.25, velocity=(0.1, 0.0))
    path = tmp_path / "wall.yaml"
    path.write_text(yaml.safe_dump({"scenario": sc.to_dict()}))
    back = make_config(path).scenario
    assert back == sc and back.obstacles[0].shape == "rectangle"
    assert back.obstacles[0].size == (8.0, 0.2) and back.obstacles[0].angle == 0.25


@pytest.mark.parametrize("d, match", [
    ({"shape": "triangle"}, "circle"),
    ({"shape": "rectangle"}, "size"),
    ({"shape": "rectangle", "size": [1.0, 0.0]}, "size"),
    ({"shape": "rectangle", "size": [1.0, 0.2], "radius": 0.3}, "radius"),
    ({"size": [1.0, 0.2]}, "size"),
    ({"angle": 0.3}, "angle"),
    ({"shape": "rectangle", "size": [1.0, 0.2], "side": 1}, "side"),
])
def test_bad_obstacle_shapes_are_errors_naming_the_field(d, match):
    with pytest.raises(ValueError, match=match):
        ObstacleSpec.from_dict({"position": [5.0, 5.0], **d})


def test_a_wall_on_a_start_is_rejected():
    import carformation_env

    with pytest.raises(ValueError, match="rectangle"):
        carformation_env.parallel_env(n_robots=2, obstacles=[
            {"shape": "rectangle", "position": [0.0, 0.0], "size": [0.1, 4.0]}])


def test_render_draws_the_wall():
    pytest.importorskip("pygame")
    from carformation_env.render import COLORS, Renderer, world_frame

    sc = _wall_scenario(angle=0.3)
    st = world.reset(sc, np.random.default_rng(0))
    frame = world_frame(st, st.robots[:, :2], sc.vehicle, sc.formations)
    assert frame.obstacles.shape == (0, 3) and len(frame.obstacle_outlines) == 1
    r = Renderer(view=(0.0, 12.0, -4.0, 6.0))
    img = r.render_rgb(frame)
    ends = [(6.0 + 3.5 * math.cos(0.3), 1.4 + 3.5 * math.sin(0.3)), (6.0, 1.4)]
    for xy in ends:  # points inside the turned wall
        col, row = np.round(r.world_to_pixel(frame, np.array(xy))).astype(int)
        assert tuple(img[row, col]) == COLORS["obstacle"]
    col, row = np.round(r.world_to_pixel(frame, np.array([6.0, 3.0]))).astype(int)
    assert tuple(img[row, col]) != COLORS["obstacle"]


def test_the_walls_scenario_is_passed_without_a_collision():
    from baselines.scripted import rollout
    from carformation_env.envs.parallel import make_config

    sc = make_config("walls").scenario
    assert {ob.shape for ob in sc.obstacles} == {"rectangle"}
    log = rollout(sc, 0)
    assert not log["obstacle_collision"].any() and not log["body_overlap"].any()
    assert not log["too_close"].any()
    assert log["nearest_obstacle_clearance"].min() > FieldParams().R_o
    # the corridor (2.4 m wide) is passed in the convoy, and the group loosens after it
    modes = log["mode"]
    assert modes.max() == 2 and modes[-1] < 2
    inside = (log["robots"][:, 0, 0] > 17.0) & (log["robots"][:, 0, 0] < 23.0)
    assert np.all(modes[inside] == 2)
    assert np.degrees(np.abs(log["robots"][..., 2]).max()) < 90  # everyone drives forward
    # the compiled backend (the environments' default) switches at the same steps
    comp = rollout(sc, 0, backend="compiled")
    assert np.array_equal(comp["mode"], modes) and not comp["obstacle_collision"].any()
    np.testing.assert_allclose(comp["nearest_obstacle_clearance"],
                               log["nearest_obstacle_clearance"], rtol=1e-6, atol=1e-6)
