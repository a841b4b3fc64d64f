"""Figures 4-8 of the paper and an animation, from a trajectory log.

The log is the ``trajectory.npz`` that the paper run writes (``python -m baselines.paper_run``),
with exactly the keys of :data:`REQUIRED_KEYS` (shapes: T steps, N robots, K obstacles,
M formation modes; robot 0 is the leader)::

    t (T,)                         time [s]
    robots (T, N, 5)               reduced states [x m, y m, theta rad, phi rad, u m/s]
    slot (T, N, 2)                 desired positions [m]
    desired_acc (T, N, 2)          total desired acceleration [m/s^2]
    field_acc (T, N, 2)            potential-field part, Lambda-ddot of eq (21) [m/s^2]
    command (T, N, 2)              controller command before the actuators [tau1 N, tau2 rad/s]
    applied (T, N, 2)              command after the actuator chain (eq 13-16) [N, rad/s]
    saturated (T, N) bool          eq (13) scaled the command at this step
    steering_limited (T, N) bool   the steering-angle limit clipped tau2
    mode (T,) int, mode_names (M,) str   formation mode index and names
    obstacles (T, K, 3)            centres and bounding radii [x m, y m, r m] (circles: the
                                   radius)
    dist_error, angle_error (T, N) distance [m] / bearing [rad] error of each follower w.r.t.
                                   its predecessor (row 0, the leader, is ignored)
    formation_error (T, N)         distance to the slot [m]
    wheelbase, length, width       scalars [m]

Optional keys ``tau1_max`` [N], ``tau2_max`` [rad/s], ``phi_max`` [rad] and
``steering_damping`` (C) override the limits drawn in figures 7 and 8; otherwise they are
:class:`carformation_env.params.ActuatorParams`'s defaults (Table 1). The optional obstacle
geometry ``obstacle_kind (K,)``, ``obstacle_shape (K, 2)``, ``obstacle_angle (K,)`` (as in
``world.WorldState``; ``baselines.scripted`` logs it) draws every obstacle that is not a circle
as its outline (``carformation_env.obstacles.outline``); without it, every obstacle is the
circle of its bounding radius.

Usage::

    python -m baselines.plots out/paper_run/trajectory.npz --out out/paper_run

writes ``fig4_trajectories.png`` ... ``fig8_torques.png`` and ``trajectory.mp4`` (a GIF if
ffmpeg is unavailable). matplotlib and imageio are imported only when called (``pip install
"carformation-env[plot]"``); the video also needs pygame (``[render]``). The figures are bare
Agg-backed matplotlib ``Figure`` objects: pyplot is never imported, the caller's backend and
pyplot state are left alone.
"""

from __future__ import annotations

import argparse
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from carformation_env.obstacles import CIRCLE, outline
from carformation_env.params import ActuatorParams
from carformation_env.render import Renderer, RenderFrame, obstacle_drawing

__all__ = [
    "REQUIRED_KEYS",
    "FIGURE_NAMES",
    "load_trajectory",
    "validate_trajectory",
    "make_figures",
    "make_video",
    "main",
]

PLOT_HINT = 'plotting needs matplotlib and imageio: pip install "carformation-env[plot]"'

# key -> shape spec: "T", "N", "K", "M" are sizes shared across keys; () is a scalar.
_SHAPES: dict[str, tuple[Any, ...]] = {
    "t": ("T",),
    "robots": ("T", "N", 5),
    "slot": ("T", "N", 2),
    "desired_acc": ("T", "N", 2),
    "field_acc": ("T", "N", 2),
    "command": ("T", "N", 2),
    "applied": ("T", "N", 2),
    "saturated": ("T", "N"),
    "steering_limited": ("T", "N"),
    "mode": ("T",),
    "mode_names": ("M",),
    "obstacles": ("T", "K", 3),
    "dist_error": ("T", "N"),
    "angle_error": ("T", "N"),
    "formation_error": ("T", "N"),
    "wheelbase": (),
    "length": (),
    "width": (),
}
REQUIRED_KEYS: tuple[str, ...] = tuple(_SHAPES)
"""Keys a trajectory log must hold (more are allowed and ignored, except the limits above)."""

FIGURE_NAMES: tuple[str, ...] = (
    "fig4_trajectories.png",
    "fig5_desired_acceleration.png",
    "fig6_formation_errors.png",
    "fig7_angles.png",
    "fig8_torques.png",
)

