"""Evaluate a policy over a fixed suite of scenarios x seeds.

Usage::

    python -m baselines.evaluate --policy scripted|zero|random|PATH/model.zip \\
        --suite default --seeds 0-9 --out DIR [--mode residual|torque] [--scenarios a,b]
        [--max-steps N] [--no-plot]
    python -m baselines.evaluate --compare DIR_A DIR_B --out DIR   # B against A, paired

Writes ``DIR/results.json`` (every episode's metrics and, per scenario and over the whole suite,
mean and 95% interval), ``DIR/results.md`` (the table) and ``DIR/metrics.png`` (bars with the
intervals; matplotlib imported only there), and prints the table.

**The suite is data**: :data:`SUITES` maps a name to a list of scenario entries, each
``{"name", "env": parallel_env keyword arguments, "family": optional name in FAMILIES,
"family_kwargs"}``. A family draws per-seed obstacle placements from its own generator. The
default suite: the plain paper run; actuator lag 0.2 s and 0.3 s (``actuator.lag_time_constant``)
with a small initial perturbation; offsets of the paper's obstacles with and without the flanking
pair; an obstacle crossing the formation at 0.5 m/s at a seeded time and side; model mismatch (the
true mass and inertia 30% above or below Table 1's, which the controller assumes:
``vehicle`` vs ``controller_vehicle``); and sensor noise on what each follower measures of its
predecessor (``sensor_noise``: 2 cm, 2 cm/s, 1 deg, 0.05 m/s^2). The mismatch and noise entries
start from the same small initial perturbation as the lag entries.

**Held-out seeds.** Evaluation seed ``s`` resets the env with ``EVAL_SEED_BASE + s`` and draws its
placement from ``np.random.default_rng([EVAL_SEED_BASE, s, crc32(family name)])`` (so entries
of one family share their draws: ``placement_flanked`` and ``placement_single`` move the centre
obstacle identically, and differ only by the flanking pair). The trainer
refuses seeds that would reach ``EVAL_SEED_BASE`` (its envs use ``seed + k``, and continue those
generators), so training never sees an evaluation seed; training placements come from the env's
``random_obstacles`` draws of those training generators, never from these families.

**Metrics** (per episode, over the agents and steps; ``info`` of the ParallelEnv):

============================  ================================================================
rms_formation_error [m]       sqrt(mean of formation_error^2) over agent-steps
collision_steps               agent-steps in collision (overlap, too close, or obstacle)
collision_episode             1 if any agent-step was in collision, else 0
overlap_steps                 agent-steps with body overlap
overlap_episode               1 if any body overlap
min_separation [m]            smallest centre distance from an agent to another robot
saturated_fraction            fraction of agent-steps where eq (13) scaled the command
control_effort                mean of (tau1/tau1max)^2 + (tau2/tau2max)^2 of the applied
                              input, over agent-steps
leader_tracking_error [m]     RMS distance of the leader to its path point
max_heading_deviation [deg]   largest |theta_i - heading of the leader's path| (wrapped) of an
                              agent
turned_past_90                1 if an agent turned more than 90 deg from the path's direction
============================  ================================================================

The interval is Student's t: mean +- t(0.975, n-1) s / sqrt(n) over the n episodes (seeds) of a
scenario (over all episodes for the "all" row; scenarios differ, so read that row as a summary).
Deterministic scenarios (the plain paper run) give n identical episodes and a zero-width interval.
With one seed (n = 1) there is no interval: the tables print ``n/a``.
"""

from __future__ import annotations

import argparse
import json
import math
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.policies import make_policy
from baselines.protocol import EVAL_SEED_BASE, SPLITS, VALIDATION_SEED_BASE
from carformation_env import world
from carformation_env.control.paths import path_eval
from carformation_env.envs.actions import ACTION_MODES
from carformation_env.envs.vector import BatchedCore

__all__ = ["EVAL_SEED_BASE", "VALIDATION_SEED_BASE", "SPLITS", "SUITES", "FAMILIES", "METRICS",
           "run_batch", "run_episode", "evaluate", "summarize", "markdown_table", "plot",
           "compare", "seeds_to_resolve", "parse_seeds", "select_entries", "set_torch_threads",
           "t_interval", "main"]


