"""The paper's claims on the layouts a user would try next: a stress family beside the placement
family.

Usage::

    python -m baselines.stress_family [--backend compiled] [--preset paper-calibrated]
                                      [--part tuned|held-out|all] [--json out.json]
                                      [--write-docs docs/paper-reproduction.md]

Every member starts as the paper's run (robots in arrowhead, leader at 0.5 m/s, Table 1's
formations and the default preset) and changes one thing; each is judged by
:func:`baselines.paper_run.compute_metrics` against the same scenario without obstacles
(heading relative to the path's, settling as excess over the obstacle-free run), with one
allowed round trip per obstacle passage (``passages`` = the number of obstacles met):

``robots``
    N = 3, 5, 9 or 12 robots (the built-in formations are defined for any N), a central
    obstacle at x = 8.4 m with lateral offset ``dy``, with or without the flanking pair;
``moving``
    one obstacle (r = 0.3 m) at constant velocity: ``crossing`` the path at x = 10 m at an angle
    (90 deg: from the right, -90: from the left, 45 and -45 with the formation, 135 and -135
    against it), ``head-on`` (towards the formation along the path, offset ``dy``, met by the
    leader at 16 s) and ``overtaking`` (ahead on the path, slower than the formation, 6 m ahead
    at the start);
``curved``
    the leader on the shipped curved paths (the ``circle`` scenario's circle, R = 5 m at
    0.4 m/s; the ``random_obstacles`` scenario's sinusoid, A = 1 m, period 30 s, 0.5 m/s; a
    polyline with two corners of 31 deg rounded at 3 m, 0.5 m/s) with the paper's seven robots,
    one obstacle on the path where the leader is at ``t_obstacle``, offset ``dy`` along the
    path's left normal;
``sequence``
    two or three obstacles along the straight path, ``spacing`` apart from x = 8.4 m, with
    alternating offsets.

Every run lasts until at least :data:`AFTER_MEETING` (60 s) after its leader meets the (last)
obstacle (at least the paper run's 70 s; the ``robots`` members 100 s, overtaking 90 s), so the
return to the arrowhead and the 30 s settling window after the last switch fit in the run: a run
cut off 20 s after its last switch could not show settling within 30 s.

As in :mod:`baselines.placement_family`, a **tuned** part was looked at while choosing the
controller's parameters and a **held-out** part (other values of every axis) was not; both are
reported. Besides the claims the command reports the two kinds of failure the issue names first:
a robot *spinning* (heading more than 180 deg from the path's at its own place,
:func:`baselines.paper_run.heading_deviation`, as the ``theta`` claim) and *chattering* (more
than one round trip of formation changes per obstacle passage; the ``trips`` claim).
``--write-docs FILE`` replaces the section between ``<!-- stress-family:begin -->`` and
``<!-- stress-family:end -->``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from baselines.placement_family import (
    PARTS,
    SHORT,
    claim_counts,
    evaluate,
    family_parser,
    write_outputs,
)
from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.presets import DEFAULT_PRESET
from carformation_env.scenario import ObstacleSpec, Scenario, paper_scenario

__all__ = ["KINDS", "TUNED", "HELD_OUT", "PATHS", "SPIN_DEG", "family", "markdown", "main"]

KINDS = ("robots", "moving", "curved", "sequence")
SPIN_DEG = 180.0
"""[deg], a robot whose heading gets further than this from the path's (at its own place) is
*spinning*."""
FLANK = ((10.5, 2.3), (10.5, -2.3))
"""[m], the paper run's flanking obstacles (r = 0.4 m)."""
PATHS = {
    "circle": PathSpec("circle", center=(0.0, 5.0), radius=5.0, speed=0.4),
    "sinusoid": PathSpec("sinusoid", speed=0.5, amplitude=1.0, period=30.0),
    "polyline": PathSpec("polyline", speed=0.5, corner_radius=3.0,
                         waypoints=((0.0, 0.0), (12.0, 0.0), (22.0, 6.0), (40.0, 6.0))),
}
"""The curved leader paths (circle: the shipped ``circle`` scenario's; sinusoid: the shipped
``random_obstacles`` scenario's; polyline: two corners of 31 deg, rounded at 3 m)."""
TUNED: dict[str, dict[str, tuple]] = {
    "robots": {"n": (3, 5, 9, 12), "dy": (-0.3, 0.1, 0.3), "case": ((0.3, False), (0.3, True))},
    "crossing": {"angle": (90, -90, 45, -45, 135, -135), "speed": (0.2, 0.3),
                 "t_cross": (18.0, 24.0)},
    "head-on": {"speed": (0.1, 0.2), "dy": (0.1, -0.3)},
    "overtaking": {"speed": (0.1, 0.2), "dy": (0.1, -0.3)},
    "curved": {"path": tuple(PATHS), "t_obstacle": (16.0, 30.0), "dy": (-0.2, 0.2)},
    "sequence": {"count": (2, 3), "spacing": (6.0, 10.0),
                 "dy": ((0.1, -0.2, 0.3), (-0.3, 0.2, -0.1))},
}
"""Tuned part: the values of each axis (``robots`` case: (radius, flanking pair))."""
HELD_OUT: dict[str, dict[str, tuple]] = {
    "robots": {"n": (3, 5, 9, 12), "dy": (-0.15, 0.25), "case": ((0.25, False), (0.45, True))},
    "crossing": {"angle": (60, -60, 120, -120), "speed": (0.25, 0.35), "t_cross": (21.0,)},
    "head-on": {"speed": (0.15, 0.25), "dy": (-0.1, 0.25)},
    "overtaking": {"speed": (0.15,), "dy": (0.2, -0.1)},
    "curved": {"path": tuple(PATHS), "t_obstacle": (23.0,), "dy": (0.1, -0.35)},
    "sequence": {"count": (2, 3), "spacing": (8.0, 12.0), "dy": ((0.25, -0.15, 0.05),)},
}
"""Held-out part: other values of every axis, never looked at while tuning."""
CROSS_X = 10.0
"""[m], where a crossing obstacle crosses the (straight) leader path."""
LEADER_SPEED = 0.5
"""[m/s], the paper's leader speed (straight paths)."""
AFTER_MEETING = 60.0
"""[s], every run lasts at least this long after its leader meets the (last) obstacle, so that
the formation's return and the 30 s settling window after the last switch fit in the run (the
paper run's 70 s leave 53 s; a later obstacle or a longer formation needs more)."""
ROBOTS_DURATION = 100.0
"""[s], the ``robots`` members' duration: a 12-robot formation passes the obstacle later and
loosens back to arrowhead up to 51 s in."""


