"""The paper's seven-robot run (section 8, figures 4-8), reproduced with the scripted controller.

Usage::

    python -m baselines.paper_run --out out/paper_run [--preset paper-calibrated] [--seed 0]
                                  [--backend numpy|compiled]

Runs :func:`carformation_env.scenario.paper_scenario` (7 robots in arrowhead, leader at 0.5 m/s
along +x, an obstacle on its path at t = 16.8 s and two flanking ones, 70 s at dt = 0.05 s),
prints a table of the paper's claims beside the measured values, and writes ``metrics.json`` and
the trajectory log ``trajectory.npz`` (keys in :mod:`baselines.plots`) into ``--out``; then, if
:mod:`baselines.plots` is importable, figures 4-8 and an animation.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from baselines.scripted import rollout
from carformation_env.compiled import BACKENDS
from carformation_env.control.guards import nearest_path_time
from carformation_env.control.paths import path_eval
from carformation_env.presets import DEFAULT_PRESET, PRESET_NAMES, get_preset
from carformation_env.scenario import Scenario, paper_scenario

__all__ = ["compute_metrics", "path_heading", "path_heading_at_robots", "heading_deviation",
           "clock_heading_deviation", "HEADING_WINDOW", "round_trips", "claims_table",
           "TRAJECTORY_KEYS", "save_trajectory", "main"]

TRAJECTORY_KEYS = (
    "t", "robots", "slot", "desired_acc", "field_acc", "command", "applied", "saturated",
    "steering_limited", "mode", "mode_names", "obstacles", "dist_error", "angle_error",
    "formation_error", "wheelbase", "length", "width", "tau1_max", "tau2_max", "phi_max",
    "steering_damping", "switch_signal",
)
SETTLE_TOL = 0.05
"""[m], the formation-error level of the claim "errors converge" (5 cm)."""
SETTLE_WINDOW = 30.0
"""[s], the errors must fall below SETTLE_TOL within this time of the last switch."""


def path_heading(scenario: Scenario, t) -> np.ndarray:
    """The leader path's heading ``(T,)`` [rad] at the times ``t``, unwrapped along ``t``
    (atan2 of the path's velocity)."""
    v = np.asarray(path_eval(scenario.leader_path, np.asarray(t, dtype=np.float64))[1])
    v = np.broadcast_to(v, np.shape(t) + (2,))
    return np.unwrap(np.arctan2(v[..., 1], v[..., 0]))


HEADING_WINDOW = 40.0
"""[s], how far behind the clock's time the path is searched for the point nearest a robot
(:func:`heading_deviation`): the leader held up (it may trail its clock point by about 5 m)
plus the formation's depth (4.8 m for the arrowhead, 6 m for the seven-robot convoy), at
0.4-0.5 m/s, with room to spare; less than half the 5 m circle (78.5 s round at 0.4 m/s)."""


def path_heading_at_robots(log: dict[str, Any], scenario: Scenario,
                           window: float = HEADING_WINDOW) -> np.ndarray:
    """``(T, N)`` [rad]: the leader path's heading at each robot's own place along the path, the
    path time of the point nearest the robot over [t - window, t]
    (:func:`carformation_env.control.guards.nearest_path_time`), unwrapped along t per robot.
    A rigid formation turning with the path moves every robot along the tangent of its own
    circle, i.e. along the path's heading at its own place, not the leader's; on a straight path
    it is the path's one heading (equal to :func:`path_heading` bit for bit)."""
    t = np.asarray(log["t"], dtype=np.float64)
    xy = log["robots"][:, :, :2]
    s = nearest_path_time(scenario.leader_path, np.broadcast_to(t[:, None], xy.shape[:2]), xy,
                          window)
    v = np.asarray(path_eval(scenario.leader_path, s)[1])
    return np.unwrap(np.arctan2(v[..., 1], v[..., 0]), axis=0)


def _from_start_branch(dev: np.ndarray) -> np.ndarray:
    return dev - 2 * np.pi * np.round(dev[:1] / (2 * np.pi))


def heading_deviation(log: dict[str, Any], scenario: Scenario) -> np.ndarray:
    """``(T, N)`` [rad]: each robot's body angle minus the path's heading at the robot's own
    place along the path (:func:`path_heading_at_robots`), unwrapped in time (a robot spinning
    round accumulates 2 pi per turn), counted from the start's branch. The measure of "drives
    forward" and of "spinning" (issue 15): the same on any path; on a straight path it equals
    :func:`clock_heading_deviation`."""
    return _from_start_branch(log["robots"][:, :, 2] - path_heading_at_robots(log, scenario))


def clock_heading_deviation(log: dict[str, Any], scenario: Scenario) -> np.ndarray:
    """``(T, N)`` [rad]: each robot's body angle minus the leader path's heading at the clock's
    time (:func:`path_heading`), unwrapped as :func:`heading_deviation`: the measure before
    issue 15's item 4. On a curve it includes each robot's geometric angle in a formation
    turning with the path (65 deg for the arrowhead's rear wing robot on the 5 m circle)."""
    return _from_start_branch(log["robots"][:, :, 2] - path_heading(scenario, log["t"])[:, None])


def round_trips(levels) -> int:
    """How many times a formation-level sequence starts tightening: 1 for a single round trip
    (up, then down), 0 with no switch; every tightening after a loosening adds one."""
    trips, last = 0, 0
    for a, b in zip(levels, levels[1:], strict=False):
        step = (b > a) - (b < a)
        if step > 0 and last <= 0:
            trips += 1
        last = step if step else last
    return trips


def compute_metrics(log: dict[str, Any], scenario: Scenario,
                    reference: dict[str, Any] | None = None, passages: int = 1
                    ) -> dict[str, Any]:
    """The paper's claims, measured on a rollout log (:func:`baselines.scripted.rollout`).

    Claims that mean the same on any path (issue 15):

    - "drives forward" (and the stress family's "spinning") is judged on each robot's body angle
      relative to the leader *path's* heading at the robot's own place along the path
      (:func:`heading_deviation`: the path time of the point nearest the robot, within
      :data:`HEADING_WINDOW` behind the clock's time), so a rigid formation turning with the
      path is 0 deg off everywhere; on a straight path along +x that is abs(theta);
    - "errors settle" is judged on the formation error in excess of ``reference``'s, the log of
      the same scenario without obstacles (on a curve the chain keeps a steady error of its own,
      docs/model.md); without a reference the excess is the error itself;
    - "one round trip": the formation tightens at most ``passages`` times (once per obstacle
      passage; a chattering sequence such as ar, dl, co, dl, co, dl, ar counts 2).
    """
    fp = get_preset(scenario.preset).field
    t = log["t"]
    dt = scenario.dt
    names = list(scenario.formations)
    mode = log["mode"]
    seq: list[tuple[str, float]] = [(names[int(mode[0])], float(t[0]))]
    for i in np.nonzero(np.diff(mode))[0] + 1:
        seq.append((names[int(mode[i])], float(t[i])))
    idx = [names.index(nm) for nm, _ in seq]
    top = len(names) - 1
    passes = (idx[0] == 0 and (top == 0 or (top in idx and all(
        lvl in idx[: idx.index(top) + 1] for lvl in range(top + 1)))))
    returns = idx[-1] == idx[0]
    trips = round_trips(idx)
    last_switch = seq[-1][1] if len(seq) > 1 else 0.0
    ferr_all = log["formation_error"][:, 1:]
    if reference is not None:
        ref = reference["formation_error"][: len(t), 1:]
        if ref.shape != ferr_all.shape:
            raise ValueError(f"reference must be a log of the same scenario without obstacles "
                             f"(formation_error {ferr_all.shape}), got {ref.shape}")
        ferr_all = ferr_all - ref
    ferr = ferr_all.max(axis=1)
    above = np.nonzero(ferr >= SETTLE_TOL)[0]
    if above.size == 0:
        settled = float(t[0])
    elif above[-1] == len(t) - 1:
        settled = None
    else:
        settled = float(t[above[-1] + 1])
    robots = log["robots"]
    min_dist = float(log["nearest_robot_distance"].min())
    overlap_steps = int(log["body_overlap"].any(axis=1).sum())
    clear = log["nearest_obstacle_clearance"]
    min_clear = float(clear.min()) if np.isfinite(clear).any() else math.inf
    max_phi = float(np.degrees(np.abs(robots[:, :, 3]).max()))
    max_theta = float(np.degrees(np.abs(robots[:, :, 2]).max()))
    max_dev = float(np.degrees(np.abs(heading_deviation(log, scenario)).max()))
    sat_frac = float(log["saturated"].mean())
    phi_lim = math.degrees(scenario.actuator.phi_max)
    claims = {
        "no_collision_center_distance": min_dist > fp.R_R,
        "no_body_overlap": overlap_steps == 0,
        "no_obstacle_collision": min_clear > fp.R_o,
        "formation_passes_and_returns": bool(passes and returns),
        "one_round_trip": trips <= passages,
        "steering_within_limit": max_phi <= phi_lim + 1e-9,
        "drives_forward": max_dev < 90.0,
        "torques_saturate": sat_frac > 0,
        "errors_settle_within_30s": settled is not None
        and settled - last_switch <= SETTLE_WINDOW,
    }
    return {
        "scenario": scenario.name,
        "preset": scenario.preset,
        "n_robots": scenario.n_robots,
        "duration_s": float(t[-1] + dt),
        "mode_sequence": [[nm, round(tt, 4)] for nm, tt in seq],
        "round_trips": trips,
        "last_switch_s": round(last_switch, 4),
        "min_center_distance_m": min_dist,
        "R_R_m": fp.R_R,
        "body_overlap_steps": overlap_steps,
        "min_obstacle_clearance_m": min_clear,
        "R_o_m": fp.R_o,
        "max_abs_phi_deg": max_phi,
        "max_abs_theta_deg": max_theta,
        "max_heading_deviation_deg": max_dev,
        "saturated_fraction": sat_frac,
        "steering_limited_fraction": float(log["steering_limited"].mean()),
        "settled_at_s": settled,
        "settle_after_last_switch_s": None if settled is None
        else round(settled - last_switch, 4),
        "settle_reference": "obstacle-free run" if reference is not None else "zero",
        "final_max_formation_error_m": float(log["formation_error"][-1, 1:].max()),
        "final_leader_path_error_m": float(log["formation_error"][-1, 0]),
        "claims": claims,
        "all_claims_met": all(claims.values()),
    }


def claims_table(m: dict[str, Any]) -> str:
    """A plain-text table: the paper's claim, what was measured, and whether it holds."""
    seq = " -> ".join(f"{nm} {tt:.2f}s" for nm, tt in m["mode_sequence"])
    settle = ("not settled" if m["settled_at_s"] is None else
              f"{m['settled_at_s']:.2f} s ({m['settle_after_last_switch_s']:.1f} s after the "
              f"last switch)")
    rows = [
        ("no collision: centre distance > R_R", f"min {m['min_center_distance_m']:.3f} m "
         f"(R_R = {m['R_R_m']} m)", "no_collision_center_distance"),
        ("no collision: bodies do not overlap", f"{m['body_overlap_steps']} steps with overlap",
         "no_body_overlap"),
        ("no collision with obstacles: clearance > R_o", f"min {m['min_obstacle_clearance_m']:.3f}"
         f" m (R_o = {m['R_o_m']} m)", "no_obstacle_collision"),
        ("arrowhead -> double line -> convoy and back", seq, "formation_passes_and_returns"),
        ("one round trip of formation changes", f"{m['round_trips']} tightening(s)",
         "one_round_trip"),
        ("|phi| <= 60 deg", f"max {m['max_abs_phi_deg']:.1f} deg", "steering_within_limit"),
        ("robots drive forward: within 90 deg of the path's heading at their place",
         f"max {m['max_heading_deviation_deg']:.1f} deg",
         "drives_forward"),
        ("torques saturate several times", f"{100 * m['saturated_fraction']:.1f} % of "
         f"robot-steps", "torques_saturate"),
        ("errors converge (< 5 cm over the obstacle-free run, 30 s)", settle,
         "errors_settle_within_30s"),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    lines = [f"{'claim':<{w0}}  {'measured':<{w1}}  ok", "-" * (w0 + w1 + 6)]
    for claim, meas, key in rows:
        lines.append(f"{claim:<{w0}}  {meas:<{w1}}  {'yes' if m['claims'][key] else 'NO'}")
    lines.append(f"all claims met: {'yes' if m['all_claims_met'] else 'NO'}")
    return "\n".join(lines)


def save_trajectory(log: dict[str, Any], path: Path) -> None:
    """Write the trajectory log keys (see :mod:`baselines.plots`) to ``path`` (.npz)."""
    np.savez_compressed(path, **{k: log[k] for k in TRAJECTORY_KEYS})


def video_progress(step: int = 10) -> Callable[[int, int], None]:
    """A ``make_video`` progress callback printing ``video: 10% (42/420 frames)`` every
    ``step`` percent (the video takes about a minute)."""
    shown = [-1]

    def report(done: int, total: int) -> None:
        pct = 100 * done // max(total, 1)
        if pct // step > shown[0] or done == total:
            shown[0] = pct // step
            print(f"video: {pct}% ({done}/{total} frames)", flush=True)

    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.paper_run",
        description="Reproduce the paper's seven-robot run: metrics table, metrics.json, "
                    "trajectory.npz, figures 4-8 and an animation.")
    parser.add_argument("--out", type=Path, default=Path("out/paper_run"),
                        help="output directory (created)")
    parser.add_argument("--preset", default=DEFAULT_PRESET, choices=PRESET_NAMES)
    parser.add_argument("--backend", default="numpy", choices=BACKENDS,
                        help="world-step backend (numpy: the reference core; compiled: numba)")
    parser.add_argument("--seed", type=int, default=0, help="reset seed (the run has no noise)")
    parser.add_argument("--duration", type=float, default=None, help="override 70 s")
    parser.add_argument("--no-figures", action="store_true", help="skip figures and video")
    args = parser.parse_args(argv)
    changes: dict[str, Any] = {"preset": args.preset}
    if args.duration is not None:
        changes["duration"] = args.duration
    scenario = paper_scenario(**changes)
    log = rollout(scenario, seed=args.seed, backend=args.backend)
    # settling is judged against the same path without obstacles (on this straight path the
    # obstacle-free run has no error: the claim is the paper's "errors converge")
    reference = rollout(scenario.replace(obstacles=()), seed=args.seed, backend=args.backend)
    metrics = compute_metrics(log, scenario, reference=reference)
    metrics["backend"] = args.backend
    metrics["command"] = "python -m baselines.paper_run " + " ".join(
        argv if argv is not None else __import__("sys").argv[1:])
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    npz = args.out / "trajectory.npz"
    save_trajectory(log, npz)
    print(claims_table(metrics))
    print(f"wrote {args.out / 'metrics.json'} and {npz}")
    if not args.no_figures:
        try:
            from baselines import plots
        except ImportError:
            plots = None
        if plots is not None and hasattr(plots, "make_figures") and hasattr(plots, "make_video"):
            try:
                print("writing figures 4-8 ...", flush=True)
                figs = plots.make_figures(npz, args.out)
                print("figures:", ", ".join(str(f) for f in figs))
                video = plots.make_video(npz, args.out / "trajectory.mp4",
                                         progress=video_progress())
                print("video:", video)
            except ImportError as exc:  # matplotlib / imageio / pygame missing
                print(f"figures skipped: {exc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