_PERT = {"position": 0.1, "heading": 0.05}
_TABLE1 = {"mass": 6.0, "inertia": 0.065}  # what the controller assumes (Table 1)
_NOISE = {"position": 0.02, "velocity": 0.02, "heading": math.radians(1.0), "acceleration": 0.05}
_PAPER_OBSTACLES = (((8.4, 0.1), 0.3), ((10.5, 2.3), 0.4), ((10.5, -2.3), 0.4))


def paper_offsets(rng: np.random.Generator, flanking: bool = True) -> dict[str, Any]:
    """The paper's obstacles, each moved by a seeded offset: the centre one by dx in [-2, 2],
    dy in [-0.6, 0.6] m, the flanking pair (if kept) by dx in [-1.5, 1.5], dy in [-0.6, 0.6] m."""
    (c, r), *flank = _PAPER_OBSTACLES
    obstacles = [{"position": [c[0] + rng.uniform(-2.0, 2.0), c[1] + rng.uniform(-0.6, 0.6)],
                  "radius": r}]
    for (x, y), rf in flank:
        dx, dy = rng.uniform(-1.5, 1.5), rng.uniform(-0.6, 0.6)
        if flanking:
            obstacles.append({"position": [x + dx, y + dy], "radius": rf})
    return {"obstacles": obstacles}


def crossing(rng: np.random.Generator, speed: float = 0.5, radius: float = 0.3) -> dict[str, Any]:
    """One obstacle crossing the leader's line (y = 0) at ``speed`` [m/s] at a time t_c drawn in
    [14, 22] s, from a random side, where the middle of the formation (1.5 m behind the leader,
    which drives at 0.5 m/s along +x) is at t_c, +- 0.5 m."""
    t_c = rng.uniform(14.0, 22.0)
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    x = 0.5 * t_c - 1.5 + rng.uniform(-0.5, 0.5)
    return {"obstacles": [{"position": [x, -side * speed * t_c], "radius": radius,
                           "velocity": [0.0, side * speed]}]}


FAMILIES: dict[str, Callable[..., dict[str, Any]]] = {
    "paper_offsets": paper_offsets,
    "crossing": crossing,
}
"""Seeded placement families: ``family(rng, **family_kwargs) -> env keyword overrides``."""

SUITES: dict[str, list[dict[str, Any]]] = {
    "default": [
        {"name": "paper", "env": {}},
        {"name": "lag_0.2", "env": {"actuator": {"lag_time_constant": 0.2},
                                    "perturbation": _PERT}},
        {"name": "lag_0.3", "env": {"actuator": {"lag_time_constant": 0.3},
                                    "perturbation": _PERT}},
        {"name": "placement_flanked", "env": {}, "family": "paper_offsets",
         "family_kwargs": {"flanking": True}},
        {"name": "placement_single", "env": {}, "family": "paper_offsets",
         "family_kwargs": {"flanking": False}},
        {"name": "crossing_0.5", "env": {"duration": 50.0}, "family": "crossing",
         "family_kwargs": {"speed": 0.5}},
        {"name": "mismatch_+30", "env": {"vehicle": {"mass": 7.8, "inertia": 0.0845},
                                         "controller_vehicle": _TABLE1, "perturbation": _PERT}},
        {"name": "mismatch_-30", "env": {"vehicle": {"mass": 4.2, "inertia": 0.0455},
                                         "controller_vehicle": _TABLE1, "perturbation": _PERT}},
        {"name": "sensor_noise", "env": {"sensor_noise": _NOISE, "perturbation": _PERT}},
    ],
}
"""Named suites: lists of scenario entries (see the module docstring)."""

METRICS: tuple[str, ...] = (
    "rms_formation_error", "collision_steps", "collision_episode", "overlap_steps",
    "overlap_episode", "min_separation", "saturated_fraction", "control_effort",
    "leader_tracking_error", "max_heading_deviation", "turned_past_90",
)

_T975 = (12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.306, 2.2622, 2.2281, 2.201,
         2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.093, 2.086, 2.0796, 2.0739,
         2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423)


def _t975(df: int) -> float:
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959964  # Cornish-Fisher: error < 1e-3 for df > 30
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def t_interval(values: Sequence[float]) -> dict[str, float]:
    """Mean and 95% Student-t interval; ``low == high == mean`` for one value."""
    x = np.asarray(values, dtype=np.float64)
    n = int(x.size)
    mean = float(x.mean())
    if n < 2:
        return {"mean": mean, "low": mean, "high": mean, "n": n}
    half = _t975(n - 1) * float(x.std(ddof=1)) / math.sqrt(n)
    return {"mean": mean, "low": mean - half, "high": mean + half, "n": n}


