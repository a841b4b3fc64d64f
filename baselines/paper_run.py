"""Placeholder main job: one robot driven open-loop, until the scripted controller lands.

Usage: ``python -m baselines.paper_run --out DIR``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from carformation_env import dynamics, integrators
from carformation_env.params import VehicleParams


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("out/paper_run"))
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args(argv)
    params = VehicleParams()
    dt = 0.05
    state = np.array([0.0, 0.0, 0.0, 0.0, 0.5])
    control = np.array([0.1, 0.0])
    work = 0.0
    t0 = float(dynamics.kinetic_energy(state, params))
    for _ in range(int(round(args.duration / dt))):
        u0 = state[4]
        state = integrators.step(state, control, dt, params)
        work += control[0] * 0.5 * (u0 + state[4]) * dt
    metrics = {"final_state": state.tolist(), "energy_gain_J": float(
        dynamics.kinetic_energy(state, params)) - t0, "work_J": work}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    print(json.dumps(metrics, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
