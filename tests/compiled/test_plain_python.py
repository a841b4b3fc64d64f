"""``NUMBA_DISABLE_JIT=1`` runs the compiled core as plain Python, with the same results."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

_SCRIPT = """
import numpy as np
from carformation_env import compiled, world
from carformation_env.scenario import Scenario, ObstacleSpec, PerturbationSpec
import numba
assert numba.config.DISABLE_JIT
for n in (7, 80):  # dense and cell-list neighbours
    sc = Scenario(n_robots=n, perturbation=PerturbationSpec(0.3, 0.1),
                  obstacles=(ObstacleSpec((2.0, 0.3), 0.4),))
    prep = compiled.prepare(sc)
    W = world.reset(sc, np.random.default_rng(0))
    base, ctl = world.scripted_command(W, sc)
    for _ in range(3):
        c = compiled.step_and_command(W, base, prep, ctl)
        W, sinfo, base, ctl = world.step_and_command(W, base, sc, ctl)
        np.testing.assert_allclose(c[0].robots, W.robots, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose(c[2], base, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose(c[1].nearest_robot_distance, sinfo.nearest_robot_distance)
print("plain python ok")
"""


def test_runs_without_jit():
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1",
           "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True,
                         text=True, timeout=300, cwd=root)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "plain python ok" in out.stdout