def scenario_kwargs(entry: dict[str, Any], seed: int, base: int = EVAL_SEED_BASE
                    ) -> dict[str, Any]:
    """The env keyword arguments of a suite entry for seed ``seed`` of the split whose seeds
    start at ``base`` (:data:`SPLITS`)."""
    kw = dict(entry.get("env", {}))
    fam = entry.get("family")
    if fam is not None:
        rng = np.random.default_rng([int(base), int(seed), zlib.crc32(fam.encode())])
        kw.update(FAMILIES[fam](rng, **entry.get("family_kwargs", {})))
    return kw


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def run_batch(policy: Any, env_kwargs: dict[str, Any], seeds: Sequence[int],
              mode: str = "residual", max_steps: int | None = None,
              layouts: Sequence[Any] | None = None,
              backend: str | None = None) -> list[dict[str, float]]:
    """Episodes of ``policy`` in ``BatchedCore(len(seeds), action_mode=mode, **env_kwargs)``,
    environment b reset with ``seeds[b]`` (and obstacle list ``layouts[b]``, if given: see
    ``BatchedCore.reset``), all stepped together (``policy.act_batch``) on the world
    ``backend`` (None: the default, ``"compiled"``); returns each episode's metrics (the module
    docstring's table), in ``seeds`` order."""
    kw = dict(env_kwargs)
    if max_steps is not None:
        kw["max_episode_steps"] = int(max_steps)
    if backend is not None:
        kw["backend"] = backend
    core = BatchedCore(len(seeds), action_mode=mode, **kw)
    obs, _ = core.reset([int(s) for s in seeds], layouts=layouts)
    policy.reset_batch(core, seeds)
    sc = core.scenario
    lim = np.asarray(sc.actuator.limits, dtype=np.float64)
    B, A = core.num_envs, core.n_agents
    err2 = np.zeros(B)
    effort = np.zeros(B)
    coll = np.zeros(B)
    overl = np.zeros(B)
    sat = np.zeros(B)
    min_sep = np.full(B, math.inf)
    leader2 = np.zeros(B)
    max_dev = np.zeros(B)
    steps = 0
    while True:
        obs, _, term, trunc, info = core.step(policy.act_batch(obs, core))
        steps += 1
        err2 += np.sum(info["formation_error"] ** 2, axis=1)
        coll += info["collision"].sum(axis=1)
        overl += info["body_overlap"].sum(axis=1)
        sat += info["saturated"].sum(axis=1)
        min_sep = np.minimum(min_sep, info["nearest_robot_distance"].min(axis=1))
        effort += np.sum((info["applied_command"] / lim) ** 2, axis=(1, 2))
        W = core.world  # the leader and headings are not in the agents' infos
        leader_slot = world.formation_slots(W, sc)[:, 0]
        leader2 += np.sum((W.robots[:, 0, :2] - leader_slot) ** 2, axis=-1)
        v = path_eval(sc.leader_path, W.t)[1]  # (B, 2): the path's heading at each env's time
        dev = np.abs(_wrap(W.robots[:, core.rows, 2] - np.arctan2(v[:, 1], v[:, 0])[:, None]))
        max_dev = np.maximum(max_dev, np.degrees(dev.max(axis=1)) if A else 0.0)
        if trunc.all() or term.any():
            if not trunc.all():  # pragma: no cover - evaluation runs have no terminations
                raise RuntimeError("an agent terminated: evaluate with terminate_on_collision "
                                   "off")
            break
    n = max(steps * A, 1)
    return [{
        "rms_formation_error": math.sqrt(err2[b] / n),
        "collision_steps": float(coll[b]),
        "collision_episode": float(coll[b] > 0),
        "overlap_steps": float(overl[b]),
        "overlap_episode": float(overl[b] > 0),
        "min_separation": float(min_sep[b]),
        "saturated_fraction": float(sat[b] / n),
        "control_effort": float(effort[b] / n),
        "leader_tracking_error": math.sqrt(leader2[b] / max(steps, 1)),
        "max_heading_deviation": float(max_dev[b]),
        "turned_past_90": float(max_dev[b] > 90.0),
    } for b in range(B)]


