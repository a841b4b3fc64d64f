"""How robust is the scripted controller? The paper's claims over a family of placements.

Usage::

    python -m baselines.placement_family [--backend compiled] [--preset paper-calibrated]
                                         [--part tuned|held-out|all] [--json out.json]
                                         [--write-docs docs/paper-reproduction.md]

Every member is the paper's run (7 robots in arrowhead, leader at 0.5 m/s along +x, 70 s) with
another layout, judged by :func:`baselines.paper_run.compute_metrics` against the same path
without obstacles (heading relative to the path's, settling as excess over the obstacle-free
run, one round trip of formation changes):

``static``
    a central obstacle at x = 8.4 m with lateral offset ``dy`` and radius ``r``, with or without
    the flanking pair (r = 0.4 m at (10.5, +-2.3) m, the paper run's);
``crossing``
    no static obstacle; one obstacle (r = 0.3 m) crossing the leader's path at x = 10 m, from
    the right or the left, at ``speed``, its centre on the path at ``crossing_s`` (the
    formation's middle passes x = 10 m at about 23 s).

Each kind has a **tuned** part (the controller's parameters were chosen looking at it) and a
**held-out** part (other offsets, radii, flanks, speeds and times, never looked at while tuning):
both are reported. The runs go as batches (:func:`baselines.batch_rollout.rollout_batch`): the
whole family takes seconds on the compiled backend. ``--write-docs FILE`` replaces the section
between the markers ``<!-- placement-family:begin -->`` and ``<!-- placement-family:end -->`` of
FILE with the counts and the which-claim-fails-where tables.
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from baselines.batch_rollout import BACKENDS, rollout_batch
from baselines.paper_run import compute_metrics, heading_deviation
from carformation_env.compiled import DEFAULT_BACKEND
from carformation_env.presets import DEFAULT_PRESET, PRESET_NAMES
from carformation_env.scenario import ObstacleSpec, Scenario, paper_scenario

__all__ = ["OFFSETS", "RADII", "FLANKS", "HELD_OUT_OFFSETS", "HELD_OUT_RADII",
           "HELD_OUT_FLANKS", "CROSSING", "HELD_OUT_CROSSING", "PARTS", "family",
           "evaluate", "diagnose", "claim_counts", "markdown", "main"]

OFFSETS = (-0.5, -0.35, -0.2, -0.1, 0.0, 0.1, 0.2, 0.35, 0.5)
"""[m], tuned part: lateral offset dy of the central obstacle at x = 8.4 m (0.1: the paper's)."""
RADII = (0.2, 0.35, 0.5)
"""[m], tuned part: radius of the central obstacle."""
FLANKS: dict[str, tuple[tuple[float, float], ...]] = {
    "none": (),
    "paper": ((10.5, 2.3), (10.5, -2.3)),
}
"""Tuned part: flanking obstacle pairs (r = 0.4 m), by name."""
HELD_OUT_OFFSETS = (-0.45, -0.25, -0.05, 0.05, 0.25, 0.45)
"""[m], held-out part: offsets between the tuned ones."""
HELD_OUT_RADII = (0.25, 0.3, 0.45)
"""[m], held-out part: radii between the tuned ones (0.3: the paper's)."""
HELD_OUT_FLANKS: dict[str, tuple[tuple[float, float], ...]] = {
    "none": (),
    "paper": ((10.5, 2.3), (10.5, -2.3)),
    "closer": ((10.5, 2.0), (10.5, -2.0)),
}
"""Held-out part: flanking pairs (``closer``: moved in to y = +-2.0 m)."""
CROSSING = {"speed": (0.2, 0.3), "side": ("right", "left"),
            "crossing_s": (16.0, 19.0, 22.0, 25.0)}
"""Tuned part of the crossing family: speeds [m/s], side it comes from, crossing times [s]."""
HELD_OUT_CROSSING = {"speed": (0.25, 0.35), "side": ("right", "left"),
                     "crossing_s": (17.5, 20.5, 23.5, 26.5)}
"""Held-out part of the crossing family."""
PARTS = ("tuned", "held-out")
CROSSING_X = 10.0
"""[m], where the crossing obstacle crosses the leader's path."""
CROSSING_RADIUS = 0.3
"""[m], the crossing obstacle's radius."""

SHORT = {
    "no_collision_center_distance": "dist",
    "no_body_overlap": "body",
    "no_obstacle_collision": "obst",
    "formation_passes_and_returns": "seq",
    "one_round_trip": "trips",
    "steering_within_limit": "phi",
    "drives_forward": "theta",
    "torques_saturate": "sat",
    "errors_settle_within_30s": "settle",
}
"""Short column names of the claims."""


def _static(offsets, radii, flanks) -> Iterator[tuple[str, dict[str, Any], tuple]]:
    for dy, r, (fname, flank) in itertools.product(offsets, radii, flanks.items()):
        obs = (ObstacleSpec((8.4, dy), r),) + tuple(ObstacleSpec(p, 0.4) for p in flank)
        yield (f"dy={dy:+.2f} r={r:.2f} flank={fname}",
               {"kind": "static", "dy": dy, "radius": r, "flank": fname}, obs)


def _crossing(grid) -> Iterator[tuple[str, dict[str, Any], tuple]]:
    for v, side, tc in itertools.product(grid["speed"], grid["side"], grid["crossing_s"]):
        sgn = 1.0 if side == "right" else -1.0  # from the right: starts at y < 0, moves +y
        ob = ObstacleSpec((CROSSING_X, -sgn * v * tc), CROSSING_RADIUS, velocity=(0.0, sgn * v))
        yield (f"v={v:.2f} from {side:<5} t={tc:4.1f}s",
               {"kind": "crossing", "speed": v, "side": side, "crossing_s": tc}, (ob,))


def family(part: str = "all", preset: str = DEFAULT_PRESET, duration: float = 70.0
           ) -> list[tuple[str, dict[str, Any], Scenario]]:
    """``(label, params, scenario)`` of every member of ``part`` (``"tuned"``, ``"held-out"``
    or ``"all"``); ``params`` holds ``kind``, ``part`` and the layout's numbers."""
    if part not in (*PARTS, "all"):
        raise ValueError(f"part must be one of {[*PARTS, 'all']}, got {part!r}")
    gens = []
    if part in ("tuned", "all"):
        gens += [("tuned", _static(OFFSETS, RADII, FLANKS)), ("tuned", _crossing(CROSSING))]
    if part in ("held-out", "all"):
        gens += [("held-out", _static(HELD_OUT_OFFSETS, HELD_OUT_RADII, HELD_OUT_FLANKS)),
                 ("held-out", _crossing(HELD_OUT_CROSSING))]
    out = []
    for pname, gen in gens:
        for label, params, obs in gen:
            sc = paper_scenario(obstacles=obs, preset=preset, duration=duration)
            out.append((label, {**params, "part": pname}, sc))
    return out


def evaluate(members, backend: str = DEFAULT_BACKEND) -> list[dict[str, Any]]:
    """One row per member: its params, the claims and the main measurements. Every run is
    judged against the same scenario without obstacles (run once per distinct scenario), with
    ``params["passages"]`` round trips allowed (default 1)."""
    scs = [sc for _, _, sc in members]
    refs = {}
    for sc in scs:
        refs.setdefault(sc.replace(obstacles=()), None)
    ref_keys = list(refs)
    logs = rollout_batch(scs + ref_keys, backend)
    ref_log = dict(zip(ref_keys, logs[len(scs):], strict=True))
    rows = []
    for (label, params, sc), log in zip(members, logs, strict=False):
        passages = params.get("passages", 1)
        m = compute_metrics(log, sc, reference=ref_log[sc.replace(obstacles=())],
                            passages=passages)
        rows.append({"label": label, "passages": passages, **params, "claims": m["claims"],
                     "all_claims_met": m["all_claims_met"],
                     **{k: m[k] for k in ("mode_sequence", "round_trips",
                                          "min_center_distance_m", "body_overlap_steps",
                                          "min_obstacle_clearance_m", "max_heading_deviation_deg",
                                          "settle_after_last_switch_s")}})
    return rows


def diagnose(members, backend: str = DEFAULT_BACKEND) -> dict[str, Any]:
    """The quantities behind each failure kind (issue 15 item 1), over ``members``:

    - ``turn``: for each run with a robot past 90 deg off the path's heading, that robot's
      index, the formation level and the blend progress q (``state.blend_elapsed``-based, from
      the log's mode times) when it first passes 90 deg, its steering angle and speed then, and
      the leader's speed (the group held up at the obstacle);
    - ``chatter``: for each loosening that was followed by a tightening, how long the signal had
      been below the loosening threshold before it (the dip) and how long until it rose above
      the tightening threshold again;
    - ``saddle``: the leader's lowest speed and the time it spent below 0.05 m/s;
    - ``overlap``: the robot pairs whose bodies overlapped, and the level at the first overlap.
    """
    from carformation_env.presets import get_preset

    scs = [sc for _, _, sc in members]
    logs = rollout_batch(scs, backend)
    out: dict[str, Any] = {"turn": [], "chatter": [], "saddle": [], "overlap": []}
    for (label, _, sc), log in zip(members, logs, strict=True):
        sw = get_preset(sc.preset).switching
        t, mode, sig = log["t"], log["mode"], log["switch_signal"]
        dev = np.degrees(np.abs(heading_deviation(log, sc)))
        lead_speed = log["robots"][:, 0, 4]
        if (dev > 90).any():
            k = int(np.argmax((dev > 90).any(axis=1)))
            i = int(np.argmax(dev[k] > 90))
            last = np.nonzero(np.diff(mode[: k + 1]))[0]
            since = t[k] - (t[last[-1] + 1] if last.size else 0.0)
            out["turn"].append({"label": label, "robot": i, "level": int(mode[k]), "t": t[k],
                                "since_switch_s": float(since),
                                "phi_deg": float(np.degrees(abs(log["robots"][k, i, 3]))),
                                "speed": float(log["robots"][k, i, 4]),
                                "leader_speed": float(lead_speed[k])})
        sw_idx = np.nonzero(np.diff(mode))[0] + 1
        for a, b in zip(sw_idx, sw_idx[1:], strict=False):
            if mode[a] < mode[a - 1] and mode[b] > mode[b - 1]:
                lower = sw.hysteresis * sw.thresholds[int(mode[a - 1]) - 1]
                above = np.nonzero(sig[:a] >= lower)[0]
                dip = t[a] - t[above[-1] + 1] if above.size else t[a]
                out["chatter"].append({"label": label, "loosen_t": float(t[a]),
                                       "dip_s": float(dip), "retighten_after_s":
                                       float(t[b] - t[a])})
        slow = lead_speed < 0.05
        if slow.any():
            out["saddle"].append({"label": label, "min_leader_speed": float(lead_speed.min()),
                                  "stopped_s": float(slow.sum() * sc.dt)})
        ov = np.nonzero(log["body_overlap"].any(axis=1))[0]
        if ov.size:
            rs = np.nonzero(log["body_overlap"][ov[0]])[0].tolist()
            out["overlap"].append({"label": label, "robots": rs, "level": int(mode[ov[0]]),
                                   "t": float(t[ov[0]]),
                                   "min_dist": float(log["nearest_robot_distance"].min())})
    return out


def claim_counts(rows) -> dict[str, int]:
    """Per claim, in how many rows it fails; plus ``n`` and ``ok`` (rows meeting every claim)."""
    out = {"n": len(rows), "ok": sum(r["all_claims_met"] for r in rows)}
    for key in SHORT:
        out[key] = sum(not r["claims"][key] for r in rows)
    return out


def _cell(r) -> str:
    failed = [SHORT[k] for k, ok in r["claims"].items() if not ok]
    return "yes" if not failed else "no (" + ", ".join(failed) + ")"


def markdown(rows, preset: str, backend: str, command: str) -> str:
    """The counts and the which-claim-fails-where tables, as markdown."""
    lines = [f"Measured with `{command}` (preset `{preset}`, backend `{backend}`).", "",
             "| part | kind | placements | meet every claim | " +
             " | ".join(SHORT.values()) + " |",
             "|---|---|---|---|" + "---|" * len(SHORT)]
    groups = [(p, k) for p in PARTS for k in ("static", "crossing")]
    for p, k in [*groups, ("all", "all")]:
        sub = [r for r in rows if p in ("all", r["part"]) and k in ("all", r["kind"])]
        if not sub:
            continue
        c = claim_counts(sub)
        lines.append(f"| {p} | {k} | {c['n']} | {c['ok']} ({100 * c['ok'] / c['n']:.0f} %) | "
                     + " | ".join(str(c[key]) for key in SHORT) + " |")
    lines += ["", "(Claim columns: in how many placements the claim fails. dist: centres closer "
              "than R_R; body: bodies overlap; obst: clearance below R_o; seq: not arrowhead -> "
              "double line -> convoy -> back; trips: more than one round trip of formation "
              "changes; phi: steering past 60 deg; theta: a robot more than 90 deg off the "
              "path's heading at its own place along the path; sat: torques never saturate; "
              "settle: the error in excess of the obstacle-free run's not below 5 cm within 30 s "
              "of the last switch.)", ""]
    for p in PARTS:
        st = [r for r in rows if r["part"] == p and r["kind"] == "static"]
        if st:
            cols = list(dict.fromkeys((r["radius"], r["flank"]) for r in st))
            lines += [f"Static, {p} (yes, or the failed claims):", "",
                      "| dy [m] | " + " | ".join(f"r={r:.2f} {f}" for r, f in cols) + " |",
                      "|---|" + "---|" * len(cols)]
            for dy in dict.fromkeys(r["dy"] for r in st):
                cells = {(r["radius"], r["flank"]): _cell(r) for r in st if r["dy"] == dy}
                lines.append(f"| {dy:+.2f} | " + " | ".join(cells[c] for c in cols) + " |")
            lines.append("")
        cr = [r for r in rows if r["part"] == p and r["kind"] == "crossing"]
        if cr:
            cols = list(dict.fromkeys((r["speed"], r["side"]) for r in cr))
            lines += [f"Crossing, {p} (yes, or the failed claims):", "",
                      "| crossing at | " + " | ".join(f"{v:.2f} m/s from the {s}"
                                                     for v, s in cols) + " |",
                      "|---|" + "---|" * len(cols)]
            for tc in dict.fromkeys(r["crossing_s"] for r in cr):
                cells = {(r["speed"], r["side"]): _cell(r) for r in cr
                         if r["crossing_s"] == tc}
                lines.append(f"| {tc:.1f} s | " + " | ".join(cells[c] for c in cols) + " |")
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


BEGIN, END = "<!-- placement-family:begin -->", "<!-- placement-family:end -->"


def write_docs(path: Path, text: str, begin: str = BEGIN, end: str = END) -> None:
    """Replace the text between the markers ``begin`` and ``end`` (default :data:`BEGIN`,
    :data:`END`) in ``path`` by ``text``."""
    doc = path.read_text()
    if begin not in doc or end not in doc:
        raise ValueError(f"{path} has no {begin} ... {end} section")
    head, rest = doc.split(begin, 1)
    tail = rest.split(end, 1)[1]
    path.write_text(f"{head}{begin}\n{text}{end}{tail}")


def family_parser(prog: str, description: str, section: str) -> argparse.ArgumentParser:
    """The command line of a family command (``--preset``, ``--backend``, ``--part``,
    ``--json``, ``--write-docs`` into the ``section`` of a file)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--preset", default=DEFAULT_PRESET, choices=PRESET_NAMES)
    parser.add_argument("--backend", default=DEFAULT_BACKEND, choices=BACKENDS)
    parser.add_argument("--part", default="all", choices=[*PARTS, "all"])
    parser.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    parser.add_argument("--write-docs", type=Path, default=None, metavar="FILE",
                        help=f"write the counts and tables into FILE's {section} section")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = family_parser("python -m baselines.placement_family", __doc__.splitlines()[0],
                           "placement-family")
    args = parser.parse_args(argv)
    rows = evaluate(family(args.part, args.preset), args.backend)
    header = f"{'placement':<34} {'part':<8} " + " ".join(f"{s:>6}" for s in SHORT.values()) \
        + "  all  min_dist  min_clear  max_dev"
    print(header)
    print("-" * len(header))
    for r in rows:
        c = r["claims"]
        print(f"{r['label']:<34} {r['part']:<8} "
              + " ".join(f"{('ok' if c[k] else 'FAIL'):>6}" for k in SHORT)
              + f"  {'yes' if r['all_claims_met'] else 'no ':>3}"
              + f"  {r['min_center_distance_m']:8.2f}  {r['min_obstacle_clearance_m']:9.2f}"
              + f"  {r['max_heading_deviation_deg']:7.0f}")
    for p in PARTS:
        sub = [r for r in rows if r["part"] == p]
        if sub:
            c = claim_counts(sub)
            print(f"{p}: {c['ok']} of {c['n']} meet every claim; fails: "
                  + ", ".join(f"{SHORT[k]} {c[k]}" for k in SHORT))
    c = claim_counts(rows)
    print(f"all: {c['ok']} of {c['n']} placements meet every claim")
    write_outputs(args, rows, "python -m baselines.placement_family", argv, markdown)
    return 0


def write_outputs(args, rows, prog: str, argv, to_markdown, begin: str = BEGIN,
                  end: str = END) -> None:
    """``--json`` (the rows and the counts) and ``--write-docs`` (``to_markdown(rows, preset,
    backend, command)`` between ``begin`` and ``end``) of a family command."""
    command = f"{prog} " + " ".join(argv if argv is not None else __import__("sys").argv[1:])
    if args.json is not None:
        args.json.write_text(json.dumps({"preset": args.preset, "backend": args.backend,
                                         "rows": rows, **claim_counts(rows)}, indent=2,
                                        default=float))
    if args.write_docs is not None:
        write_docs(args.write_docs, to_markdown(rows, args.preset, args.backend,
                                                command.strip()), begin, end)
        print(f"wrote {args.write_docs}")


if __name__ == "__main__":
    raise SystemExit(main())
