"""Learning curve of a training run against the scripted controller, on held-out seeds.

Usage::

    python -m baselines.learning_curve --run RUN_DIR --seeds 0-1 --out DIR
        [--scenarios a,b] [--suite default] [--max-steps N] [--stride K]
    python -m baselines.learning_curve --replot DIR/curve.json --out DIR   # figure only

``RUN_DIR`` is what ``python -m training.train --out RUN_DIR`` wrote. Every checkpoint
(``checkpoints/model_N_steps.zip``, with its VecNormalize statistics) and the final
``model.zip`` is evaluated over the suite x seeds with :func:`baselines.evaluate.evaluate`
(on the validation seeds by default, ``--split validation``: seed s is
``VALIDATION_SEED_BASE + s``, apart from the training and the test seeds; pick the checkpoint
there, and report it with ``baselines.evaluate`` on test seeds), and so is the scripted
controller, once. Per checkpoint the suite's mean RMS formation error and collision steps
(with 95% Student t intervals over all episodes) go into ``DIR/curve.json`` (each evaluation is
cached there: a rerun evaluates only new checkpoints), and ``DIR/learning_curve.png`` shows

1. the training return per agent-episode (``rollout/ep_rew_mean`` of the run's TensorBoard log)
   against agent-steps, and
2. the held-out RMS formation error and collision steps of the checkpoints against agent-steps,
   with the scripted controller's as a dashed line and band.

Step 0 is the zero-initialised policy (zero residual) on the run's residual base, evaluated
once as ``base``: the scripted controller itself, or for ``residual_base: lagcomp`` the lead
compensation; the figure draws it as a dotted line beside the scripted controller's.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

from baselines import evaluate as ev  # ev.evaluate looked up at call time (tests replace it)
from baselines.evaluate import SUITES, parse_seeds, select_entries, set_torch_threads
from baselines.policies import SB3Policy, make_policy

__all__ = ["checkpoints", "training_return", "curve", "plot", "main"]

_STEPS = re.compile(r"model_(\d+)_steps\.zip$")
CURVE_METRICS = ("rms_formation_error", "collision_steps")


def checkpoints(run: Path, stride: int = 1) -> list[tuple[int, Path]]:
    """``(agent-steps, path)`` of the run's checkpoints (every ``stride``-th, counted from the
    first) and final model, by steps."""
    run = Path(run)
    out = [(int(m.group(1)), p) for p in sorted((run / "checkpoints").glob("model_*_steps.zip"))
           if (m := _STEPS.search(p.name))]
    out = sorted(out)[stride - 1::stride]
    final = run / "model.zip"
    summary = run / "summary.json"
    if final.exists() and summary.exists():
        steps = int(json.loads(summary.read_text())["num_timesteps"])
        if steps not in {s for s, _ in out}:
            out.append((steps, final))
    return sorted(out)


def training_return(run: Path) -> list[tuple[int, float]]:
    """``(agent-steps, rollout/ep_rew_mean)`` from the run's TensorBoard events (empty if the
    log or tensorboard is missing)."""
    try:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    except ImportError:  # pragma: no cover - tensorboard is in the training extra
        return []
    points: dict[int, float] = {}
    for d in sorted((Path(run) / "tb").glob("*")):
        ea = EventAccumulator(str(d), size_guidance={"scalars": 0})
        ea.Reload()
        if "rollout/ep_rew_mean" in ea.Tags()["scalars"]:
            points.update({int(e.step): float(e.value) for e in ea.Scalars("rollout/ep_rew_mean")})
    return sorted(points.items())


def _summary(results: dict[str, Any]) -> dict[str, dict[str, float]]:
    row = results["summary"]["all"]
    return {k: row[k] for k in CURVE_METRICS}


def curve(run: Path, out: Path, seeds, entries=None, suite: str = "default",
          max_steps: int | None = None, progress: bool = True, stride: int = 1,
          split: str = "validation") -> dict[str, Any]:
    """Evaluate the scripted controller and every checkpoint not yet in ``out/curve.json``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache_path = out / "curve.json"
    entries = SUITES[suite] if entries is None else entries
    key = {"run": str(Path(run).resolve()), "seeds": [int(s) for s in seeds],
           "scenarios": [e["name"] for e in entries], "max_steps": max_steps, "split": split}
    data = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    if data.get("key") != key:
        data = {"key": key, "scripted": None, "points": {}}
    if data["scripted"] is None:
        res = ev.evaluate(make_policy("scripted"), entries, seeds, max_steps=max_steps,
                       split=split)
        data["scripted"] = _summary(res)
        cache_path.write_text(json.dumps(data, indent=2))
    found = checkpoints(run, stride)
    if data.get("base") is None and found:
        # the zero residual through the run's interface: its residual base (for
        # residual_base: lagcomp the lead compensation, else the scripted controller)
        zero = make_policy("zero")
        zero.env_overrides = SB3Policy(found[0][1]).env_overrides
        data["base"] = _summary(ev.evaluate(zero, entries, seeds, max_steps=max_steps,
                                         split=split))
        data["base_interface"] = zero.env_overrides
        cache_path.write_text(json.dumps(data, indent=2))
    for steps, path in found:
        if str(steps) in data["points"]:
            continue
        res = ev.evaluate(SB3Policy(path), entries, seeds, max_steps=max_steps, split=split)
        data["points"][str(steps)] = {"path": str(path), **_summary(res)}
        cache_path.write_text(json.dumps(data, indent=2))
        if progress:
            p = data["points"][str(steps)]
            print(f"{steps:>10d} agent-steps: RMS {p['rms_formation_error']['mean']:.3f} m, "
                  f"collision steps {p['collision_steps']['mean']:.1f}", flush=True)
    data["training_return"] = training_return(run)
    cache_path.write_text(json.dumps(data, indent=2))
    return data