def run_episode(policy: Any, env_kwargs: dict[str, Any], seed: int, mode: str = "residual",
                max_steps: int | None = None) -> dict[str, float]:
    """One episode of ``policy`` reset with ``seed``: :func:`run_batch` of one environment."""
    return run_batch(policy, env_kwargs, [seed], mode=mode, max_steps=max_steps)[0]


def summarize(episodes: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """Per scenario (and ``"all"``): metric -> mean, low, high, n."""
    names = list(dict.fromkeys(e["scenario"] for e in episodes))
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in [*names, "all"]:
        eps = episodes if name == "all" else [e for e in episodes if e["scenario"] == name]
        out[name] = {m: t_interval([e["metrics"][m] for e in eps]) for m in METRICS}
    return out


def evaluate(policy: Any, suite: list[dict[str, Any]] | str = "default",
             seeds: Sequence[int] = range(10), mode: str | None = None,
             max_steps: int | None = None, progress: bool = False,
             split: str = "test", backend: str | None = None) -> dict[str, Any]:
    """Run ``policy`` over every scenario of ``suite`` x ``seeds``; see the module docstring.

    ``split`` is ``"test"`` (seed s runs as ``EVAL_SEED_BASE + s``) or ``"validation"``
    (``VALIDATION_SEED_BASE + s``: for choosing checkpoints, never for the reported numbers).
    A scenario's seeds run as one batch (a placement family's with each seed's obstacles,
    ``BatchedCore.reset(layouts=...)``)."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {sorted(SPLITS)}, got {split!r}")
    base = SPLITS[split]
    suite_name = suite if isinstance(suite, str) else "custom"
    entries = SUITES[suite] if isinstance(suite, str) else list(suite)
    mode = mode or getattr(policy, "action_mode", None) or "residual"
    seeds = [int(s) for s in seeds]
    episodes = []
    for entry in entries:
        per_seed = [scenario_kwargs(entry, s, base) for s in seeds]
        layouts = None
        if entry.get("family"):  # each seed's placement: the obstacles, all else the entry's
            layouts = [kw.pop("obstacles") for kw in per_seed]
            if any(kw != per_seed[0] for kw in per_seed):
                raise ValueError(f"family {entry['family']!r} changes more than the obstacles")
        kw = {**per_seed[0], **getattr(policy, "env_overrides", {})}
        if layouts is not None:
            kw["obstacles"] = layouts[0]
        ms = run_batch(policy, kw, [base + s for s in seeds], mode=mode, max_steps=max_steps,
                       layouts=layouts, backend=backend)
        for s, m in zip(seeds, ms, strict=True):
            episodes.append({"scenario": entry["name"], "seed": s, "metrics": m})
            if progress:
                print(f"{entry['name']:>20s} seed {s}: rms {m['rms_formation_error']:.3f} m, "
                      f"collisions {m['collision_steps']:.0f}", flush=True)
    return {
        "policy": getattr(policy, "name", type(policy).__name__),
        "mode": mode,
        "suite": suite_name,
        "seeds": seeds,
        "split": split,
        "backend": backend or "default",
        "eval_seed_base": base,
        "max_steps": max_steps,
        "interval": "95% Student t over episodes (seeds): mean +- t(0.975, n-1) s / sqrt(n)",
        "summary": summarize(episodes),
        "episodes": episodes,
    }


_SHOWN = (("rms_formation_error", "RMS form. err [m]", 3),
          ("collision_steps", "collision steps", 1),
          ("collision_episode", "episodes w/ collision", 2),
          ("overlap_steps", "overlap steps", 1),
          ("min_separation", "min sep. [m]", 3),
          ("saturated_fraction", "time saturated", 3),
          ("control_effort", "effort", 3),
          ("leader_tracking_error", "leader err [m]", 3),
          ("turned_past_90", "turned > 90 deg", 2))


def markdown_table(results: dict[str, Any]) -> str:
    """The summary as a markdown table: mean [95% interval] per scenario and metric."""
    head = "| scenario | n | " + " | ".join(t for _, t, _ in _SHOWN) + " |"
    sep = "|---|---|" + "---|" * len(_SHOWN)
    lines = [f"Policy `{results['policy']}` ({results['mode']} mode), suite "
             f"`{results['suite']}`, seeds {results['seeds']}; {results['interval']}.", "",
             head, sep]
    for name, row in results["summary"].items():
        cells = []
        for key, _, d in _SHOWN:
            c = row[key]
            ci = f"[{c['low']:.{d}f}, {c['high']:.{d}f}]" if c["n"] > 1 else "[n/a]"
            cells.append(f"{c['mean']:.{d}f} {ci}")
        lines.append(f"| {name} | {row[_SHOWN[0][0]]['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(results: dict[str, Any], path: str | Path) -> Path:
    """Bar plot of the shown metrics per scenario with the 95% intervals (matplotlib, Agg)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - depends on the install
        raise ImportError('the plot needs matplotlib: pip install "carformation-env[plot]"') \
            from e
    names = [k for k in results["summary"] if k != "all"]
    fig = Figure(figsize=(3.2 * 3, 2.6 * 3), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 3)
    x = np.arange(len(names))
    for ax, (key, title, _) in zip(axes.ravel(), _SHOWN, strict=True):
        c = [results["summary"][n][key] for n in names]
        mean = np.array([v["mean"] for v in c])
        err = np.array([[v["mean"] - v["low"] for v in c], [v["high"] - v["mean"] for v in c]])
        ax.bar(x, mean, yerr=err, capsize=3, color="tab:blue")
        ax.set_title(title, fontsize=9)
        ax.set_xticks(x, names, rotation=45, ha="right", fontsize=7)
        ax.tick_params(axis="y", labelsize=7)
    fig.suptitle(f"{results['policy']} ({results['mode']}): mean and 95% interval", fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def compare(a: dict[str, Any], b: dict[str, Any],
            metrics: Sequence[str] = ("rms_formation_error", "collision_steps",
                                      "overlap_steps", "min_separation")) -> str:
    """Markdown table of policy ``b`` against ``a`` on the episodes both ran (same scenario and
    seed, so the same placements): means, the change b - a with its paired 95% t interval, and
    the relative change. Read the JSON of two runs of :func:`evaluate`."""
    key = {(e["scenario"], e["seed"]): e["metrics"] for e in a["episodes"]}
    pairs: dict[str, list[tuple[dict, dict]]] = {}
    for e in b["episodes"]:
        k = (e["scenario"], e["seed"])
        if k in key:
            pairs.setdefault(e["scenario"], []).append((key[k], e["metrics"]))
    if not pairs:
        raise ValueError("the two results share no (scenario, seed) episode")
    pairs["all"] = [p for v in list(pairs.values()) for p in v]
    lines = [f"`{b['policy']}` against `{a['policy']}`: mean of each, and the paired change "
             f"(b - a) with its 95% Student t interval over the shared episodes; n for 10 %: "
             f"the episodes a paired comparison of {metrics[0]} needs to resolve a change of "
             f"10 % of a's mean (half-width of the 95 % interval, from these episodes' spread).",
             "", "| scenario | n | " + " | ".join(metrics) + " | n for 10 % |",
             "|---|---|" + "---|" * (len(metrics) + 1)]
    for name, ps in pairs.items():
        need = seeds_to_resolve([p[0][metrics[0]] for p in ps], [p[1][metrics[0]] for p in ps])
        cells = []
        for m in metrics:
            va = np.array([p[0][m] for p in ps])
            vb = np.array([p[1][m] for p in ps])
            d = t_interval(vb - va)
            rel = (f"{100 * d['mean'] / va.mean():+.0f}%" if va.mean() != 0 else "n/a")
            ci = f"[{d['low']:+.3g}, {d['high']:+.3g}]" if d["n"] > 1 else "n/a"
            cells.append(f"{va.mean():.3g} -> {vb.mean():.3g} ({rel}; {ci})")
        lines.append(f"| {name} | {len(ps)} | " + " | ".join(cells)
                     + f" | {'n/a' if need is None else need} |")
    return "\n".join(lines) + "\n"


def seeds_to_resolve(a: Sequence[float], b: Sequence[float], fraction: float = 0.10
                     ) -> int | None:
    """Episodes a paired comparison needs so that the 95 % interval of the mean change b - a has
    a half-width of ``fraction`` of a's mean: n = (1.96 s / (fraction mean(a)))^2, s the
    standard deviation of the paired differences (None with fewer than 2 pairs or mean 0)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 2 or a.mean() == 0:
        return None
    sd = float(np.std(b - a, ddof=1))
    return max(2, math.ceil((1.96 * sd / (fraction * abs(a.mean()))) ** 2))


def select_entries(suite: str, scenarios: str | None) -> list[dict[str, Any]]:
    """The entries of ``SUITES[suite]`` named in the comma-separated ``scenarios`` (all if
    None or empty); an unknown name exits with a message listing the suite's names."""
    entries = SUITES[suite]
    if not scenarios:
        return list(entries)
    wanted = [s.strip() for s in scenarios.split(",") if s.strip()]
    known = [e["name"] for e in entries]
    bad = [w for w in wanted if w not in known]
    if bad:
        raise SystemExit(f"unknown scenario(s) {bad}; suite {suite!r} has {known}")
    return [e for e in entries if e["name"] in wanted]


def set_torch_threads(n: int) -> None:
    """``torch.set_num_threads(n)`` if torch is installed (saved models need it; the others
    never import it)."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"torch threads must be an int >= 1, got {n!r}")
    try:
        import torch
    except ImportError:  # pragma: no cover - depends on the install
        return
    torch.set_num_threads(n)


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"0,3,5"`` or ``"0-4,7"`` -> list of ints."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = (int(v) for v in part.split("-", 1))
            if b < a:
                raise ValueError(f"seed range {part!r} is empty")
            out.extend(range(a, b + 1))
        elif part:
            out.append(int(part))
    if not out:
        raise ValueError(f"no seeds in {text!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.evaluate",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", help="scripted, zero, random, lagcomp:K, lowpass:ALPHA or a "
                    "model .zip")
    ap.add_argument("--suite", default="default", choices=sorted(SUITES))
    ap.add_argument("--seeds", default="0-9", type=parse_seeds,
                    help=f"evaluation seeds: a range, a list or both (0-9, 0,3,5, 0-4,7; "
                         f"default 0-9); evaluation seed s resets the env with 10^9 + s "
                         f"(EVAL_SEED_BASE = {EVAL_SEED_BASE}), above every training seed")
    ap.add_argument("--split", default="test", choices=sorted(SPLITS),
                    help="test (default; seed s runs as 10^9 + s) or validation (2 x 10^9 + s: "
                         "for choosing checkpoints)")
    ap.add_argument("--backend", choices=("compiled", "numpy"),
                    help="the world step's backend (default: the env's, compiled)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--mode", choices=ACTION_MODES,
                    help="action mode (default: the policy's, else residual)")
    ap.add_argument("--scenarios", help="comma-separated subset of the suite's scenarios "
                    "(default: all); " + "; ".join(
                        f"suite {k}: {', '.join(e['name'] for e in v)}"
                        for k, v in SUITES.items()))
    ap.add_argument("--max-steps", type=int, help="cap every episode at this many steps")
    ap.add_argument("--policy-seed", type=int, default=0, help="seed of the random policy")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--torch-threads", type=int, default=1,
                    help="torch.set_num_threads for a saved model (1: fastest on 2 cores, and "
                         "no oversubscription when evaluations run side by side)")
    ap.add_argument("--compare", nargs=2, metavar=("DIR_A", "DIR_B"),
                    help="instead of running: compare two result directories (B against A)")
    args = ap.parse_args(argv)
    if args.compare:
        a, b = (json.loads((Path(d) / "results.json").read_text()) for d in args.compare)
        table = compare(a, b)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "compare.md").write_text(table)
        print(table)
        return 0
    if args.policy is None:
        ap.error("--policy is required (unless --compare)")
    set_torch_threads(args.torch_threads)
    if args.policy.endswith(".zip") and not Path(args.policy).is_file():
        ap.error(f"--policy {args.policy}: no such file (a saved model .zip)")
    try:
        policy = make_policy(args.policy, seed=args.policy_seed)
    except ValueError as e:
        ap.error(f"--policy: {e}")
    if args.mode and policy.action_mode and args.mode != policy.action_mode:
        raise SystemExit(f"--mode {args.mode} conflicts with the policy's {policy.action_mode}")
    entries = select_entries(args.suite, args.scenarios)
    results = evaluate(policy, entries, args.seeds, mode=args.mode, max_steps=args.max_steps,
                       progress=True, split=args.split, backend=args.backend)
    results["suite"] = args.suite if not args.scenarios else f"{args.suite}:{args.scenarios}"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2))
    table = markdown_table(results)
    (args.out / "results.md").write_text(table)
    if not args.no_plot:
        plot(results, args.out / "metrics.png")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
