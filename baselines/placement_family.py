"""How fragile is the paper's run? The scripted controller over a family of obstacle placements.

Usage::

    python -m baselines.placement_family [--json out.json] [--preset paper-calibrated]
    python -m baselines.placement_family --moving [--speed 0.3]

Varies the paper scenario's layout (spec section 7): the central obstacle's lateral offset from
the leader's path (dy) and radius, and the flanking pair (none; at (10.5, +-2.3) as in the paper
run; moved to x = 12; moved in to y = +-2.0). Every run is 70 s of the seven-robot arrowhead;
the table shows, per placement, each claim of the paper run (see :mod:`baselines.paper_run`) and
whether all hold, then the count. Takes a few minutes (one run is about 3 s).

``--moving`` runs the second family instead: no static obstacles, one obstacle (r = 0.3 m)
crossing the leader's path at x = 10 m from the right at ``--speed`` m/s, at crossing times
16 ... 27 s (the formation's middle passes x = 10 m at about 23 s).
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

from baselines.paper_run import compute_metrics
from baselines.scripted import rollout
from carformation_env.presets import PRESET_NAMES
from carformation_env.scenario import ObstacleSpec, Scenario, paper_scenario

__all__ = ["OFFSETS", "RADII", "FLANKS", "CROSSING_TIMES", "placements", "moving", "main"]

OFFSETS = (-0.4, -0.2, -0.1, 0.05, 0.1, 0.2, 0.4)
"""[m], lateral offset dy of the central obstacle at x = 8.4 m (0.1 m is the paper run)."""
RADII = (0.3, 0.4)
"""[m], radius of the central obstacle (0.3 m is the paper run)."""
FLANKS: dict[str, tuple[tuple[float, float], ...]] = {
    "none": (),
    "paper": ((10.5, 2.3), (10.5, -2.3)),
    "later": ((12.0, 2.3), (12.0, -2.3)),
    "closer": ((10.5, 2.0), (10.5, -2.0)),
}
"""Flanking obstacle pairs (r = 0.4 m), by name."""

_SHORT = {
    "no_collision_center_distance": "dist",
    "no_body_overlap": "body",
    "no_obstacle_collision": "obst",
    "formation_passes_and_returns": "seq",
    "steering_within_limit": "phi",
    "drives_forward": "theta",
    "torques_saturate": "sat",
    "errors_settle_within_30s": "settle",
}


def placements():
    """(label, obstacles) for every member of the family."""
    for dy, r, (fname, flank) in itertools.product(OFFSETS, RADII, FLANKS.items()):
        obs = (ObstacleSpec((8.4, dy), r),) + tuple(ObstacleSpec(p, 0.4) for p in flank)
        yield f"dy={dy:+.2f} r={r:.1f} flank={fname}", {"dy": dy, "radius": r,
                                                        "flank": fname}, obs


CROSSING_TIMES = (16.0, 18.0, 20.0, 22.0, 23.4, 25.0, 27.0)
"""[s], times at which the moving obstacle's centre crosses the leader's path (y = 0)."""


def moving(speed: float = 0.3):
    """(label, params, scenario) of the moving-obstacle family."""
    for tc in CROSSING_TIMES:
        ob = ObstacleSpec((10.0, -speed * tc), 0.3, velocity=(0.0, speed))
        yield (f"v={speed:.2f} crossing t={tc:4.1f}s", {"speed": speed, "crossing_s": tc},
               Scenario(name="crossing", obstacles=(ob,), duration=50.0))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.placement_family",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper-calibrated", choices=PRESET_NAMES)
    parser.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    parser.add_argument("--moving", action="store_true",
                        help="the moving-obstacle family instead of the static placements")
    parser.add_argument("--speed", type=float, default=0.3, help="moving obstacle speed [m/s]")
    args = parser.parse_args(argv)
    if args.moving:
        family = [(lb, pr, sc.replace(preset=args.preset)) for lb, pr, sc in moving(args.speed)]
    else:
        family = [(lb, pr, paper_scenario(obstacles=obs, preset=args.preset))
                  for lb, pr, obs in placements()]
    rows = []
    header = f"{'placement':<32} " + " ".join(f"{s:>6}" for s in _SHORT.values()) + \
        "  all  min_dist  min_clear  max_theta"
    print(header)
    print("-" * len(header))
    for label, params, sc in family:
        m = compute_metrics(rollout(sc), sc)
        c = m["claims"]
        print(f"{label:<32} " + " ".join(f"{('ok' if c[k] else 'FAIL'):>6}" for k in _SHORT)
              + f"  {'yes' if m['all_claims_met'] else 'no ':>3}"
              + f"  {m['min_center_distance_m']:8.2f}  {m['min_obstacle_clearance_m']:9.2f}"
              + f"  {m['max_abs_theta_deg']:9.0f}", flush=True)
        rows.append({**params, "claims": c, "all_claims_met": m["all_claims_met"],
                     "min_center_distance_m": m["min_center_distance_m"],
                     "min_obstacle_clearance_m": m["min_obstacle_clearance_m"],
                     "max_abs_theta_deg": m["max_abs_theta_deg"],
                     "body_overlap_steps": m["body_overlap_steps"],
                     "mode_sequence": m["mode_sequence"]})
    n_ok = sum(r["all_claims_met"] for r in rows)
    print(f"\n{n_ok} of {len(rows)} placements meet every claim")
    n_safe = sum(r["claims"]["no_collision_center_distance"] and r["claims"]["no_body_overlap"]
                 and r["claims"]["no_obstacle_collision"] for r in rows)
    print(f"{n_safe} of {len(rows)} have no collision of any kind")
    for key, short in _SHORT.items():
        fails = sum(not r["claims"][key] for r in rows)
        print(f"  {short:>6}: fails in {fails}")
    if args.json is not None:
        args.json.write_text(json.dumps({"preset": args.preset, "rows": rows,
                                         "n_ok": n_ok, "n": len(rows)}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
