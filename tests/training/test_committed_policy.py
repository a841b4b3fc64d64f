"""The committed residual SAC policy (training/models/residual_lagcomp5_sac, issue 16): loadable,
in budget, evaluated with its training interface (the lead-compensation base), and not the zero
residual."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

import carformation_env  # noqa: E402
from baselines import evaluate as ev  # noqa: E402
from baselines.policies import SB3Policy, make_policy  # noqa: E402

MODEL = Path(__file__).resolve().parents[2] / "training" / "models" / "residual_lagcomp5_sac"


def test_the_files_are_there_and_the_run_kept_the_budget():
    for name in ("model.zip", "vecnormalize.pkl", "config.yaml", "command.txt",
                 "summary.json"):
        assert (MODEL / name).is_file(), name
    summary = json.loads((MODEL / "summary.json").read_text())
    cfg = yaml.safe_load((MODEL / "config.yaml").read_text())
    assert summary["num_timesteps"] >= cfg["timesteps"]
    assert summary["wall_time_s"] <= 2 * 3600  # trained on this machine in at most two hours
    # the committed model is the checkpoint chosen on validation seeds, within the run
    assert 0 < summary["committed_checkpoint"] <= summary["num_timesteps"]
    assert summary["resumed_from"] is None
    assert "training.train" in (MODEL / "command.txt").read_text()
    assert (MODEL / "model.zip").stat().st_size < 1_000_000  # small


def test_it_acts_through_its_training_interface_and_is_not_zero():
    pol = SB3Policy(MODEL / "model.zip")
    assert pol.action_mode == "residual"
    assert pol.env_overrides["residual_base"] == "lagcomp"
    assert pol.env_overrides["lagcomp_gain"] == 5.0 and pol.env_overrides["observe_plant"]
    kw = {**ev.scenario_kwargs(ev.SUITES["default"][1], 0), **pol.env_overrides}  # lag_0.2
    env = carformation_env.parallel_env(**kw)
    obs, _ = env.reset(seed=ev.EVAL_SEED_BASE)
    pol.reset(env, 0)
    a1 = pol.act(obs)
    a2 = SB3Policy(MODEL / "model.zip").act(obs)
    for k in obs:
        assert a1[k].shape == (2,) and np.all(np.abs(a1[k]) <= 1.0)
        np.testing.assert_array_equal(a1[k], a2[k])  # a reload predicts the same
    assert max(float(np.abs(a).max()) for a in a1.values()) > 1e-3  # it learned a residual
    # a short episode under the evaluation harness differs from its base (the lead compensation)
    m = ev.run_episode(pol, kw, ev.EVAL_SEED_BASE, max_steps=100)
    base = ev.run_episode(make_policy("lagcomp:5"), kw, ev.EVAL_SEED_BASE, max_steps=100)
    assert m["control_effort"] != base["control_effort"]
