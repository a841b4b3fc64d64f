"""How chaotic is the closed loop? A residual of 1e-6 against none, episode by episode.

Usage::

    python -m baselines.chaos --scenarios lag_0.2,sensor_noise --seeds 0-9 [--eps 1e-6]

For each suite scenario (``baselines.evaluate.SUITES["default"]``) and evaluation seed, runs the
scripted controller (zero residual on the saturated base) and the same with every action
changed by ``eps`` (a residual of ``eps`` N and rad/s), and prints both episodes' RMS formation
errors and their relative change. A difference this small is far below anything a policy
could mean, so the spread it causes is the noise floor of a one-episode comparison: why
``docs/training.md`` asks for paired comparisons over many seeds.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from baselines.evaluate import SUITES, evaluate, parse_seeds
from baselines.policies import Policy, ZeroResidual
from baselines.protocol import EVAL_SEED_BASE

__all__ = ["ConstantResidual", "chaos", "main"]


class ConstantResidual(Policy):
    """The same residual ``eps`` on every input of every agent (saturated base, scale 1)."""

    action_mode = "residual"
    env_overrides = {"residual_base": "saturated", "residual_scale": (1.0, 1.0)}

    def __init__(self, eps: float):
        self.eps = float(eps)
        self.name = f"constant:{eps:g}"

    def act(self, observations):
        return {a: np.full(2, self.eps) for a in observations}

    def act_batch(self, obs, core):
        return np.full(obs.shape[:2] + (2,), self.eps)


def chaos(entry: dict[str, Any], seeds, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """RMS formation errors ``(S,)`` of the zero residual and of the ``eps`` residual."""
    zero = ZeroResidual()
    zero.env_overrides = ConstantResidual.env_overrides
    out = []
    for pol in (zero, ConstantResidual(eps)):
        res = evaluate(pol, [entry], seeds)
        out.append(np.array([e["metrics"]["rms_formation_error"] for e in res["episodes"]]))
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.chaos",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default="lag_0.2,sensor_noise",
                    help="comma-separated names of the default suite's entries")
    ap.add_argument("--seeds", default="0-9", type=parse_seeds,
                    help=f"evaluation seeds (seed s runs as {EVAL_SEED_BASE} + s)")
    ap.add_argument("--eps", type=float, default=1e-6, help="the residual [N, rad/s]")
    args = ap.parse_args(argv)
    names = args.scenarios.split(",")
    for entry in (e for e in SUITES["default"] if e["name"] in names):
        a, b = chaos(entry, args.seeds, args.eps)
        rel = (b - a) / a
        print(f"{entry['name']}: RMS [m] without / with a residual of {args.eps:g}, per seed")
        for s, x, y, r in zip(args.seeds, a, b, rel, strict=True):
            print(f"  seed {s:>3d}: {x:.3f} / {y:.3f} ({100 * r:+.0f} %)")
        print(f"  mean {a.mean():.3f} / {b.mean():.3f}; |change| median "
              f"{100 * np.median(np.abs(rel)):.0f} %, largest {100 * np.abs(rel).max():.0f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
