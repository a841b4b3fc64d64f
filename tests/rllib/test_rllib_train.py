"""RLlib PPO, one shared module for every follower: two iterations end to end, and zero init.

Small on purpose (2 cores shared): 4 robots (3 followers), 100-step episodes, one env runner,
400 env steps per iteration. About a minute.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="needs the rllib extra (its own virtualenv)")

from training import rllib_train  # noqa: E402

FOLLOWERS = ["robot_1", "robot_2", "robot_3"]
SMALL = ["--n-robots", "4", "--env", "max_episode_steps=100", "--train-batch-size", "400",
         "--minibatch-size", "128", "--num-epochs", "2", "--seed", "0"]


def test_two_iterations_report_agent_steps_for_every_follower(tmp_path, capsys):
    out = tmp_path / "run"
    assert rllib_train.main(["--num-env-runners", "1", "--iterations", "2", *SMALL,
                             "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    last = summary["last_iteration"]
    env_steps = last["env_steps"]
    assert env_steps >= 400
    assert sorted(last["agent_steps"]) == FOLLOWERS  # every follower, nothing else
    assert all(n == env_steps for n in last["agent_steps"].values())  # nobody left early
    assert last["module_steps"] == {"shared": len(FOLLOWERS) * env_steps}
    assert last["env_steps_lifetime"] >= 2 * 400
    assert np.isfinite(summary["episode_return_mean"])
    lines = (out / "results.jsonl").read_text().splitlines()
    assert [json.loads(x)["iteration"] for x in lines] == [1, 2]
    assert (out / "checkpoint").is_dir() and any((out / "checkpoint").iterdir())
    printed = capsys.readouterr().out
    assert "iter    1" in printed and "iter    2" in printed
    import ray

    assert not ray.is_initialized()  # shut down at the end


def test_zero_init_gives_a_zero_mean_action(tmp_path):
    import ray
    import torch
    from ray.tune.registry import register_env

    from carformation_env.envs.rllib import make_rllib_env

    args = rllib_train.parse_args(["--num-env-runners", "0", *SMALL])
    assert args.zero_init  # residual mode: on by default
    ray.init(include_dashboard=False, num_cpus=1, configure_logging=False)
    try:
        register_env(rllib_train.ENV_NAME, make_rllib_env)
        algo = rllib_train.build_config(args, rllib_train.env_config(args)).build_algo()
        rllib_train._apply_zero_init(algo, -2.0)
        module = algo.env_runner.module["shared"]  # the sampling copy, after the weight sync
        obs = torch.randn(5, module.observation_space.shape[0])
        logits = module.forward_inference({"obs": obs})["action_dist_inputs"]
        expected = torch.tensor([0.0, 0.0, -2.0, -2.0]).expand(5, 4)
        torch.testing.assert_close(logits, expected)
        algo.stop()
    finally:
        ray.shutdown()


def test_zero_init_with_tiny_noise_samples_the_scripted_run(tmp_path):
    """A remote env runner with the zero-initialised module and log-std -20 drives the paper's
    controller: its episode return is the zero-action run's, to float32 rounding."""
    import carformation_env

    env = carformation_env.parallel_env(n_robots=4, max_episode_steps=100)
    env.reset(seed=1)
    expected = 0.0
    while env.agents:
        _, rew, *_ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
        expected += sum(rew.values())
    out = tmp_path / "det"
    small = [*SMALL[:4], "--train-batch-size", "100", "--minibatch-size", "100",
             "--num-epochs", "1", "--seed", "0"]
    assert rllib_train.main(["--num-env-runners", "1", "--iterations", "1", *small,
                             "--log-std-init", "-20", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episode_return_mean"] == pytest.approx(expected, rel=1e-5, abs=1e-6)