def plot(data: dict[str, Any], path: Path) -> Path:
    """The two-panel figure of the module docstring (matplotlib, Agg)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 3.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    tr = data.get("training_return") or []
    if tr:
        s, r = np.array(tr).T
        axes[0].plot(s / 1e6, r, color="tab:blue")
    axes[0].set_title("training return per agent-episode", fontsize=10)
    axes[0].set_xlabel("agent-steps [M]")
    pts = sorted((int(k), v) for k, v in data["points"].items())
    steps = np.array([0] + [k for k, _ in pts]) / 1e6
    split = data["key"].get("split", "test")
    titles = {"rms_formation_error": f"{split} RMS formation error [m]",
              "collision_steps": f"{split} collision agent-steps / episode"}
    for ax, m in zip(axes[1:], CURVE_METRICS, strict=True):
        ref = data["scripted"][m]
        base = data.get("base") or {m: ref}  # step 0: the zero residual on the run's base
        cells = [base[m]] + [v[m] for _, v in pts]
        mean = np.array([c["mean"] for c in cells])
        lo = np.array([c["low"] for c in cells])
        hi = np.array([c["high"] for c in cells])
        ax.fill_between(steps, lo, hi, color="tab:orange", alpha=0.25, lw=0)
        ax.plot(steps, mean, "o-", color="tab:orange", ms=3, label="residual PPO")
        ax.axhline(ref["mean"], color="k", ls="--", lw=1, label="scripted (paper)")
        if data.get("base") is not None:
            ax.axhline(base[m]["mean"], color="tab:green", ls=":", lw=1.2,
                       label="zero residual on the run's base")
        ax.axhspan(ref["low"], ref["high"], color="k", alpha=0.08, lw=0)
        ax.set_title(titles[m], fontsize=10)
        ax.set_xlabel("agent-steps [M]")
        ax.set_ylim(bottom=0)
    axes[1].legend(fontsize=8)
    k = data["key"]
    fig.suptitle(f"{len(k['scenarios'])} scenarios x {split} seeds {k['seeds']}; "
                 "mean and 95% t interval over episodes", fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.learning_curve",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, help="the trainer's --out directory")
    ap.add_argument("--replot", type=Path, metavar="CURVE_JSON",
                    help="only redraw the figure from a curve.json this command wrote")
    ap.add_argument("--seeds", default="0-1", type=parse_seeds)
    ap.add_argument("--split", default="validation", choices=("validation", "test"),
                    help="seeds to evaluate the checkpoints on (default validation: the split "
                         "for choosing a checkpoint; report test numbers with evaluate)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--suite", default="default", choices=sorted(SUITES))
    ap.add_argument("--scenarios", help="comma-separated subset of the suite's scenarios")
    ap.add_argument("--max-steps", type=int, help="cap every episode at this many steps")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch.set_num_threads")
    ap.add_argument("--stride", type=int, default=1,
                    help="evaluate every K-th checkpoint (and the final model)")
    args = ap.parse_args(argv)
    if args.stride < 1:
        ap.error(f"--stride must be >= 1, got {args.stride}")
    if args.replot is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        print(plot(json.loads(args.replot.read_text()), args.out / "learning_curve.png"))
        return 0
    set_torch_threads(args.torch_threads)
    if args.run is None:
        ap.error("--run is required (unless --replot)")
    if not checkpoints(args.run, args.stride):
        raise SystemExit(f"{args.run}: no checkpoints/model_N_steps.zip and no model.zip")
    entries = select_entries(args.suite, args.scenarios)
    data = curve(args.run, args.out, args.seeds, entries, args.suite, args.max_steps,
                 stride=args.stride, split=args.split)
    print(plot(data, args.out / "learning_curve.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
