"""The README's Python examples and commands run as printed (docs say what the code does)."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from carformation_env.envs.config import EnvConfig

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
TEXT = README.read_text()
BLOCKS = re.findall(r"```python\n(.*?)```", TEXT, flags=re.S)
STEP_CAP = 40  # every episode truncates here (the README's run 1400 steps): a fast test


def test_readme_has_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_example_runs(code, monkeypatch):
    # No display and no SDL variable needed: the examples render with "rgb_array" only.
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    monkeypatch.setattr(EnvConfig, "episode_steps", property(lambda self: STEP_CAP))
    code = code.replace("range(1400)", f"range({STEP_CAP + 5})")  # reaches the reset branch
    namespace: dict = {}
    exec(compile(code, str(README), "exec"), namespace)  # noqa: S102 - our own README
    env = namespace.get("env")
    assert env is not None  # every example builds an env


def test_readme_help_command_prints_the_manual():
    # "help(carformation_env.envs.parallel)", in a fresh interpreter (the subpackage not yet
    # imported: the package's lazy attributes must reach it)
    assert "help(carformation_env.envs.parallel)" in TEXT
    code = "import carformation_env; help(carformation_env.envs.parallel)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT, env={**os.environ, "PAGER": "cat"}, check=True)
    assert "Action modes" in out.stdout and "Version history" in out.stdout


def test_every_module_the_readme_runs_exists():
    mods = set(re.findall(r"python -m ([a-z_][a-z0-9_.]*)", TEXT)) - {"pytest"}
    assert {"baselines.paper_run", "baselines.evaluate", "training.train"} <= mods
    missing = [m for m in sorted(mods) if importlib.util.find_spec(m) is None]
    assert not missing
