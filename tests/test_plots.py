"""Tests of baselines.plots on a synthetic trajectory log (three robots driving straight)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
imageio = pytest.importorskip("imageio")

from baselines import plots  # noqa: E402

T, N, K = 60, 3, 2
DT = 0.05


def synthetic_log() -> dict[str, np.ndarray]:
    """Three robots at 0.5 m/s along +x, arrowhead -> convoy at step 30, two static obstacles."""
    t = DT * np.arange(T)
    offsets = np.array([[0.0, 0.0], [-1.1, 1.1], [-1.1, -1.1]])
    robots = np.zeros((T, N, 5))
    robots[:, :, 0] = 0.5 * t[:, None] + offsets[:, 0]
    robots[:, :, 1] = offsets[:, 1]
    robots[:, :, 3] = 0.1 * np.sin(t)[:, None]
    robots[:, :, 4] = 0.5
    mode = (t >= 1.5).astype(int)
    command = np.stack([1.5 * np.cos(3 * t), 0.8 * np.sin(2 * t)], axis=-1)[:, None, :]
    command = np.repeat(command, N, axis=1)
    saturated = np.abs(command[..., 0]) > 1.0
    applied = command / np.maximum(np.abs(command[..., :1]), 1.0)
    return {
        "t": t,
        "robots": robots,
        "slot": robots[:, :, :2] + 0.01,
        "desired_acc": np.zeros((T, N, 2)) + 0.01 * np.sin(t)[:, None, None],
        "field_acc": np.zeros((T, N, 2)),
        "command": command,
        "applied": applied,
        "saturated": saturated,
        "steering_limited": np.zeros((T, N), dtype=bool),
        "mode": mode,
        "mode_names": np.array(["arrowhead", "convoy"]),
        "obstacles": np.tile(np.array([[3.0, 0.5, 0.3], [2.0, -2.0, 0.4]]), (T, 1, 1)),
        "dist_error": 0.1 * np.exp(-t)[:, None] * np.ones(N),
        "angle_error": 0.05 * np.exp(-t)[:, None] * np.ones(N),
        "formation_error": 0.1 * np.exp(-t)[:, None] * np.ones(N),
        "wheelbase": np.array(0.3),
        "length": np.array(0.3),
        "width": np.array(0.2),
    }


@pytest.fixture(scope="module")
def log_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("log") / "trajectory.npz"
    np.savez(path, **synthetic_log())
    return path


def test_synthetic_log_has_exactly_the_required_keys():
    assert set(synthetic_log()) == set(plots.REQUIRED_KEYS)


def test_all_five_figures_are_written_as_images(log_path, tmp_path):
    paths = plots.make_figures(log_path, tmp_path / "figs")
    assert [p.name for p in paths] == list(plots.FIGURE_NAMES)
    for p in paths:
        assert p.is_file() and p.stat().st_size > 10_000, p
        img = imageio.v3.imread(p)
        assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] in (3, 4), p
        # Figures are at 150 dpi: a few hundred to a couple of thousand pixels each way.
        assert 300 <= img.shape[0] <= 2500 and 800 <= img.shape[1] <= 2500, (p, img.shape)
        assert img[..., :3].std() > 5, f"{p} looks blank"


def test_video_has_the_expected_number_of_frames(log_path, tmp_path):
    pytest.importorskip("pygame")
    out = plots.make_video(log_path, tmp_path / "run.mp4", fps=20, every=3, width=160,
                           height=128)
    assert out.is_file() and out.stat().st_size > 0
    expected = len(range(0, T, 3))
    if out.suffix == ".mp4":
        reader = imageio.v2.get_reader(out)
        try:
            frames = [f for f in reader]
        finally:
            reader.close()
    else:  # GIF fallback when ffmpeg is unavailable
        frames = list(imageio.v3.imread(out, index=None))
    assert len(frames) == expected
    assert frames[0].shape[:2] == (128, 160)


def test_gif_output_when_asked(log_path, tmp_path):
    pytest.importorskip("pygame")
    out = plots.make_video(log_path, tmp_path / "run.gif", fps=10, every=10, width=64, height=48)
    assert out.suffix == ".gif"
    assert imageio.v3.imread(out, index=None).shape == (len(range(0, T, 10)), 48, 64, 3)


@pytest.mark.parametrize("key", ["robots", "mode_names", "formation_error", "width"])
def test_missing_key_raises_an_error_naming_it(tmp_path, key):
    data = synthetic_log()
    del data[key]
    path = tmp_path / "bad.npz"
    np.savez(path, **data)
    with pytest.raises(KeyError, match=key):
        plots.make_figures(path, tmp_path / "figs")
    with pytest.raises(KeyError, match=key):
        plots.make_video(path, tmp_path / "v.mp4")


def test_inconsistent_shape_raises_value_error_naming_the_key():
    data = synthetic_log()
    data["slot"] = data["slot"][:, :2]  # 2 robots instead of 3
    with pytest.raises(ValueError, match="slot"):
        plots.validate_trajectory(data)
    data = synthetic_log()
    data["robots"] = data["robots"][..., :4]
    with pytest.raises(ValueError, match="robots"):
        plots.validate_trajectory(data)


def test_cli_passes_its_arguments(log_path, tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(plots, "make_figures", lambda *a: calls.append(("fig", *a)) or [])
    monkeypatch.setattr(plots, "make_video", lambda *a, **k: calls.append(("vid", *a, k)) or "v")
    assert plots.main([str(log_path), "--out", str(tmp_path), "--every", "4"]) == 0
    assert calls == [("fig", log_path, tmp_path),
                     ("vid", log_path, tmp_path / "trajectory.mp4", {"fps": 20, "every": 4})]
    calls.clear()
    assert plots.main([str(log_path), "--no-video"]) == 0
    assert calls == [("fig", log_path, log_path.parent)]


def test_falls_back_to_gif_with_a_warning_without_ffmpeg(log_path, tmp_path, monkeypatch):
    pytest.importorskip("pygame")
    import sys

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # `import imageio_ffmpeg` fails
    with pytest.warns(RuntimeWarning, match="GIF"):
        out = plots.make_video(log_path, tmp_path / "run.mp4", every=20, width=64, height=48)
    assert out == tmp_path / "run.gif" and out.is_file()


def test_rectangle_obstacles_drawn_as_their_outline():
    """With the log's obstacle geometry (``baselines.scripted`` logs it), a rectangle is its
    outline polygon in figure 4 and in the video frames; a circle stays a circle."""
    from matplotlib.patches import Circle, Polygon

    from carformation_env.obstacles import outline

    log = synthetic_log()
    log["obstacle_kind"] = np.array([1, 0])
    log["obstacle_shape"] = np.array([[1.0, 0.1], [0.4, 0.0]])
    log["obstacle_angle"] = np.array([0.3, 0.0])
    wall = plots._obstacle_patch(log, 0, log["obstacles"][0, 0])
    assert isinstance(wall, Polygon)
    np.testing.assert_allclose(wall.get_xy()[:4], outline(1, (1.0, 0.1), 0.3, (3.0, 0.5)))
    assert isinstance(plots._obstacle_patch(log, 1, log["obstacles"][0, 1]), Circle)
    frame = next(plots._frames(log, every=1, trail_seconds=1.0))
    assert frame.obstacles.tolist() == [[2.0, -2.0, 0.4]] and len(frame.obstacle_outlines) == 1