def _duration(t_meet: float) -> float:
    """[s], the run's duration for a leader meeting its last obstacle at ``t_meet``."""
    return max(70.0, t_meet + AFTER_MEETING)


def _grid(axes: dict[str, tuple]) -> Iterator[dict[str, Any]]:
    for values in itertools.product(*axes.values()):
        yield dict(zip(axes, values, strict=True))


def _robots(axes) -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    for g in _grid(axes):
        r, flank = g["case"]
        obs = (ObstacleSpec((8.4, g["dy"]), r),) + tuple(ObstacleSpec(p, 0.4) for p in FLANK
                                                         if flank)
        yield (f"N={g['n']:<2} dy={g['dy']:+.2f} r={r:.2f} flank={'paper' if flank else 'none'}",
               {"kind": "robots", "n": g["n"], "dy": g["dy"], "radius": r, "flank": flank},
               {"n_robots": g["n"], "obstacles": obs, "duration": ROBOTS_DURATION})


def _moving(axes_c, axes_h, axes_o) -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    for g in _grid(axes_c):
        a = math.radians(g["angle"])
        vel = (g["speed"] * math.cos(a), g["speed"] * math.sin(a))
        start = (CROSS_X - vel[0] * g["t_cross"], -vel[1] * g["t_cross"])
        yield (f"crossing {g['angle']:+4d} deg v={g['speed']:.2f} t={g['t_cross']:.0f}s",
               {"kind": "moving", "motion": "crossing", **g},
               {"obstacles": (ObstacleSpec(start, 0.3, velocity=vel),),
                "duration": _duration(g["t_cross"])})
    t_meet = 16.0
    for g in _grid(axes_h):  # met by the leader at t_meet
        start = ((LEADER_SPEED + g["speed"]) * t_meet, g["dy"])
        yield (f"head-on v={g['speed']:.2f} dy={g['dy']:+.2f}",
               {"kind": "moving", "motion": "head-on", **g},
               {"obstacles": (ObstacleSpec(start, 0.3, velocity=(-g["speed"], 0.0)),),
                "duration": _duration(t_meet)})
    for g in _grid(axes_o):  # 6 m ahead, slower than the formation
        yield (f"overtaking v={g['speed']:.2f} dy={g['dy']:+.2f}",
               {"kind": "moving", "motion": "overtaking", **g},
               {"obstacles": (ObstacleSpec((6.0, g["dy"]), 0.3, velocity=(g["speed"], 0.0)),),
                "duration": 90.0})


def _curved(axes) -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    for g in _grid(axes):
        path = PATHS[g["path"]]
        p, v, _ = (np.asarray(x, dtype=np.float64) for x in path_eval(path, g["t_obstacle"]))
        normal = np.array([-v[1], v[0]]) / np.hypot(*v)
        pos = tuple(float(c) for c in p + g["dy"] * normal)
        yield (f"{g['path']:<8} t={g['t_obstacle']:.0f}s dy={g['dy']:+.2f}",
               {"kind": "curved", **g},
               {"leader_path": path, "obstacles": (ObstacleSpec(pos, 0.3),),
                "duration": _duration(g["t_obstacle"])})


