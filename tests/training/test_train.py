"""The trainer: zero-initialised residual head, CLI end to end, checkpoints, resume, reload."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import yaml
from stable_baselines3 import PPO

import carformation_env
from baselines.scripted import rollout
from training import train
from training.vec_env import make_vec_env

TINY = {
    "algo": "ppo", "mode": "residual", "seed": 0, "timesteps": 256, "n_envs": 2,
    "progress_bar": False, "checkpoint_freq": 128,
    "env": {"n_robots": 2, "obstacles": [], "max_episode_steps": 40},
    "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
            "policy_kwargs": {"net_arch": [16], "log_std_init": -2.0}},
    "sac": {"learning_starts": 16, "batch_size": 16, "buffer_size": 1000,
            "policy_kwargs": {"net_arch": [16]}},
}


def _config(tmp_path: Path, **changes) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump({**TINY, **changes}))
    return p


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_initial_deterministic_residual_is_exactly_zero(algo):
    cfg = {**train.load_config(None), **TINY, "algo": algo}
    venv = train.make_env(cfg, seed=0)
    model = train.build_model(cfg, venv)
    obs = 5 * np.random.default_rng(0).normal(size=(2, venv.observation_space.shape[0]))
    actions, _ = model.predict(obs.astype(np.float32), deterministic=True)
    assert np.all(actions == 0.0)
    if algo == "ppo":  # the small initial std
        assert np.allclose(model.policy.log_std.detach().numpy(), -2.0)
    else:
        assert np.allclose(model.policy.actor.log_std.bias.detach().numpy(), -3.0)


def test_zero_residual_policy_rollout_equals_scripted_run():
    cfg = {**train.load_config(None), **TINY,
           "env": {"n_robots": 4, "max_episode_steps": 60}}  # the paper's obstacles
    venv = make_vec_env(1, train.env_kwargs(cfg))
    model = train.build_model(cfg, venv)
    venv.seed(0)
    obs = venv.reset()
    env = venv.envs[0]
    robots = []
    for _ in range(60):
        a, _ = model.predict(obs, deterministic=True)
        obs, _, done, _ = venv.step(a)
        if not done.any():
            robots.append(env._world.robots.copy())
    log = rollout(env.scenario, seed=0, max_steps=60)
    np.testing.assert_array_equal(np.array(robots), log["robots"][1:60])


def test_cli_trains_end_to_end_writes_outputs_and_resumes(tmp_path):
    cfg_path = _config(tmp_path)
    out = tmp_path / "run"
    assert train.main(["--config", str(cfg_path), "--out", str(out), "--torch-threads", "1",
                       "--no-progress-bar"]) == 0
    for name in ("model.zip", "vecnormalize.pkl", "config.yaml", "command.txt", "summary.json"):
        assert (out / name).is_file(), name
    assert list((out / "tb").rglob("events.out.tfevents*"))
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "model_128_steps.zip", "model_256_steps.zip",
        "model_vecnormalize_128_steps.pkl", "model_vecnormalize_256_steps.pkl"]
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["timesteps"] == 256 and saved["env"]["n_robots"] == 2
    assert "--config" in (out / "command.txt").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["num_timesteps"] == 256 and summary["env_steps_per_s"] > 0

    # resume from the first checkpoint: continues to the new total (timesteps is the total)
    out2 = tmp_path / "resumed"
    ckpt = out / "checkpoints" / "model_128_steps.zip"
    assert train.main(["--config", str(cfg_path), "--out", str(out2), "--timesteps", "384",
                       "--resume", str(ckpt), "--no-progress-bar"]) == 0
    s2 = json.loads((out2 / "summary.json").read_text())
    assert s2["num_timesteps"] == 384 and s2["trained_timesteps"] == 256
    assert PPO.load(out2 / "model.zip").num_timesteps == 384


def test_saved_model_reloads_to_identical_predictions(tmp_path):
    cfg = {**train.load_config(None), **TINY, "zero_init": False}
    venv = train.make_env(cfg, seed=1)
    model = train.build_model(cfg, venv)
    model.learn(64)
    model.save(tmp_path / "m.zip")
    again = PPO.load(tmp_path / "m.zip")
    obs = np.random.default_rng(0).normal(size=(8, venv.observation_space.shape[0]))
    obs = obs.astype(np.float32)
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = again.predict(obs, deterministic=True)
    assert np.any(a1 != 0)
    np.testing.assert_array_equal(a1, a2)


def test_unknown_config_key_and_bad_values_are_errors(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("algo: ppo\ntimestep: 10\n")
    with pytest.raises(ValueError, match="timestep"):
        train.load_config(p)
    with pytest.raises(ValueError, match="mode"):
        train.main(["--config", str(_config(tmp_path, mode="fly")), "--out", str(tmp_path)])


def test_shipped_configs_load_and_build():
    for name in ("residual_ppo", "residual_ppo_suite", "torque_ppo", "residual_sac"):
        path = Path(__file__).resolve().parents[2] / "training" / "configs" / f"{name}.yaml"
        cfg = train.load_config(path)
        train._check(cfg)
        env = carformation_env.parallel_env(**train.env_kwargs(cfg))
        env.reset(seed=0)
        assert cfg["torch_threads"] == 1


def test_env_variants_are_checked_and_counted(tmp_path):
    cfg = train.load_config(None)
    cfg["env_variants"] = [{"actuator": {"lag_time_constant": 0.3}}, {}]
    train._check(cfg)
    assert train.total_envs(cfg) == 2 * cfg["n_envs"]
    for bad, match in (([], "non-empty"), ([{"action_mode": "torque"}], "mode"),
                       ([{"residual_scale": [1, 1]}], "interface")):
        cfg["env_variants"] = bad
        with pytest.raises(ValueError, match=match):
            train._check(cfg)


def test_training_seeds_stay_below_the_evaluation_seeds(tmp_path):
    from baselines.evaluate import EVAL_SEED_BASE

    with pytest.raises(ValueError, match="evaluation seeds"):
        train.main(["--config", str(_config(tmp_path)), "--out", str(tmp_path),
                    "--seed", str(EVAL_SEED_BASE - 1)])


def test_two_seeded_training_runs_are_identical():
    import torch

    params = []
    for _ in range(2):
        cfg = {**train.load_config(None), **TINY, "seed": 3,
               "env": {**TINY["env"], "perturbation": {"position": 0.2}}}
        model = train.build_model(cfg, train.make_env(cfg, seed=3))
        model.learn(64)
        params.append(torch.nn.utils.parameters_to_vector(model.policy.parameters()))
    assert torch.equal(params[0], params[1])


def test_critic_warmup_freezes_the_actor_for_k_updates_then_frees_it():
    cfg = {**train.load_config(None), **TINY, "critic_warmup_updates": 2}
    venv = train.make_env(cfg, seed=0)
    model = train.build_model(cfg, venv)
    before = [p.detach().clone() for p in train.actor_parameters(model)]
    value_before = model.policy.value_net.weight.detach().clone()
    model.learn(2 * 32 * venv.num_envs, callback=train.critic_warmup_callback(2))
    assert all(np.array_equal(a.numpy(), p.detach().numpy())
               for a, p in zip(before, train.actor_parameters(model), strict=True))
    assert not np.array_equal(value_before.numpy(), model.policy.value_net.weight.detach().numpy())
    model.learn(32 * venv.num_envs, callback=train.critic_warmup_callback(0),
                reset_num_timesteps=False)
    assert all(p.requires_grad for p in train.actor_parameters(model))
    assert not all(np.array_equal(a.numpy(), p.detach().numpy())
                   for a, p in zip(before, train.actor_parameters(model), strict=True))


def test_critic_warmup_needs_an_on_policy_algorithm():
    with pytest.raises(ValueError, match="critic_warmup_updates"):
        train._check({**train.load_config(None), **TINY, "algo": "sac",
                      "critic_warmup_updates": 1})


@pytest.mark.parametrize("algo, extra", [
    ("ars", {"n_delta": 2, "n_top": 1, "n_eval_episodes": 1}),
    ("recurrentppo", {"n_steps": 16, "batch_size": 16, "n_epochs": 1,
                      "policy_kwargs": {"lstm_hidden_size": 8, "net_arch": [8]}}),
])
def test_sb3_contrib_algorithms_by_name_train_reload_and_evaluate(tmp_path, algo, extra):
    pytest.importorskip("sb3_contrib")
    from baselines import evaluate as ev
    from baselines.policies import SB3Policy

    cfg = _config(tmp_path, algo=algo, timesteps=64, checkpoint_freq=0, **{algo: extra})
    out = tmp_path / "run"
    assert train.main(["--config", str(cfg), "--out", str(out), "--no-progress-bar"]) == 0
    pol = SB3Policy(out / "model.zip")
    assert type(pol.model).__name__ == train.ALGOS[algo][1]
    m = ev.run_batch(pol, {"n_robots": 2, "obstacles": []}, [1, 2], max_steps=10)
    assert len(m) == 2 and all(np.isfinite(x["rms_formation_error"]) for x in m)
