"""How long a chain the paper's controller holds: formation error against the number of robots.

Usage::

    python -m baselines.chain_length [--sizes 3,5,7,9,12,15,20,30,40] [--seeds 0-2]
        [--steps 800] [--formations arrowhead,convoy] [--json out.json]

Each follower tracks a slot relative to its *predecessor* (eqs 18-20), so errors can grow along
the chain. For every N, formation and seed it runs the scripted controller (zero residual) with
no obstacles, one fixed formation (no switching) and the followers' start perturbed by +-0.3 m
and +-10 degrees (spec section 7, "Other N"), and prints a markdown table: the RMS formation
error of the last 10 s, the largest error at the end, the largest |theta| of any robot over the
run (the leader drives straight along +x, so |theta| far above 90 degrees means a robot spun
round), and how many seeds ended with every error below 0.2 m. ``docs/model.md`` (section
*Chain length*) quotes it.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

import carformation_env
from baselines.evaluate import parse_seeds


def run(n: int, formation: str, seed: int, steps: int) -> dict[str, float]:
    """One run; see the module docstring for the measures."""
    env = carformation_env.parallel_env(
        n_robots=n, obstacles=[], formations=[formation], initial_formation=formation,
        perturbation={"position": 0.3, "heading": math.radians(10.0)},
        max_episode_steps=steps)
    env.reset(seed=seed)
    zero = {a: np.zeros(2, np.float32) for a in env.agents}
    errors, theta_max = [], 0.0
    for _ in range(steps):
        _, _, _, _, infos = env.step(zero)
        errors.append([i["formation_error"] for i in infos.values()])
        theta_max = max(theta_max, float(np.abs(env.world_state.robots[:, 2]).max()))
    e = np.asarray(errors)
    tail = e[-int(round(10.0 / env.scenario.dt)):]
    return {"rms_last_10s": float(np.sqrt(np.mean(tail ** 2))), "final_max": float(e[-1].max()),
            "theta_max_deg": math.degrees(theta_max)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.chain_length",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="3,5,7,9,12,15,20,30,40")
    parser.add_argument("--seeds", default="0-2")
    parser.add_argument("--steps", type=int, default=800, help="steps per run (dt = 0.05 s)")
    parser.add_argument("--formations", default="arrowhead,convoy")
    parser.add_argument("--json", help="write the per-run results here")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    results = []
    print("| N | formation | RMS error, last 10 s [m] | largest final error [m] | "
          "largest abs(theta) [deg] | seeds recovered (< 0.2 m) |")
    print("|---:|---|---:|---:|---:|---:|")
    for n in (int(x) for x in args.sizes.split(",")):
        for formation in args.formations.split(","):
            runs = [run(n, formation, s, args.steps) for s in seeds]
            results += [{"n": n, "formation": formation, "seed": s, **r}
                        for s, r in zip(seeds, runs, strict=True)]
            ok = sum(r["final_max"] < 0.2 for r in runs)
            print(f"| {n} | {formation} | {max(r['rms_last_10s'] for r in runs):.3f} | "
                  f"{max(r['final_max'] for r in runs):.3f} | "
                  f"{max(r['theta_max_deg'] for r in runs):.0f} | {ok}/{len(runs)} |",
                  flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
