"""Top-down drawing of one frame of the formation, from plain arrays.

The renderer only *reads*: it takes a :class:`RenderFrame` (NumPy arrays and scalars, no
simulator objects), never writes to its arrays, and keeps no simulation state of its own. The
environments build a frame from their state; ``baselines.plots`` builds frames from a trajectory
log. pygame is imported lazily, on the first draw, so importing this module costs nothing and
needs no pygame (install it with ``pip install "carformation-env[render]"``).

What is drawn (world frame: x right, y up, metres):

* each robot as its body rectangle (``length`` x ``width``, centred on the reference point c,
  midway between the axles), with the two rear wheels at ``-wheelbase/2`` along the body axis and
  the two front wheels at ``+wheelbase/2``, turned by the steering angle (heading theta + phi);
  the leader in orange, followers in blue, robots flagged in ``collided`` in red;
* obstacles to scale: circles as filled circles of their true radius, every other kind
  (rectangles, walls) as its filled outline polygon from the geometry seam
  (:func:`carformation_env.obstacles.outline`; :func:`obstacle_drawing` splits a state's
  obstacles into the two);
* desired slots as small green crosses (the leader's, its path reference, in dark orange),
  trails as polylines (NaN points are skipped);
* a 1 m grid, a scale bar in metres, and the formation mode and time as text (skipped if
  pygame's font module is unavailable).

View: by default the camera follows the centroid of the robots with a fixed scale of
``width / meters_visible`` pixels per metre; ``view=(xmin, xmax, ymin, ymax)`` fixes the window
instead (the largest scale at which the whole box fits, centred).

Headless use: :meth:`Renderer.render_rgb` draws on an off-screen ``pygame.Surface`` and never
initialises pygame's display, so it needs no display and sets no video driver. Only
:meth:`Renderer.render_human` opens a window; on Linux with neither ``DISPLAY`` nor
``WAYLAND_DISPLAY`` set (and no ``SDL_VIDEODRIVER`` chosen by the user) it raises
:class:`NoDisplayError` (:func:`check_display`; the environments check at construction with
``render_mode="human"``): render headless with ``render_mode="rgb_array"``. The module never
changes ``os.environ``; pygame's import banner is swallowed by redirecting stdout during the
import.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any, NamedTuple

import numpy as np

__all__ = ["RenderFrame", "Renderer", "INSTALL_HINT", "COLORS", "NoDisplayError",
           "check_display", "world_frame", "obstacle_drawing"]

INSTALL_HINT = 'pygame is required for rendering: pip install "carformation-env[render]"'

Color = tuple[int, int, int]

COLORS: dict[str, Color] = {
    "background": (246, 246, 242),
    "grid": (226, 226, 220),
    "leader": (232, 128, 20),
    "follower": (40, 104, 190),
    "collided": (214, 30, 44),
    "outline": (25, 25, 30),
    "wheel": (20, 20, 22),
    "obstacle": (112, 112, 118),
    "obstacle_edge": (60, 60, 66),
    "slot": (30, 150, 70),
    "text": (20, 20, 24),
    "panel": (255, 255, 255),
}
"""RGB colours used by the renderer (tests read them to check pixels)."""

_TRAIL_MIX = 0.55  # trail colour = robot colour mixed this far towards the background
_WHEEL_LENGTH = 0.27  # wheel length as a fraction of the body length
_WHEEL_WIDTH = 0.15  # wheel width as a fraction of the body width


class RenderFrame(NamedTuple):
    """Everything one picture needs, as plain arrays (all lengths in metres, angles in rad).

    Only ``robots`` and the three body dimensions are required; the rest may be ``None``.
    """

    robots: np.ndarray
    """(N, 5) reduced states [x, y, theta, phi, u]; (x, y) is the centre c between the axles."""
    length: float
    """Body length d [m]."""
    width: float
    """Body width w [m]."""
    wheelbase: float
    """Axle-to-axle distance l [m]."""
    obstacles: np.ndarray | None = None
    """(K, 3) circles [x, y, radius]; K may be 0."""
    obstacle_outlines: tuple | None = None
    """Other obstacles (rectangles, walls): a sequence of (P, 2) outline polygons [m], or
    None."""
    slots: np.ndarray | None = None
    """(N, 2) desired positions (rows with NaN are skipped), or None."""
    trails: np.ndarray | None = None
    """(N, T, 2) past positions, oldest first (NaN points are skipped), or None."""
    mode_name: str = ""
    """Formation mode shown in the text line."""
    time: float = 0.0
    """Simulation time [s] shown in the text line."""
    leader: int = 0
    """Index of the leader (drawn in the leader colour)."""
    collided: np.ndarray | None = None
    """(N,) bool, robots drawn in the collision colour, or None."""


View = Any  # None | "follow" | (xmin, xmax, ymin, ymax)


def obstacle_drawing(positions, kind, shape, angle) -> tuple[np.ndarray, tuple]:
    """What to draw of K obstacles (``(K, 2)`` centres and the geometry arrays of
    ``world.WorldState``): the circles ``(Kc, 3)`` [x, y, r] and the outline polygons
    (:func:`carformation_env.obstacles.outline`) of every other kind."""
    from carformation_env import obstacles

    kind = np.asarray(kind).reshape(-1)
    shape = np.asarray(shape, dtype=np.float64).reshape(-1, 2)
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    circ = kind == obstacles.CIRCLE
    circles = np.concatenate((pos[circ], shape[circ, :1]), axis=1)
    outlines = tuple(obstacles.outline(kind[k], shape[k], np.asarray(angle).reshape(-1)[k],
                                       pos[k]) for k in np.flatnonzero(~circ))
    return circles, outlines


def world_frame(state: Any, slots: np.ndarray, vehicle: Any, mode_names: Any, *,
                env: int | None = None, trails: np.ndarray | None = None,
                collided: np.ndarray | None = None) -> RenderFrame:
    """The :class:`RenderFrame` of a ``world.WorldState`` and the controller's ``slots``; of
    environment ``env`` of a batched state (leading axis B) if given. Only reads."""
    def pick(a: Any) -> Any:
        return a if env is None else np.asarray(a)[env]

    circles, outlines = obstacle_drawing(pick(state.obstacle_positions),
                                         pick(state.obstacle_kind), pick(state.obstacle_shape),
                                         pick(state.obstacle_angle))
    return RenderFrame(
        robots=pick(state.robots), length=vehicle.length, width=vehicle.width,
        wheelbase=vehicle.wheelbase, obstacles=circles, obstacle_outlines=outlines,
        slots=pick(slots), trails=trails, mode_name=mode_names[int(pick(state.mode))],
        time=float(pick(state.t)), collided=collided)


class NoDisplayError(RuntimeError):
    """``render_mode="human"`` without a display to open a window on."""


def check_display() -> None:
    """Raise :class:`NoDisplayError` on Linux when no display is available: neither ``DISPLAY``
    nor ``WAYLAND_DISPLAY`` is set, and the user chose no ``SDL_VIDEODRIVER`` (setting it, e.g.
    to ``dummy`` for an invisible window, is the user's decision; this module never sets it)."""
    env = os.environ
    if (sys.platform.startswith("linux") and not env.get("DISPLAY")
            and not env.get("WAYLAND_DISPLAY") and not env.get("SDL_VIDEODRIVER")):
        raise NoDisplayError(
            'render_mode="human" needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is '
            'set. Render headless with render_mode="rgb_array" (frames as arrays; '
            "gymnasium.wrappers.RecordVideo writes a video), or set SDL_VIDEODRIVER=dummy "
            "yourself for an invisible window")


def _import_pygame() -> Any:
    """Import pygame on first use, with an install hint if it is missing; its banner (printed
    unless ``PYGAME_HIDE_SUPPORT_PROMPT`` is set) is swallowed, ``os.environ`` left alone."""
    import contextlib
    import io

    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import pygame
            import pygame.gfxdraw  # noqa: F401 - antialiased outlines
    except ImportError as err:  # pragma: no cover - exercised via monkeypatched import
        raise ImportError(INSTALL_HINT) from err
    return pygame


def _as_array(value: Any, name: str, shape_tail: tuple[int, ...], ndim: int) -> np.ndarray:
    """A read-only float view of ``value`` checked to have ``ndim`` axes ending in shape_tail."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != ndim or arr.shape[arr.ndim - len(shape_tail):] != shape_tail:
        want = "(" + ", ".join(["*"] * (ndim - len(shape_tail)) + [str(s) for s in shape_tail])
        raise ValueError(f"RenderFrame.{name} must have shape {want}), got {arr.shape}")
    return arr


def _mix(color: Color, other: Color, amount: float) -> Color:
    return tuple(int(round(c + (o - c) * amount)) for c, o in zip(color, other, strict=True))


def _nice_length(target: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``target`` (for the scale bar)."""
    if target <= 0 or not math.isfinite(target):
        return 1.0
    exp = math.floor(math.log10(target))
    for mant in (5.0, 2.0, 1.0):
        if mant * 10.0**exp <= target:
            return mant * 10.0**exp
    return 10.0**exp


class Renderer:
    """Draws :class:`RenderFrame` objects to RGB arrays or a window.

    Parameters
    ----------
    width, height:
        Picture size in pixels.
    view:
        ``None`` or ``"follow"``: centred on the robots' centroid at a fixed scale;
        ``(xmin, xmax, ymin, ymax)`` in metres: a fixed window.
    meters_visible:
        Width of the world shown in follow mode [m] (sets pixels per metre).
    grid:
        Draw a 1 m grid (helps to see motion when the camera follows).
    """

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        view: View = None,
        meters_visible: float = 12.0,
        grid: bool = True,
    ) -> None:
        if int(width) < 16 or int(height) < 16:
            raise ValueError(f"Renderer width and height must be >= 16 px, got {width}x{height}")
        if not (isinstance(meters_visible, (int, float)) and meters_visible > 0):
            raise ValueError(f"Renderer.meters_visible must be > 0, got {meters_visible!r}")
        if view is not None and view != "follow":
            try:
                xmin, xmax, ymin, ymax = (float(v) for v in view)
            except (TypeError, ValueError) as err:
                raise ValueError(
                    f"Renderer.view must be None, 'follow' or (xmin, xmax, ymin, ymax), "
                    f"got {view!r}"
                ) from err
            if not (xmax > xmin and ymax > ymin):
                raise ValueError(f"Renderer.view needs xmax > xmin and ymax > ymin, got {view!r}")
            view = (xmin, xmax, ymin, ymax)
        self.width = int(width)
        self.height = int(height)
        self.view = view
        self.meters_visible = float(meters_visible)
        self.grid = bool(grid)
        self._pg: Any = None
        self._fonts: tuple[Any, Any] | None = None
        self._font_failed = False
        self._window: Any = None
        self._clock: Any = None

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the settings only; pygame objects (module, fonts, window) are re-made."""
        state = self.__dict__.copy()
        state.update(_pg=None, _fonts=None, _font_failed=False, _window=None, _clock=None)
        return state

    # ------------------------------------------------------------------ geometry
    def camera(self, frame: RenderFrame) -> tuple[float, float, float]:
        """(centre x [m], centre y [m], pixels per metre) used for ``frame``."""
        if self.view is None or self.view == "follow":
            robots = _as_array(frame.robots, "robots", (5,), 2)
            xy = robots[:, :2]
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            cx, cy = (xy.mean(axis=0) if len(xy) else (0.0, 0.0))
            return float(cx), float(cy), self.width / self.meters_visible
        xmin, xmax, ymin, ymax = self.view
        ppm = min(self.width / (xmax - xmin), self.height / (ymax - ymin))
        return 0.5 * (xmin + xmax), 0.5 * (ymin + ymax), ppm

    def world_to_pixel(self, frame: RenderFrame, xy: np.ndarray) -> np.ndarray:
        """Pixel coordinates (column, row), as floats, of world points ``xy`` (..., 2) [m]."""
        cx, cy, ppm = self.camera(frame)
        return self._to_px(np.asarray(xy, dtype=float), cx, cy, ppm)

    def _to_px(self, xy: np.ndarray, cx: float, cy: float, ppm: float) -> np.ndarray:
        col = self.width / 2.0 + (xy[..., 0] - cx) * ppm
        row = self.height / 2.0 - (xy[..., 1] - cy) * ppm
        return np.stack([col, row], axis=-1)

    def _on_surface(self, px: np.ndarray, margin: float) -> bool:
        """Whether a shape of half-size ``margin`` px centred at ``px`` touches the surface."""
        return bool(-margin <= px[0] <= self.width + margin
                    and -margin <= px[1] <= self.height + margin)

    # ------------------------------------------------------------------ drawing
    def _pygame(self) -> Any:
        if self._pg is None:
            self._pg = _import_pygame()
        return self._pg

    def _get_fonts(self) -> tuple[Any, Any] | None:
        if self._fonts is None and not self._font_failed:
            pg = self._pygame()
            try:
                pg.font.init()
                size = max(12, self.height // 26)
                self._fonts = (pg.font.Font(None, size + 4), pg.font.Font(None, size))
            except Exception:  # noqa: BLE001 - any font failure means "no text"
                self._font_failed = True
        return self._fonts

    def draw(self, frame: RenderFrame) -> Any:
        """Draw ``frame`` onto a new off-screen ``pygame.Surface`` and return it."""
        pg = self._pygame()
        robots = _as_array(frame.robots, "robots", (5,), 2)
        n = robots.shape[0]
        obstacles = (
            np.zeros((0, 3)) if frame.obstacles is None
            else _as_array(frame.obstacles, "obstacles", (3,), 2)
        )
        slots = None if frame.slots is None else _as_array(frame.slots, "slots", (2,), 2)
        trails = None if frame.trails is None else _as_array(frame.trails, "trails", (2,), 3)
        collided = (
            np.zeros(n, dtype=bool) if frame.collided is None
            else np.asarray(frame.collided, dtype=bool).reshape(-1)
        )
        if collided.shape != (n,):
            raise ValueError(f"RenderFrame.collided must have shape ({n},), got {collided.shape}")
        for name, arr in (("slots", slots), ("trails", trails)):
            if arr is not None and arr.shape[0] != n:
                raise ValueError(
                    f"RenderFrame.{name} has {arr.shape[0]} rows but robots has {n}"
                )
        length, width, wheelbase = float(frame.length), float(frame.width), float(frame.wheelbase)
        for name, val in (("length", length), ("width", width), ("wheelbase", wheelbase)):
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"RenderFrame.{name} must be finite and > 0, got {val!r}")

        cx, cy, ppm = self.camera(frame)
        surf = pg.Surface((self.width, self.height))
        surf.fill(COLORS["background"])
        if self.grid:
            self._draw_grid(pg, surf, cx, cy, ppm)

        def colour_of(i: int) -> Color:
            if collided[i]:
                return COLORS["collided"]
            return COLORS["leader"] if i == int(frame.leader) else COLORS["follower"]

        # Trails under everything else.
        if trails is not None:
            for i in range(n):
                self._draw_polyline(pg, surf, trails[i], cx, cy, ppm,
                                    _mix(colour_of(i), COLORS["background"], _TRAIL_MIX))
        for ox, oy, r in obstacles:
            if not np.all(np.isfinite((ox, oy, r))):
                continue
            centre = self._to_px(np.array([ox, oy]), cx, cy, ppm)
            if not self._on_surface(centre, r * ppm):
                continue  # off the picture (pixel coordinates may not fit pygame's 16 bits)
            rad = max(1, int(round(r * ppm)))
            c = (int(round(centre[0])), int(round(centre[1])))
            pg.draw.circle(surf, COLORS["obstacle"], c, rad)
            pg.draw.circle(surf, COLORS["obstacle_edge"], c, rad, width=max(1, rad // 12))
            if rad < 2000:
                pg.gfxdraw.aacircle(surf, c[0], c[1], rad, COLORS["obstacle_edge"])
        for poly in frame.obstacle_outlines or ():
            pts = _as_array(poly, "obstacle_outlines", (2,), 2)
            if len(pts) < 3 or not np.all(np.isfinite(pts)):
                continue
            px = self._to_px(pts, cx, cy, ppm)
            mid = px.mean(axis=0)
            if not self._on_surface(mid, float(np.abs(px - mid).max())):
                continue  # off the picture
            px = np.clip(px, -30000, 30000)  # (distorts only far off the picture)
            corners = [(int(round(a)), int(round(b))) for a, b in px]
            pg.draw.polygon(surf, COLORS["obstacle"], corners)
            pg.draw.polygon(surf, COLORS["obstacle_edge"], corners, width=1)
        if slots is not None:
            arm = max(3, int(round(0.06 * ppm)))
            for i in range(n):
                if not np.all(np.isfinite(slots[i])):
                    continue
                # The leader's "slot" is its path reference: drawn in a darker leader colour.
                colour = (COLORS["slot"] if i != int(frame.leader)
                          else _mix(COLORS["leader"], (0, 0, 0), 0.25))
                sx, sy = self._to_px(slots[i], cx, cy, ppm)
                sx, sy = int(round(sx)), int(round(sy))
                pg.draw.line(surf, colour, (sx - arm, sy - arm), (sx + arm, sy + arm), 2)
                pg.draw.line(surf, colour, (sx - arm, sy + arm), (sx + arm, sy - arm), 2)
        # Followers first, leader on top.
        order = [i for i in range(n) if i != int(frame.leader)]
        if 0 <= int(frame.leader) < n:
            order.append(int(frame.leader))
        reach = (length + width) * ppm  # beyond it a car centre's body is off the picture
        for i in order:
            if np.all(np.isfinite(robots[i, :4])) and self._on_surface(
                    self._to_px(robots[i, :2], cx, cy, ppm), reach):
                self._draw_robot(pg, surf, robots[i], length, width, wheelbase, cx, cy, ppm,
                                 colour_of(i))
        self._draw_scale_bar(pg, surf, ppm)
        self._draw_text(surf, frame)
        return surf

    def render_rgb(self, frame: RenderFrame) -> np.ndarray:
        """The frame as a uint8 array of shape (height, width, 3); needs no display."""
        pg = self._pygame()
        surf = self.draw(frame)
        arr = pg.surfarray.array3d(surf)  # (W, H, 3)
        return np.ascontiguousarray(np.transpose(arr, (1, 0, 2)), dtype=np.uint8)

    def render_human(self, frame: RenderFrame, fps: float = 20.0) -> None:
        """Show the frame in a pygame window and wait to keep ``fps`` frames per second."""
        if self._window is None:
            check_display()
        pg = self._pygame()
        surf = self.draw(frame)
        if self._window is None:
            pg.display.init()
            pg.display.set_caption("carformation-env")
            self._window = pg.display.set_mode((self.width, self.height))
            self._clock = pg.time.Clock()
        for event in pg.event.get():
            if event.type == pg.QUIT:
                self.close()
                return
        self._window.blit(surf, (0, 0))
        pg.display.flip()
        if fps and fps > 0:
            self._clock.tick(fps)

    def close(self) -> None:
        """Close the window, if one is open (off-screen rendering needs no cleanup)."""
        if self._window is not None and self._pg is not None:
            self._pg.display.quit()
        self._window = None
        self._clock = None

    # ------------------------------------------------------------------ pieces
    def _draw_grid(self, pg: Any, surf: Any, cx: float, cy: float, ppm: float) -> None:
        step = 1.0 if ppm >= 8 else _nice_length(80.0 / ppm)
        half_w, half_h = self.width / (2 * ppm), self.height / (2 * ppm)
        for gx in np.arange(math.floor((cx - half_w) / step) * step, cx + half_w + step, step):
            col = int(round(self.width / 2 + (gx - cx) * ppm))
            pg.draw.line(surf, COLORS["grid"], (col, 0), (col, self.height - 1))
        for gy in np.arange(math.floor((cy - half_h) / step) * step, cy + half_h + step, step):
            row = int(round(self.height / 2 - (gy - cy) * ppm))
            pg.draw.line(surf, COLORS["grid"], (0, row), (self.width - 1, row))

    def _draw_polyline(self, pg: Any, surf: Any, pts: np.ndarray, cx: float, cy: float,
                       ppm: float, colour: Color) -> None:
        ok = np.all(np.isfinite(pts), axis=1)
        px = self._to_px(pts, cx, cy, ppm)
        # Split at NaN gaps so that missing points do not join distant segments.
        run: list[tuple[float, float]] = []
        for good, p in zip(ok, px, strict=True):
            if good:
                run.append((float(p[0]), float(p[1])))
            elif run:
                if len(run) > 1:
                    pg.draw.lines(surf, colour, False, run, 2)
                run = []
        if len(run) > 1:
            pg.draw.lines(surf, colour, False, run, 2)

    def _draw_robot(self, pg: Any, surf: Any, state: np.ndarray, length: float, width: float,
                    wheelbase: float, cx: float, cy: float, ppm: float, colour: Color) -> None:
        x, y, theta, phi = (float(v) for v in state[:4])
        c, s = math.cos(theta), math.sin(theta)
        fwd, left = np.array([c, s]), np.array([-s, c])
        centre = np.array([x, y])

        def rect(mid: np.ndarray, ax: np.ndarray, half_l: float, half_w: float) -> list:
            perp = np.array([-ax[1], ax[0]])
            corners = [mid + ax * half_l + perp * half_w, mid - ax * half_l + perp * half_w,
                       mid - ax * half_l - perp * half_w, mid + ax * half_l - perp * half_w]
            return [tuple(p) for p in self._to_px(np.array(corners), cx, cy, ppm)]

        # Wheels: at least 4 x 2 px so that they stay visible when zoomed out.
        wl = max(_WHEEL_LENGTH * length, 4.0 / ppm) / 2.0
        ww = max(_WHEEL_WIDTH * width, 2.0 / ppm) / 2.0
        steer = np.array([math.cos(theta + phi), math.sin(theta + phi)])
        for side in (+1.0, -1.0):
            hub = centre - fwd * wheelbase / 2.0 + left * side * width / 2.0
            pg.draw.polygon(surf, COLORS["wheel"], rect(hub, fwd, wl, ww))
        body = rect(centre, fwd, length / 2.0, width / 2.0)
        pg.draw.polygon(surf, colour, body)
        pg.gfxdraw.aapolygon(surf, body, COLORS["outline"])
        # Windscreen stripe near the front marks the heading even when the wheels are tiny.
        front = centre + fwd * length * 0.3
        stripe = rect(front, fwd, length * 0.06, width * 0.36)
        pg.draw.polygon(surf, _mix(colour, (255, 255, 255), 0.55), stripe)
        for side in (+1.0, -1.0):
            hub = centre + fwd * wheelbase / 2.0 + left * side * width / 2.0
            pg.draw.polygon(surf, COLORS["wheel"], rect(hub, steer, wl, ww))

    def _draw_scale_bar(self, pg: Any, surf: Any, ppm: float) -> None:
        metres = _nice_length(0.2 * self.width / ppm)
        length_px = int(round(metres * ppm))
        x0, y0 = 12, self.height - 14
        pg.draw.line(surf, COLORS["text"], (x0, y0), (x0 + length_px, y0), 3)
        for xe in (x0, x0 + length_px):
            pg.draw.line(surf, COLORS["text"], (xe, y0 - 6), (xe, y0 + 1), 2)
        fonts = self._get_fonts()
        if fonts is not None:
            label = f"{metres:g} m"
            img = fonts[1].render(label, True, COLORS["text"])
            surf.blit(img, (x0 + length_px // 2 - img.get_width() // 2, y0 - 8 - img.get_height()))

    def _draw_text(self, surf: Any, frame: RenderFrame) -> None:
        fonts = self._get_fonts()
        if fonts is None:
            return
        pg = self._pygame()
        parts = []
        if frame.mode_name:
            parts.append(str(frame.mode_name).replace("_", " "))
        parts.append(f"t = {float(frame.time):.2f} s")
        img = fonts[0].render("   ".join(parts), True, COLORS["text"])
        pad = 5
        panel = pg.Surface((img.get_width() + 2 * pad, img.get_height() + 2 * pad))
        panel.fill(COLORS["panel"])
        panel.set_alpha(200)
        surf.blit(panel, (6, 6))
        surf.blit(img, (6 + pad, 6 + pad))
