"""Tests of carformation_env.render: headless RGB output, pixels in place, inputs untouched."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from carformation_env.render import COLORS, INSTALL_HINT, Renderer, RenderFrame

pytest.importorskip("pygame")

# A fixed 10 m x 7.5 m window on a 640 x 480 picture: 64 px per metre, world (x, y) maps to
# pixel column 64 x and row 480 - 64 y.
VIEW = (0.0, 10.0, 0.0, 7.5)
PPM = 64.0


def to_pixel(x: float, y: float) -> tuple[int, int]:
    return int(round(PPM * x)), int(round(480 - PPM * y))


def make_frame(**changes) -> RenderFrame:
    robots = np.array(
        [
            [5.0, 3.75, 0.0, 0.0, 0.5],  # leader at the picture's centre
            [3.5, 5.0, 0.3, 0.5, 0.5],
            [3.5, 2.5, -0.3, -0.5, 0.5],
        ]
    )
    frame = RenderFrame(
        robots=robots,
        length=0.3,
        width=0.2,
        wheelbase=0.3,
        obstacles=np.array([[8.0, 6.0, 0.4]]),
        slots=robots[:, :2] + np.array([0.2, -0.1]),
        trails=np.stack([robots[:, :2] - [d, 0.0] for d in np.linspace(2.0, 0.0, 20)], axis=1),
        mode_name="arrowhead",
        time=12.5,
    )
    return frame._replace(**changes)


def test_rgb_dtype_and_shape():
    img = Renderer(width=320, height=200).render_rgb(make_frame())
    assert img.dtype == np.uint8
    assert img.shape == (200, 320, 3)


def test_robot_at_known_point_and_background_far_away():
    renderer = Renderer(view=VIEW)
    img = renderer.render_rgb(make_frame())
    col, row = to_pixel(5.0, 3.75)
    assert (col, row) == (320, 240)
    assert np.allclose(renderer.world_to_pixel(make_frame(), np.array([5.0, 3.75])), (320, 240))
    assert tuple(img[row, col]) == COLORS["leader"]
    # Follower body centres get the follower colour.
    col, row = to_pixel(3.5, 5.0)
    assert tuple(img[row, col]) == COLORS["follower"]
    # Far from everything (and off the 1 m grid lines): background.
    col, row = to_pixel(8.5, 1.5)
    assert tuple(img[row, col]) == COLORS["background"]


def test_obstacle_at_known_point():
    img = Renderer(view=VIEW).render_rgb(make_frame())
    col, row = to_pixel(8.0, 6.0)
    assert tuple(img[row, col]) == COLORS["obstacle"]
    # Inside the radius (0.3 m of a 0.4 m circle) still obstacle; outside (0.6 m) not.
    col, row = to_pixel(8.3, 6.0)
    assert tuple(img[row, col]) == COLORS["obstacle"]
    col, row = to_pixel(8.6, 5.5)
    assert tuple(img[row, col]) == COLORS["background"]


def test_collided_robot_colour_and_follow_view_centres_robots():
    frame = make_frame(collided=np.array([False, True, False]))
    img = Renderer(view=VIEW).render_rgb(frame)
    col, row = to_pixel(3.5, 5.0)
    assert tuple(img[row, col]) == COLORS["collided"]
    # Follow view: the centroid of the robots is the picture's centre.
    one = make_frame(robots=np.array([[100.0, -50.0, 1.0, 0.0, 0.5]]), slots=None, trails=None)
    img = Renderer(width=200, height=100).render_rgb(one)
    assert tuple(img[50, 100]) == COLORS["leader"]


def test_rendering_does_not_mutate_inputs():
    frame = make_frame(collided=np.array([False, True, False]))
    copies = {k: np.array(v, copy=True) for k, v in frame._asdict().items()
              if isinstance(v, np.ndarray)}
    for arr in copies:
        getattr(frame, arr).setflags(write=False)  # a write would raise
    Renderer().render_rgb(frame)
    Renderer(view=VIEW).render_rgb(frame)
    for key, before in copies.items():
        assert np.array_equal(getattr(frame, key), before), key


def test_optional_parts_may_be_missing_or_nan():
    frame = make_frame(obstacles=None, slots=None, trails=None, mode_name="")
    assert Renderer().render_rgb(frame).shape == (480, 640, 3)
    trails = make_frame().trails.copy()
    trails[:, 5, :] = np.nan
    slots = make_frame().slots.copy()
    slots[0] = np.nan
    frame = make_frame(trails=trails, slots=slots, obstacles=np.zeros((0, 3)))
    assert Renderer().render_rgb(frame).dtype == np.uint8


def test_bad_shapes_raise_value_error_naming_the_field():
    with pytest.raises(ValueError, match="robots"):
        Renderer().render_rgb(make_frame(robots=np.zeros((3, 4))))
    with pytest.raises(ValueError, match="obstacles"):
        Renderer().render_rgb(make_frame(obstacles=np.zeros((2, 2))))
    with pytest.raises(ValueError, match="slots"):
        Renderer().render_rgb(make_frame(slots=np.zeros((2, 2))))
    with pytest.raises(ValueError, match="view"):
        Renderer(view=(1.0, 0.0, 0.0, 1.0))


def test_font_failure_skips_text_but_still_draws(monkeypatch):
    import pygame.font

    def broken(*args, **kwargs):
        raise RuntimeError("no font")

    monkeypatch.setattr(pygame.font, "Font", broken)
    renderer = Renderer(view=VIEW)
    img = renderer.render_rgb(make_frame())
    assert tuple(img[240, 320]) == COLORS["leader"]
    assert renderer._fonts is None


def test_renderer_pickles_and_draws_after_unpickling():
    import pickle

    renderer = Renderer(view=VIEW)
    first = renderer.render_rgb(make_frame())
    clone = pickle.loads(pickle.dumps(renderer))
    assert np.array_equal(clone.render_rgb(make_frame()), first)


def test_missing_pygame_raises_import_error_with_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` raise ImportError
    with pytest.raises(ImportError, match=r"carformation-env\[render\]"):
        Renderer().render_rgb(make_frame())
    assert "pip install" in INSTALL_HINT


def test_import_does_not_import_pygame():
    code = "import sys, carformation_env.render; assert 'pygame' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_render_human_without_display_is_a_clear_error_and_sets_no_variable():
    # a fresh interpreter without DISPLAY/WAYLAND_DISPLAY/SDL_VIDEODRIVER (the test machine is
    # headless anyway): the env refuses at construction, the renderer at the first draw, and
    # os.environ is untouched (it used to get SDL_VIDEODRIVER=dummy, silently)
    if not sys.platform.startswith("linux"):
        pytest.skip("display detection is Linux only")
    code = (
        "import os, numpy as np, pettingzoo, carformation_env\n"
        "from carformation_env.render import NoDisplayError, Renderer, RenderFrame\n"
        "Renderer(width=32, height=32).render_rgb(RenderFrame(np.zeros((1, 5)), 0.3, 0.2, 0.3))\n"
        "before = dict(os.environ)  # after pygame's and pettingzoo's own imports\n"
        "try:\n"
        "    carformation_env.parallel_env(render_mode='human')\n"
        "except NoDisplayError as e:\n"
        "    assert 'rgb_array' in str(e) and 'DISPLAY' in str(e), e\n"
        "else:\n"
        "    raise SystemExit('no error')\n"
        "r = Renderer(width=64, height=48)\n"
        "try:\n"
        "    r.render_human(RenderFrame(np.zeros((1, 5)), 0.3, 0.2, 0.3), fps=0)\n"
        "except NoDisplayError:\n"
        "    pass\n"
        "else:\n"
        "    raise SystemExit('no error')\n"
        "assert dict(os.environ) == before, set(os.environ.items()) ^ set(before.items())\n"
    )
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER",
                        "PYGAME_HIDE_SUPPORT_PROMPT")}
    out = subprocess.run([sys.executable, "-c", code], timeout=60, env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr + out.stdout
    assert "pygame" not in out.stdout  # the import banner is swallowed


def test_no_display_is_detected_in_process(monkeypatch):
    from carformation_env.render import NoDisplayError, check_display

    monkeypatch.setattr(sys, "platform", "linux")
    for k in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(k, raising=False)
    with pytest.raises(NoDisplayError, match="rgb_array"):
        check_display()
    monkeypatch.setenv("DISPLAY", ":0")
    check_display()  # a display: no error
    monkeypatch.delenv("DISPLAY")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # the user's own choice of driver
    check_display()


@pytest.mark.skipif(not os.environ.get("DISPLAY"), reason="needs a display for a window")
def test_render_human_opens_and_closes_a_window():
    renderer = Renderer()
    renderer.render_human(make_frame(), fps=0)
    renderer.close()


def test_far_away_obstacles_and_robots_are_skipped_not_overflowing():
    # pygame.gfxdraw takes 16-bit pixel coordinates: 1 km away at 64 px/m is far beyond them.
    near = make_frame(slots=None, trails=None)
    far = near._replace(obstacles=np.array([[8.0, 6.0, 0.4], [1000.0, 0.0, 0.3]]),
                        robots=np.vstack([near.robots, [[-900.0, 5.0, 0.0, 0.0, 0.5]]]))
    img = Renderer(view=VIEW).render_rgb(far)
    assert np.array_equal(img, Renderer(view=VIEW).render_rgb(near))
