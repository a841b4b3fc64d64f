"""Regenerate the figures that the README and the docs show, into ``docs/figures``.

Usage::

    python -m baselines.docs_figures [--out docs/figures]

Runs the paper scenario with the scripted controller (``baselines.paper_run``) and writes

* ``fig4_trajectories.png`` ... ``fig8_torques.png``: the paper's figures 4-8, reproduced;
* ``frame.png``: one frame of the environment's ``rgb_array`` rendering at t = 16 s (the group
  in its switch to the convoy in front of the first obstacle);
* ``paper_run.gif``: a short animation of the run (every 10th step, 2 frames per simulated second).

Every picture in the README and in ``docs/`` comes from this command.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import carformation_env
from baselines import paper_run, plots

FRAME_TIME = 16.0  # [s]


def render_frame(out: Path, t: float = FRAME_TIME) -> Path:
    """The PettingZoo env's ``rgb_array`` frame of the paper scenario (scripted) at time ``t``."""
    import imageio.v2 as imageio

    env = carformation_env.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    for _ in range(int(round(t / env.scenario.dt))):
        env.step(zeros)
    frame = env.render()
    env.close()
    path = out / "frame.png"
    imageio.imwrite(path, frame)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.docs_figures",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args(argv)

    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        paper_run.main(["--out", str(tmp_path), "--no-figures"])
        npz = tmp_path / "trajectory.npz"
        written = plots.make_figures(npz, args.out)
        written.append(plots.make_video(npz, args.out / "paper_run.gif", fps=10, every=10,
                                        width=480, height=360))
    written.append(render_frame(args.out))
    for p in written:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
