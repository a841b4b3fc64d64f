"""The learning-curve command: checkpoints found, evaluations cached, curve and figure written."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("matplotlib")
yaml = pytest.importorskip("yaml")

from baselines import evaluate as ev  # noqa: E402
from baselines import learning_curve as lc  # noqa: E402
from baselines.policies import SB3Policy, make_policy  # noqa: E402
from training import train  # noqa: E402

TINY = {
    "algo": "ppo", "mode": "residual", "seed": 0, "timesteps": 128, "n_envs": 2,
    "progress_bar": False, "checkpoint_freq": 64,
    "env": {"n_robots": 2, "obstacles": [], "max_episode_steps": 40},
    "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
            "policy_kwargs": {"net_arch": [16], "log_std_init": -2.0}},
}
ENTRIES = [{"name": "two", "env": {"n_robots": 2, "obstacles": [],
                                   "perturbation": {"position": 0.3, "heading": 0.1}}}]


def test_curve_evaluates_each_checkpoint_once_and_matches_evaluate(tmp_path, monkeypatch):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    run = tmp_path / "run"
    assert train.main(["--config", str(cfg), "--out", str(run), "--no-progress-bar"]) == 0
    found = lc.checkpoints(run)
    assert [s for s, _ in found] == [64, 128]  # the final model has the last checkpoint's steps
    assert [s for s, _ in lc.checkpoints(run, stride=2)] == [128]
    assert lc.training_return(run)  # rollout/ep_rew_mean was logged

    out = tmp_path / "curve"
    data = lc.curve(run, out, [0, 1], ENTRIES, max_steps=30, progress=False)
    assert sorted(data["points"], key=int) == ["64", "128"]
    # the cached numbers are what evaluate() gives for the same policy and validation seeds
    ref = ev.evaluate(SB3Policy(found[0][1]), ENTRIES, [0, 1], max_steps=30,
                      split="validation")
    test = ev.evaluate(SB3Policy(found[0][1]), ENTRIES, [0, 1], max_steps=30)
    assert test["summary"] != ref["summary"]  # the test seeds are other seeds
    assert data["points"]["64"]["rms_formation_error"] == ref["summary"]["all"][
        "rms_formation_error"]
    scripted = ev.evaluate(make_policy("scripted"), ENTRIES, [0, 1], max_steps=30,
                           split="validation")
    assert data["scripted"]["collision_steps"] == scripted["summary"]["all"]["collision_steps"]

    calls = []
    monkeypatch.setattr(ev, "evaluate", lambda *a, **k: calls.append(a) or ref)
    again = lc.curve(run, out, [0, 1], ENTRIES, max_steps=30, progress=False)
    assert calls == [] and again["points"] == data["points"]  # all cached
    lc.curve(run, out, [0], ENTRIES, max_steps=30, progress=False)
    assert len(calls) == 4  # other seeds: the cache is stale: scripted, base, 2 checkpoints

    png = lc.plot(data, out / "lc.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "curve.json").read_text())["key"]["seeds"] == [0]
    assert lc.main(["--replot", str(out / "curve.json"), "--out", str(tmp_path / "re")]) == 0
    assert (tmp_path / "re" / "learning_curve.png").stat().st_size > 1000


def test_main_refuses_a_directory_without_models(tmp_path):
    with pytest.raises(SystemExit, match="no checkpoints"):
        lc.main(["--run", str(tmp_path), "--out", str(tmp_path / "o")])