# Formation modes: strong colours for paths and bodies, the same colours faint for time bands.
_MODE_COLORS = ("#1f77b4", "#2ca02c", "#9467bd", "#17becf", "#bcbd22", "#8c564b")
# Robots in the time plots: the leader orange (as in the renderer), followers in colours that
# differ from the mode colours; line styles cycle when N exceeds the palette.
_LEADER_COLOR = "#e88014"
_FOLLOWER_COLORS = ("#d62728", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
                    "#1f3b73", "#6b8e23")
_DPI = 150


# ---------------------------------------------------------------------------- loading
def validate_trajectory(data: Mapping[str, Any], source: str = "trajectory") -> dict[str, Any]:
    """Check keys and shapes; return a dict of arrays. Missing keys raise ``KeyError``,
    inconsistent shapes ``ValueError``, each naming the key."""
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise KeyError(
            f"{source} is missing key(s) {missing}; a trajectory log needs {list(REQUIRED_KEYS)}"
        )
    out = {k: np.asarray(v) for k, v in data.items()}
    sizes: dict[str, int] = {}
    for key, spec in _SHAPES.items():
        arr = out[key]
        if arr.ndim != len(spec):
            raise ValueError(
                f"{source}: key {key!r} must have {len(spec)} axes {spec}, got shape {arr.shape}"
            )
        for axis, (want, got) in enumerate(zip(spec, arr.shape, strict=True)):
            if isinstance(want, int):
                if got != want:
                    raise ValueError(
                        f"{source}: key {key!r} axis {axis} must be {want}, got shape {arr.shape}"
                    )
            elif sizes.setdefault(want, got) != got:
                raise ValueError(
                    f"{source}: key {key!r} has {want} = {got} on axis {axis}, but earlier keys "
                    f"have {want} = {sizes[want]} (shape {arr.shape})"
                )
    if sizes["T"] < 2:
        raise ValueError(f"{source}: key 't' needs at least 2 steps, got {sizes['T']}")
    if sizes["N"] < 1:
        raise ValueError(f"{source}: key 'robots' needs at least 1 robot")
    out["mode"] = out["mode"].astype(int)
    out["mode_names"] = np.array([str(s) for s in out["mode_names"]])
    for key in ("saturated", "steering_limited"):
        out[key] = out[key].astype(bool)
    return out


