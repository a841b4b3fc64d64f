"""The command lines tell a new user what they do and what went wrong (issue 13)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from baselines import evaluate as ev
from baselines import paper_run

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- baselines.evaluate
def test_evaluate_help_documents_seeds_and_scenarios(capsys):
    with pytest.raises(SystemExit) as info:
        ev.main(["--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse rewraps
    assert "10^9 + s" in text and str(ev.EVAL_SEED_BASE) in text and "0-9" in text
    for entry in ev.SUITES["default"]:
        assert entry["name"] in text


def test_evaluate_missing_policy_file_is_a_clean_error(tmp_path):
    out = subprocess.run([sys.executable, "-m", "baselines.evaluate", "--policy", "nosuch.zip",
                          "--out", str(tmp_path / "e")], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode != 0
    assert "nosuch.zip: no such file" in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "e").exists()


def test_evaluate_unknown_policy_is_a_clean_error(capsys):
    with pytest.raises(SystemExit) as info:
        ev.main(["--policy", "bogus", "--out", "unused"])
    assert info.value.code != 0 and "lagcomp:K" in capsys.readouterr().err


def test_one_seed_prints_no_zero_width_interval(tmp_path, capsys):
    assert ev.main(["--policy", "scripted", "--seeds", "3", "--scenarios", "paper",
                    "--max-steps", "5", "--no-plot", "--out", str(tmp_path)]) == 0
    table = capsys.readouterr().out
    row = next(line for line in table.splitlines() if line.startswith("| paper |"))
    assert "[n/a]" in row and "," not in row.split("|", 3)[3]  # no "[x, x]"
    assert "[n/a]" in (tmp_path / "results.md").read_text()


def test_compare_with_one_shared_episode_prints_na():
    ep = {"scenario": "paper", "seed": 0, "metrics": {m: 1.0 for m in ev.METRICS}}
    a = {"policy": "a", "episodes": [ep]}
    b = {"policy": "b", "episodes": [{**ep, "metrics": {m: 2.0 for m in ev.METRICS}}]}
    table = ev.compare(a, b)
    assert "n/a" in table and "[+1, +1]" not in table


def test_several_seeds_still_print_the_interval():
    r = {"policy": "p", "mode": "residual", "suite": "s", "seeds": [0, 1], "interval": "t",
         "summary": {"paper": {k: ev.t_interval([1.0, 2.0]) for k, _, _ in ev._SHOWN}}}
    assert "n/a" not in ev.markdown_table(r)


# --------------------------------------------------------------------------- training.train
def test_train_without_the_training_extra_names_it(monkeypatch, tmp_path):
    from training import train

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    with pytest.raises(SystemExit) as info:
        train.main(["--out", str(tmp_path / "run"), "--timesteps", "10"])
    msg = str(info.value.code)
    assert "stable_baselines3 is not installed" in msg and '".[training]"' in msg
    assert not (tmp_path / "run").exists()


def test_train_prints_outputs_and_episode_returns_at_default_verbosity(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    import yaml

    from training import train

    cfg = {"timesteps": 256, "n_envs": 2, "progress_bar": False, "checkpoint_freq": 0,
           "env": {"n_robots": 2, "obstacles": [], "max_episode_steps": 40},
           "ppo": {"n_steps": 64, "batch_size": 32, "n_epochs": 1,
                   "policy_kwargs": {"net_arch": [16]}}}
    assert cfg.get("verbose", train.DEFAULTS["verbose"]) == 0
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    assert train.main(["--config", str(p), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"writing to {out}" in text
    assert "episode return" in text and "agent-steps]" in text
    assert f"model: {out / 'model.zip'}" in text and f"TensorBoard logs: {out / 'tb'}" in text


# --------------------------------------------------------------------------- baselines.paper_run
def test_video_progress_reports_every_ten_percent(capsys):
    report = paper_run.video_progress()
    for k in range(1, 421):
        report(k, 420)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "video: 0% (1/420 frames)" and lines[-1] == "video: 100% (420/420 frames)"
    assert len(lines) == 11


def test_paper_run_prints_progress_while_the_video_is_written(tmp_path, capsys, monkeypatch):
    pytest.importorskip("pygame")
    pytest.importorskip("matplotlib")
    from baselines import plots

    monkeypatch.setattr(plots, "make_figures", lambda npz, out: [])  # the video only
    assert paper_run.main(["--out", str(tmp_path), "--duration", "1.0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    prog = [k for k, line in enumerate(lines) if re.fullmatch(r"video: \d+% \(\d+/20 frames\)",
                                                                line)]
    assert len(prog) >= 5 and lines[prog[-1]] == "video: 100% (20/20 frames)"
    after = lines[prog[-1] + 1]  # the video's path, once written
    assert after.startswith("video: ") and after.endswith((".mp4", ".gif"))