def _sequence(axes) -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    for g in _grid(axes):
        xs = [8.4 + k * g["spacing"] for k in range(g["count"])]
        obs = tuple(ObstacleSpec((x, dy), 0.3) for x, dy in zip(xs, g["dy"], strict=False))
        dys = ",".join(f"{dy:+.2f}" for dy in g["dy"][: g["count"]])
        yield (f"{g['count']} obstacles {g['spacing']:.0f} m apart dy={dys}",
               {"kind": "sequence", "count": g["count"], "spacing": g["spacing"],
                "dy": g["dy"][: g["count"]], "passages": g["count"]},
               {"obstacles": obs, "duration": _duration(xs[-1] / LEADER_SPEED)})


def _members(grid) -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    yield from _robots(grid["robots"])
    yield from _moving(grid["crossing"], grid["head-on"], grid["overtaking"])
    yield from _curved(grid["curved"])
    yield from _sequence(grid["sequence"])


def family(part: str = "all", preset: str = DEFAULT_PRESET
           ) -> list[tuple[str, dict[str, Any], Scenario]]:
    """``(label, params, scenario)`` of every member of ``part`` (``"tuned"``, ``"held-out"``
    or ``"all"``); ``params`` holds ``kind``, ``part``, ``passages`` and the layout's numbers."""
    if part not in (*PARTS, "all"):
        raise ValueError(f"part must be one of {[*PARTS, 'all']}, got {part!r}")
    grids = [(p, g) for p, g in (("tuned", TUNED), ("held-out", HELD_OUT))
             if part in (p, "all")]
    out = []
    for pname, grid in grids:
        for label, params, changes in _members(grid):
            sc = paper_scenario(preset=preset, name="stress", **changes)
            out.append((label, {"passages": 1, **params, "part": pname}, sc))
    return out


def spinning(rows) -> int:
    """How many rows have a robot more than :data:`SPIN_DEG` off the path's heading (at its
    place)."""
    return sum(r["max_heading_deviation_deg"] > SPIN_DEG for r in rows)


def markdown(rows, preset: str, backend: str, command: str) -> str:
    """The counts per part and kind (with spinning runs and the largest heading deviation) and
    the members that fail a claim, as markdown."""
    lines = [f"Measured with `{command}` (preset `{preset}`, backend `{backend}`).", "",
             "| part | kind | runs | meet every claim | spinning (> 180 deg) | max heading off "
             "the path [deg] | " + " | ".join(SHORT.values()) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(SHORT)]
    for p, k in [*itertools.product(PARTS, KINDS), ("all", "all")]:
        sub = [r for r in rows if p in ("all", r["part"]) and k in ("all", r["kind"])]
        if not sub:
            continue
        c = claim_counts(sub)
        dev = max(r["max_heading_deviation_deg"] for r in sub)
        lines.append(f"| {p} | {k} | {c['n']} | {c['ok']} ({100 * c['ok'] / c['n']:.0f} %) | "
                     f"{spinning(sub)} | {dev:.0f} | "
                     + " | ".join(str(c[key]) for key in SHORT) + " |")
    lines += ["", "(Claim columns as in the placement family; trips: more than one round trip "
              "per obstacle passage.) Members that fail a claim:", "",
              "| part | member | failed claims | round trips / passages | max heading off "
              "the path [deg] | closest centres [m] | mode sequence |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["all_claims_met"]:
            continue
        failed = ", ".join(SHORT[k] for k, ok in r["claims"].items() if not ok)
        seq = ", ".join("".join(w[0] for w in nm.split("_")) for nm, _ in r["mode_sequence"])
        lines.append(f"| {r['part']} | {r['label'].strip()} | {failed} | {r['round_trips']} / "
                     f"{r['passages']} | {r['max_heading_deviation_deg']:.0f} | "
                     f"{r['min_center_distance_m']:.2f} | {seq} |")
    return "\n".join(lines).rstrip() + "\n"


BEGIN, END = "<!-- stress-family:begin -->", "<!-- stress-family:end -->"


def main(argv: list[str] | None = None) -> int:
    parser = family_parser("python -m baselines.stress_family", __doc__.splitlines()[0],
                           "stress-family")
    args = parser.parse_args(argv)
    rows = evaluate(family(args.part, args.preset), args.backend)
    print(f"{'member':<44} {'part':<8} {'all':>3} {'trips':>5} {'dev':>5}  failed")
    for r in rows:
        failed = [SHORT[k] for k, ok in r["claims"].items() if not ok]
        print(f"{r['label']:<44} {r['part']:<8} {'yes' if r['all_claims_met'] else 'no':>3} "
              f"{r['round_trips']:>2}/{r['passages']:<2} {r['max_heading_deviation_deg']:5.0f}  "
              + ", ".join(failed))
    for p in PARTS:
        sub = [r for r in rows if r["part"] == p]
        if sub:
            c = claim_counts(sub)
            print(f"{p}: {c['ok']} of {c['n']} meet every claim, {spinning(sub)} spinning; "
                  "fails: " + ", ".join(f"{SHORT[k]} {c[k]}" for k in SHORT))
    c = claim_counts(rows)
    print(f"all: {c['ok']} of {c['n']} meet every claim, {spinning(rows)} spinning")
    write_outputs(args, rows, "python -m baselines.stress_family", argv, markdown, BEGIN, END)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