def load_trajectory(npz_path: str | Path) -> dict[str, Any]:
    """Read and validate a ``trajectory.npz`` (see the module docstring for its keys)."""
    path = Path(npz_path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except ValueError as err:
        if "allow_pickle" in str(err):
            raise ValueError(
                f"{path}: an array is stored as Python objects; save mode_names as "
                f"np.array(names, dtype=str)"
            ) from err
        raise
    return validate_trajectory(data, source=str(path))


def _limits(log: Mapping[str, Any]) -> dict[str, float]:
    p = ActuatorParams()
    return {
        "tau1_max": float(log.get("tau1_max", p.tau1_max)),
        "tau2_max": float(log.get("tau2_max", p.tau2_max)),
        "phi_max": float(log.get("phi_max", p.phi_max)),
        "C": float(log.get("steering_damping", p.steering_damping)),
    }


# ---------------------------------------------------------------------------- helpers
class _Figures:
    """The little of ``matplotlib.pyplot`` the figures use, on bare Agg-backed ``Figure``
    objects: no pyplot state, no GUI, and the caller's backend left as it was."""

    def __init__(self) -> None:
        try:
            import matplotlib
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError as err:
            raise ImportError(PLOT_HINT) from err
        self.rc_context = matplotlib.rc_context
        self._canvas = FigureCanvasAgg
        self._figure = Figure

    def figure(self, **kwargs: Any) -> Any:
        fig = self._figure(**kwargs)
        self._canvas(fig)
        return fig

    def subplots(self, nrows: int, ncols: int, *, figsize: Any = None, layout: Any = None,
                 **kwargs: Any) -> tuple[Any, Any]:
        fig = self.figure(figsize=figsize, layout=layout)
        return fig, fig.subplots(nrows, ncols, **kwargs)

    def close(self, fig: Any) -> None:
        fig.clear()


def _pyplot() -> _Figures:
    return _Figures()


def _mode_name(log: Mapping[str, Any], m: int) -> str:
    names = log["mode_names"]
    return str(names[m]).replace("_", " ") if 0 <= m < len(names) else f"mode {m}"


def _mode_color(m: int) -> str:
    return _MODE_COLORS[m % len(_MODE_COLORS)]


def _segments(log: Mapping[str, Any]) -> list[tuple[int, int, int]]:
    """Runs of constant mode as (first index, last index exclusive, mode)."""
    mode = log["mode"]
    edges = [0, *(np.flatnonzero(np.diff(mode)) + 1).tolist(), len(mode)]
    return [(a, b, int(mode[a])) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _switches(log: Mapping[str, Any]) -> list[tuple[int, int, int]]:
    """(index, old mode, new mode) at each formation switch."""
    mode = log["mode"]
    return [(int(i), int(mode[i - 1]), int(mode[i])) for i in np.flatnonzero(np.diff(mode)) + 1]


def _break_wraps(y: np.ndarray, jump: float) -> np.ndarray:
    """``y`` with NaN inserted where it jumps by more than ``jump`` (wrapped angles), so that
    a plotted line breaks there instead of crossing the axes."""
    y = np.asarray(y, dtype=float).copy()
    big = np.flatnonzero(np.abs(np.diff(y)) > jump)
    y[big + 1] = np.nan
    return y


def _robot_style(i: int, leader: int = 0) -> dict[str, Any]:
    if i == leader:
        return {"color": _LEADER_COLOR, "lw": 1.9, "ls": "-", "zorder": 4}
    j = i - 1 if i > leader else i
    styles = ("-", "--", ":")
    return {
        "color": _FOLLOWER_COLORS[j % len(_FOLLOWER_COLORS)],
        "lw": 1.1,
        "ls": styles[(j // len(_FOLLOWER_COLORS)) % len(styles)],
        "zorder": 3,
    }


def _robot_label(i: int, leader: int = 0) -> str:
    return f"R{i + 1} (leader)" if i == leader else f"R{i + 1}"


def _shade_modes(ax: Any, log: Mapping[str, Any], label_top: bool = False) -> None:
    t = log["t"]
    for a, b, m in _segments(log):
        t0 = t[a]
        t1 = t[b] if b < len(t) else t[-1]
        ax.axvspan(t0, t1, color=_mode_color(m), alpha=0.09, lw=0, zorder=0)
        if label_top and t1 - t0 > 0.06 * (t[-1] - t[0]):
            ax.text(0.5 * (t0 + t1), 1.01, _mode_name(log, m), transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=8, color=_mode_color(m))
    for i, _, _ in _switches(log):
        ax.axvline(t[i], color="0.35", lw=0.7, ls=":", zorder=1)


def _mode_legend_handles(log: Mapping[str, Any]) -> list[Any]:
    from matplotlib.patches import Patch

    used = sorted(set(int(m) for m in log["mode"]))
    return [Patch(facecolor=_mode_color(m), alpha=0.35, label=_mode_name(log, m)) for m in used]


def _robot_legend(fig: Any, axes: Sequence[Any], n: int, extra: Sequence[Any] = ()) -> None:
    handles, labels = axes[0].get_legend_handles_labels()
    handles = list(handles[:n]) + list(extra)
    labels = list(labels[:n]) + [h.get_label() for h in extra]
    fig.legend(handles, labels, loc="outside right center", frameon=False, fontsize=8,
               ncol=1 if len(handles) <= 18 else 2)


def _time_figure(plt: Any, nrows: int, ncols: int = 1, height: float = 2.4,
                 ratios: Sequence[float] | None = None) -> tuple[Any, Any]:
    total = height * (sum(ratios) if ratios is not None else nrows)
    fig, axes = plt.subplots(nrows, ncols, figsize=(11.0 if ncols == 1 else 13.0, 0.9 + total),
                             sharex=True, squeeze=False, layout="constrained",
                             gridspec_kw=None if ratios is None else {"height_ratios": ratios})
    return fig, axes


def _event_raster(ax: Any, t: np.ndarray, flags: np.ndarray, color: str, label: str) -> None:
    """One row per robot, a bar wherever ``flags[:, i]`` holds (R1 at the top)."""
    dt = float(np.median(np.diff(t)))
    N = flags.shape[1]
    for i in range(N):
        f = np.concatenate([[False], flags[:, i], [False]]).astype(np.int8)
        starts = np.flatnonzero(np.diff(f) == 1)
        ends = np.flatnonzero(np.diff(f) == -1)
        spans = [(t[a], t[b - 1] - t[a] + dt) for a, b in zip(starts, ends, strict=True)]
        ax.broken_barh(spans, (N - 1 - i - 0.4, 0.8), facecolors=color, lw=0,
                       label=label if i == 0 else None)
    ax.set_ylim(-0.7, N - 0.3)
    ticks = list(range(N)) if N <= 8 else list(range(0, N, max(1, N // 6)))
    ax.set_yticks(ticks, [f"R{N - k}" for k in ticks], fontsize=7)


def _finish_time_axes(axes: Any, log: Mapping[str, Any]) -> None:
    t = log["t"]
    for r, row in enumerate(axes):
        for ax in row:
            _shade_modes(ax, log, label_top=(r == 0))
            ax.grid(True, color="0.88", lw=0.6)
            ax.set_xlim(t[0], t[-1])
            ax.tick_params(labelsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")


def _save(fig: Any, path: Path, plt: Any) -> Path:
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def _body_corners(x: float, y: float, theta: float, length: float, width: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    fwd, left = np.array([c, s]), np.array([-s, c])
    ctr = np.array([x, y])
    hl, hw = length / 2.0, width / 2.0
    return np.array([ctr + fwd * hl + left * hw, ctr - fwd * hl + left * hw,
                     ctr - fwd * hl - left * hw, ctr + fwd * hl - left * hw])


def _snapshot_indices(t: np.ndarray, xy: np.ndarray, margin: float,
                      priority: Sequence[int] = (), max_snapshots: int = 12) -> list[int]:
    """Steps at which to draw the bodies, none overlapping another.

    Greedily: the first and last steps, then the ``priority`` steps, then candidates every
    ~0.5 s in time order; a step is taken if its formation's bounding box (grown by
    ``margin``) overlaps no box already taken. Returned sorted.
    """
    T = len(t)
    dt = float(np.median(np.diff(t)))
    stride = max(1, int(round(0.5 / dt)))

    def box(i: int) -> np.ndarray | None:
        p = xy[i][np.isfinite(xy[i]).all(axis=1)]
        if not len(p):
            return None
        return np.concatenate([p.min(axis=0) - margin / 2, p.max(axis=0) + margin / 2])

    def overlaps(b1: np.ndarray, b2: np.ndarray) -> bool:
        return bool(np.all(b1[:2] < b2[2:]) and np.all(b2[:2] < b1[2:]))

    taken: list[tuple[int, np.ndarray]] = []
    candidates = [0, T - 1, *(int(i) for i in priority if 0 <= i < T), *range(0, T, stride)]
    for i in candidates:
        b = box(i)
        if b is not None and not any(overlaps(b, bt) for _, bt in taken):
            taken.append((i, b))
        if len(taken) >= max_snapshots:
            break
    return sorted(i for i, _ in taken) or [0]


# ---------------------------------------------------------------------------- figures
def _fig4(log: Mapping[str, Any], path: Path, plt: Any) -> Path:
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Polygon

    t, robots, obstacles = log["t"], log["robots"], log["obstacles"]
    T, N = robots.shape[:2]
    length, width = float(log["length"]), float(log["width"])
    mode = log["mode"]
    xy = robots[..., :2]
    finite = np.isfinite(xy).all(axis=-1)
    pts = xy[finite]
    obs_ok = np.isfinite(obstacles).all(axis=-1)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if obs_ok.any():
        o = obstacles[obs_ok]
        lo = np.minimum(lo, (o[:, :2] - o[:, 2:3]).min(axis=0))
        hi = np.maximum(hi, (o[:, :2] + o[:, 2:3]).max(axis=0))
    lo, hi = lo - 0.8, hi + np.array([0.8, 1.6])  # headroom above for the snapshot labels
    span = np.maximum(hi - lo, 1.0)
    ratio = span[1] / span[0]
    fig_w = 12.0
    ax_h = float(np.clip(0.92 * fig_w * ratio, 2.4, 8.0))
    if 0.92 * fig_w * ratio > 8.0:  # a tall run: narrow the figure rather than pad it
        fig_w = float(max(7.0, ax_h / ratio / 0.92 + 1.0))
    fig = plt.figure(figsize=(fig_w, ax_h + 1.6), layout="constrained")
    ax = fig.add_subplot()

    # Obstacles: static ones once; moving ones faint at each snapshot plus their track.
    moving = obs_ok.any(axis=0) & (np.ptp(np.where(obs_ok[..., None], obstacles, 0.0),
                                           axis=0)[:, :2].max(axis=1) > 1e-9)
    # Bodies at snapshots: preferably mid-way through each formation (longest first), then
    # 5 s after each switch (the formation mid-change).
    dt = float(np.median(np.diff(t)))
    segs = sorted(_segments(log)[1:-1], key=lambda seg: seg[0] - seg[1])
    priority = [(a + b) // 2 for a, b, _ in segs]
    priority += [i + int(round(5.0 / dt)) for i, _, _ in _switches(log)]
    snaps = _snapshot_indices(t, xy, margin=max(0.3, length), priority=priority)

    for k in range(obstacles.shape[1]):
        ok = obs_ok[:, k]
        if not ok.any():
            continue
        if moving[k]:
            ax.plot(obstacles[ok, k, 0], obstacles[ok, k, 1], color="0.55", lw=0.8, ls="--")
            for s in snaps:
                if ok[s]:
                    ax.add_patch(_obstacle_patch(log, k, obstacles[s, k], fc="0.55", ec="0.3",
                                                 alpha=0.35, lw=0.6))
        else:
            i0 = int(np.flatnonzero(ok)[0])
            ax.add_patch(_obstacle_patch(log, k, obstacles[i0, k], fc="0.62", ec="0.25",
                                         lw=0.9, zorder=2, hatch="////"))

    # Paths, coloured by the formation mode in force.
    colors = np.array([_mode_color(int(m)) for m in mode[:-1]])
    for i in range(N):
        seg = np.stack([xy[:-1, i], xy[1:, i]], axis=1)
        ok = finite[:-1, i] & finite[1:, i]
        lc = LineCollection(seg[ok], colors=colors[ok], linewidths=2.0 if i == 0 else 0.9,
                            alpha=0.95 if i == 0 else 0.8, zorder=3 if i == 0 else 2.5)
        ax.add_collection(lc)

    for s in snaps:
        m = int(mode[s])
        for i in range(N):
            if not np.isfinite(robots[s, i, :3]).all():
                continue
            corners = _body_corners(*robots[s, i, :3], length, width)
            ax.add_patch(Polygon(corners, closed=True, fc=_mode_color(m),
                                 ec="black", lw=1.1 if i == 0 else 0.5, zorder=5))
    # Snapshot labels in a row along the top (a second row where two would collide).
    last_x = {0: -np.inf, 1: -np.inf}
    label_w = 0.09 * (hi[0] - lo[0])
    for s in snaps:
        cx = float(np.nanmean(xy[s, :, 0]))
        row = 0 if cx - last_x[0] > label_w else 1
        last_x[row] = cx
        m = int(mode[s])
        ax.text(cx, hi[1] - 0.1 - 0.55 * row, f"t = {t[s]:.1f} s", ha="center", va="top",
                fontsize=7.5, color=_mode_color(m), zorder=6,
                bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 0.8})
    # Robot numbers next to the first snapshot.
    s0 = snaps[0]
    for i in range(N):
        if np.isfinite(xy[s0, i]).all():
            ax.annotate(str(i + 1), xy[s0, i], xytext=(-7, 0), textcoords="offset points",
                        fontsize=7, ha="right", va="center", zorder=6)

    # Formation switches: a marker on every robot's path, numbered at the leader; the times
    # are listed under the plot.
    switch_text = []
    for j, (idx, _old, new) in enumerate(_switches(log)):
        ax.scatter(xy[idx, :, 0], xy[idx, :, 1], marker="D", s=16, fc=_mode_color(new),
                   ec="black", lw=0.5, zorder=7)
        dy = -1 if j % 2 == 0 else 1
        ax.annotate(str(j + 1), xy[idx, 0], xytext=(0, 9 * dy), textcoords="offset points",
                    fontsize=7.5, ha="center", va="top" if dy < 0 else "bottom",
                    fontweight="bold", color=_mode_color(new), zorder=8)
        switch_text.append(f"({j + 1}) {t[idx]:.1f} s \u2192 {_mode_name(log, new)}")

    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="0.9", lw=0.6)
    ax.set_axisbelow(True)
    ax.tick_params(labelsize=8)
    handles = _mode_legend_handles(log)
    for h in handles:
        h.set_alpha(1.0)
    handles += [
        Line2D([], [], color="0.2", lw=2.0, label="leader path (R1)"),
        Line2D([], [], color="0.2", lw=0.9, label="follower paths"),
        Line2D([], [], marker="D", ls="none", mfc="white", mec="black", ms=4,
               label="formation switch"),
        Circle((0, 0), 1, fc="0.62", ec="0.25", hatch="////", label="obstacle (to scale)"),
    ]
    fig.legend(handles=handles, loc="outside lower center", fontsize=8, frameon=False,
               ncol=len(handles) if fig_w >= 11.0 else (len(handles) + 1) // 2)
    title = (f"Trajectories of {N} robots; bodies ({length:g} m \u00d7 {width:g} m) and "
             "obstacles to scale, coloured by formation")
    if switch_text:
        title += "\nformation switches:  " + "   ".join(switch_text)
    ax.set_title(title, fontsize=10)
    return _save(fig, path, plt)


def _fig5(log: Mapping[str, Any], path: Path, plt: Any) -> Path:
    t, acc, field = log["t"], log["desired_acc"], log["field_acc"]
    N = acc.shape[1]
    fig, axes = _time_figure(plt, 2, 2)
    for i in range(N):
        st = _robot_style(i)
        for c in range(2):
            axes[c, 0].plot(t, acc[:, i, c], label=_robot_label(i), **st)
            axes[c, 1].plot(t, field[:, i, c], label=_robot_label(i), **st)
    axes[0, 0].set_title("total desired acceleration", fontsize=10, pad=14)
    axes[0, 1].set_title("potential-field part \u039b\u0308 (eq 21)", fontsize=10, pad=14)
    for c, name in enumerate("xy"):
        axes[c, 0].set_ylabel(f"{name}-acceleration [m/s\u00b2]")
    _finish_time_axes(axes, log)
    _robot_legend(fig, axes[0], N, _mode_legend_handles(log))
    fig.suptitle("Desired accelerations of the robots", fontsize=11)
    return _save(fig, path, plt)


def _fig6(log: Mapping[str, Any], path: Path, plt: Any) -> Path:
    t = log["t"]
    dist, ang, ferr = log["dist_error"], log["angle_error"], log["formation_error"]
    N = dist.shape[1]
    fig, axes = _time_figure(plt, 3)
    for i in range(1, N):
        st = _robot_style(i)
        axes[0, 0].plot(t, dist[:, i], label=_robot_label(i), **st)
        axes[1, 0].plot(t, _break_wraps(np.degrees(ang[:, i]), 180.0), label=_robot_label(i),
                        **st)
        axes[2, 0].plot(t, np.maximum(ferr[:, i], 1e-4), label=_robot_label(i), **st)
    axes[0, 0].set_ylabel("distance error [m]")
    axes[1, 0].set_ylabel("bearing error [deg]")
    axes[2, 0].set_ylabel("distance to slot [m]\n(log scale)")
    axes[2, 0].set_yscale("log")
    top = float(np.nanmax(ferr[:, 1:])) if N > 1 and np.isfinite(ferr[:, 1:]).any() else 1.0
    axes[2, 0].set_ylim(1e-3, max(0.2, 2.0 * top))
    axes[2, 0].axhline(0.05, color="black", lw=0.8, ls="--", label="5 cm")
    axes[2, 0].text(t[-1], 0.05, " 5 cm", va="center", ha="left", fontsize=8)
    for ax in axes[:2, 0]:
        ax.axhline(0.0, color="black", lw=0.6)
    _finish_time_axes(axes, log)
    if N > 1:
        handles, labels = axes[0, 0].get_legend_handles_labels()
        extra = _mode_legend_handles(log)
        fig.legend(list(handles) + extra, list(labels) + [h.get_label() for h in extra],
                   loc="outside right center", frameon=False, fontsize=8)
    fig.suptitle("Formation errors of the followers: relative distance and bearing to the "
                 "predecessor, and distance to the slot", fontsize=11)
    return _save(fig, path, plt)


def _fig7(log: Mapping[str, Any], path: Path, plt: Any) -> Path:
    t, robots, limited = log["t"], log["robots"], log["steering_limited"]
    lim = _limits(log)
    N = robots.shape[1]
    fig, axes = _time_figure(plt, 2, height=2.9)
    for i in range(N):
        st = _robot_style(i)
        axes[0, 0].plot(t, np.degrees(robots[:, i, 2]), label=_robot_label(i), **st)
        axes[1, 0].plot(t, np.degrees(robots[:, i, 3]), label=_robot_label(i), **st)
    pm = math.degrees(lim["phi_max"])
    for sgn in (1, -1):
        axes[1, 0].axhline(sgn * pm, color="black", lw=1.0, ls="--")
        axes[0, 0].axhline(sgn * 90.0, color="0.3", lw=0.8, ls="-.")
    axes[1, 0].text(t[-1], pm, f" \u00b1{pm:g}\u00b0", va="center", fontsize=8)
    axes[0, 0].text(t[-1], 90.0, " \u00b190\u00b0", va="center", fontsize=8)
    ti, ri = np.nonzero(limited)
    extra = list(_mode_legend_handles(log))
    if len(ti):
        sc = axes[1, 0].scatter(t[ti], np.degrees(robots[ti, ri, 3]), marker="o", s=9,
                                fc="none", ec="black", lw=0.6, zorder=6,
                                label="steering limit active")
        extra.append(sc)
    theta_max = float(np.nanmax(np.abs(np.degrees(robots[..., 2])))) if N else 0.0
    axes[0, 0].set_ylim(-max(100.0, 1.1 * theta_max), max(100.0, 1.1 * theta_max))
    axes[1, 0].set_ylim(-1.2 * pm, 1.2 * pm)
    axes[0, 0].set_ylabel("body angle \u03b8 [deg]")
    axes[1, 0].set_ylabel("steering angle \u03c6 [deg]")
    _finish_time_axes(axes, log)
    _robot_legend(fig, axes[0], N, extra)
    fig.suptitle(f"Body and steering angles (steering limit \u00b1{pm:g}\u00b0)", fontsize=11)
    return _save(fig, path, plt)


def _fig8(log: Mapping[str, Any], path: Path, plt: Any) -> Path:
    t, applied, sat = log["t"], log["applied"], log["saturated"]
    lim = _limits(log)
    C = lim["C"]
    N = applied.shape[1]
    fig, axes = _time_figure(plt, 3, height=2.9, ratios=(1.0, 1.0, 0.25 + 0.06 * N))
    series = (applied[..., 0], applied[..., 1] / C)
    limits = (lim["tau1_max"], lim["tau2_max"] / C)
    for i in range(N):
        st = _robot_style(i)
        for r in range(2):
            axes[r, 0].plot(t, series[r][:, i], label=_robot_label(i), **st)
    for r in range(2):
        ax = axes[r, 0]
        for sgn in (1, -1):
            ax.axhline(sgn * limits[r], color="black", lw=1.0, ls="--")
        ax.text(t[-1], limits[r], f" \u00b1{limits[r]:g}", va="center", fontsize=8)
        ax.set_ylim(-1.25 * limits[r], 1.25 * limits[r])
    _event_raster(axes[2, 0], t, sat, "0.2", "saturated (eq 13)")
    frac = 100.0 * float(sat.mean())
    axes[0, 0].set_ylabel("driving force \u03c4\u2081 [N]")
    axes[1, 0].set_ylabel(f"steering torque \u03c4\u2082/C [N m]\n(C = {C:g})")
    axes[2, 0].set_ylabel("saturated\nsteps", fontsize=8)
    _finish_time_axes(axes, log)
    _robot_legend(fig, axes[0], N, _mode_legend_handles(log))
    fig.suptitle(f"Applied driving force and steering torque with the saturation limits; "
                 f"saturated steps marked ({frac:.1f}% of robot-steps)", fontsize=11)
    return _save(fig, path, plt)


def make_figures(npz_path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the five PNG figures (names in :data:`FIGURE_NAMES`) into ``out_dir``."""
    log = load_trajectory(npz_path)
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    makers = (_fig4, _fig5, _fig6, _fig7, _fig8)
    with plt.rc_context({"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9}):
        return [maker(log, out / name, plt) for maker, name in zip(makers, FIGURE_NAMES,
                                                                     strict=True)]


# ---------------------------------------------------------------------------- video
def _frames(log: Mapping[str, Any], every: int, trail_seconds: float) -> Any:
    t, robots = log["t"], log["robots"]
    dt = float(np.median(np.diff(t)))
    trail_n = max(2, int(round(trail_seconds / dt)))
    for k in range(0, len(t), every):
        a = max(0, k - trail_n + 1)
        yield RenderFrame(
            robots=robots[k],
            length=float(log["length"]),
            width=float(log["width"]),
            wheelbase=float(log["wheelbase"]),
            slots=log["slot"][k],
            trails=np.swapaxes(robots[a:k + 1, :, :2], 0, 1),
            mode_name=_mode_name(log, int(log["mode"][k])),
            time=float(t[k]),
            leader=0,
        )._replace(**_frame_obstacles(log, k))


def _geometry(log: Mapping[str, Any]) -> tuple | None:
    """The log's obstacle geometry ``(kind, shape, angle)``, or None (all circles)."""
    if "obstacle_kind" not in log:
        return None
    return (np.asarray(log["obstacle_kind"]), np.asarray(log["obstacle_shape"]),
            np.asarray(log["obstacle_angle"]))


def _frame_obstacles(log: Mapping[str, Any], k: int) -> dict[str, Any]:
    """The :class:`RenderFrame` obstacle fields at step k (circles and outlines)."""
    geo = _geometry(log)
    if geo is None:
        return {"obstacles": log["obstacles"][k]}
    circles, outlines = obstacle_drawing(log["obstacles"][k, :, :2], *geo)
    return {"obstacles": circles, "obstacle_outlines": outlines}


def _obstacle_patch(log: Mapping[str, Any], k: int, at, **style) -> Any:
    """A matplotlib patch of obstacle k at ``at`` = (x, y, bounding radius): its circle, or
    the outline polygon of another kind."""
    from matplotlib.patches import Circle, Polygon

    geo = _geometry(log)
    if geo is None or int(geo[0][k]) == CIRCLE:
        return Circle((at[0], at[1]), at[2], **style)
    return Polygon(outline(geo[0][k], geo[1][k], geo[2][k], at[:2]), closed=True, **style)


def _auto_meters(log: Mapping[str, Any], aspect: float) -> float:
    """Width [m] of the follow view that keeps the whole formation (and a margin) in sight."""
    xy = log["robots"][..., :2]
    rel = xy - np.nanmean(xy, axis=1, keepdims=True)
    half = np.nanmax(np.abs(rel), axis=(0, 1)) if xy.shape[1] > 1 else np.array([1.0, 1.0])
    need = max(2 * half[0] + 3.0, (2 * half[1] + 3.0) * aspect)
    return float(np.clip(need, 6.0, 60.0))


def make_video(
    npz_path: str | Path,
    out_path: str | Path,
    fps: int = 20,
    every: int | None = None,
    width: int = 640,
    height: int = 480,
    trail_seconds: float = 10.0,
    meters_visible: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render every ``every``-th step of the log through :class:`carformation_env.render.Renderer`
    (follow view, trails, slots, mode and time) into an mp4 at ``fps``.

    ``every=None`` picks real time (every = round(1 / (fps dt))). If ffmpeg (imageio-ffmpeg) is
    unavailable, a GIF is written next to ``out_path`` instead, with a warning, and its path is
    returned. ``progress(done, total)`` is called after each frame written. Returns the path
    written.
    """
    log = load_trajectory(npz_path)
    try:
        import imageio.v2 as iio2
        import imageio.v3 as iio3
    except ImportError as err:
        raise ImportError(PLOT_HINT) from err

    dt = float(np.median(np.diff(log["t"])))
    if every is None:
        every = max(1, int(round(1.0 / (fps * dt))))
    if int(every) < 1:
        raise ValueError(f"every must be >= 1, got {every!r}")
    every = int(every)
    if meters_visible is None:
        meters_visible = _auto_meters(log, width / height)
    renderer = Renderer(width=width, height=height, meters_visible=meters_visible)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)

    writer = None
    if out.suffix.lower() != ".gif":
        try:
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()
            writer = iio2.get_writer(out, fps=fps, codec="libx264", quality=7,
                                     macro_block_size=2, ffmpeg_log_level="error")
        except Exception as err:  # noqa: BLE001 - any ffmpeg problem means "use GIF"
            gif = out.with_suffix(".gif")
            warnings.warn(f"ffmpeg unavailable ({err}); writing a GIF to {gif} instead of {out}",
                          RuntimeWarning, stacklevel=2)
            out = gif
    total = len(range(0, len(log["t"]), every))
    frames = ((k + 1, renderer.render_rgb(f))
              for k, f in enumerate(_frames(log, every, trail_seconds)))
    try:
        if writer is not None:
            for done, img in frames:
                writer.append_data(img)
                if progress is not None:
                    progress(done, total)
        else:
            with iio3.imopen(out, "w", plugin="pillow") as gif_file:
                for done, img in frames:
                    gif_file.write(img, duration=1000.0 / fps, loop=0)
                    if progress is not None:
                        progress(done, total)
    finally:
        if writer is not None:
            writer.close()
        renderer.close()
    return out


# ---------------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.plots",
        description="Figures 4-8 and a video from a trajectory log (trajectory.npz).",
    )
    parser.add_argument("trajectory", type=Path, help="path to trajectory.npz")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: the log's directory)")
    parser.add_argument("--no-video", action="store_true", help="write only the figures")
    parser.add_argument("--fps", type=int, default=20, help="video frames per second")
    parser.add_argument("--every", type=int, default=None,
                        help="render every k-th step (default: real time)")
    args = parser.parse_args(argv)
    out = args.out if args.out is not None else args.trajectory.parent
    for p in make_figures(args.trajectory, out):
        print(p)
    if not args.no_video:
        print(make_video(args.trajectory, out / "trajectory.mp4", fps=args.fps, every=args.every))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
