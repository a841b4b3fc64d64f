"""Train one shared policy for every follower with Ray RLlib's PPO (on one machine or a cluster).

Usage::

    python -m training.rllib_train --num-env-runners K --iterations N \\
        [--n-robots 7] [--mode residual|torque|acceleration] [--env KEY=VALUE ...] \\
        [--seed S] [--train-batch-size B] [--minibatch-size M] [--num-epochs E] [--lr LR] \\
        [--hidden 64,64] [--no-zero-init] [--out DIR] [--address auto|HOST:PORT]

Needs the ``rllib`` extra, in its own virtualenv (ray 2.61 pins gymnasium==1.2.2)::

    pip install torch==2.13.0 && pip install -e ".[rllib]"

The environment is :func:`carformation_env.parallel_env` (keyword arguments from ``--n-robots``,
``--mode`` and ``--env KEY=VALUE``, the value parsed as YAML) seen through RLlib's
``ParallelPettingZooEnv`` (our subclass :class:`carformation_env.envs.rllib.CarFormationRLlibEnv`
fixes its render call and its ``__all__`` flags). Every follower maps to the one RLModule
``shared`` (parameter sharing, as the stable-baselines3 trainer). RLlib's new API stack:
``K`` remote env runners sample (``K = 0``: the driver samples itself), the learner runs in the
driver (``--num-learners 0``) or in ``--num-learners`` remote actors.

Locally (no ``--address``) the script starts a private Ray instance on loopback (no dashboard,
usage stats off, ``--num-cpus`` logical CPUs, default K + 1) and shuts it down at the end. With
``--address auto`` (or ``HOST:PORT``) it joins a running cluster (``ray start --head`` on the
head node, ``ray start --address HEAD:6379`` on the others; see ``docs/scaling.md``), where the
same command places the K env runners on any node with a free CPU.

Every iteration prints one line (iteration, env and agent steps sampled, mean episode return,
time) and appends the iteration's scalar results to ``DIR/results.jsonl``; at the end DIR holds
``checkpoint/`` (``Algorithm.save_to_path``; ``Algorithm.from_checkpoint`` restores it),
``summary.json`` (steps, wall time, the last iteration's per-agent and per-module step counts)
and ``command.txt``.

In residual mode the policy starts at zero (``--zero-init``, the default, as the SB3 trainer):
the weights and bias of the mean half of the action head are zero and the log-std half outputs
``--log-std-init`` (default -2), so the first rollouts are the paper's controller plus small
exploration noise.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import carformation_env
from carformation_env.envs.actions import ACTION_MODES

__all__ = ["build_config", "env_config", "main", "parse_args", "zero_init_action_head"]

MODES = ACTION_MODES
ENV_NAME = "carformation"
MODULE_ID = "shared"


def _parse_env_items(items: list[str]) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--env takes KEY=VALUE, got {item!r}")
        out[key] = yaml.safe_load(value)
    return out


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m training.rllib_train",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--num-env-runners", type=int, default=1, dest="num_env_runners",
                    help="remote RLlib env runners (0: sample in the driver); default 1")
    ap.add_argument("--num-envs-per-env-runner", type=int, default=1,
                    dest="num_envs_per_env_runner")
    ap.add_argument("--num-learners", type=int, default=0, dest="num_learners",
                    help="remote learner actors (0: learn in the driver); default 0")
    ap.add_argument("--iterations", type=int, default=10, help="training iterations")
    ap.add_argument("--n-robots", type=int, default=None, dest="n_robots",
                    help="robots incl. the leader (default: the scenario's, 7)")
    ap.add_argument("--mode", choices=MODES, default="residual", help="action mode")
    ap.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                    help="a parallel_env keyword argument (value parsed as YAML); repeatable")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-batch-size", type=int, default=4000, dest="train_batch_size",
                    help="env steps per iteration (train_batch_size_per_learner)")
    ap.add_argument("--minibatch-size", type=int, default=512, dest="minibatch_size")
    ap.add_argument("--num-epochs", type=int, default=5, dest="num_epochs")
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--hidden", default="64,64", help="MLP widths, comma separated")
    ap.add_argument("--zero-init", action=argparse.BooleanOptionalAction, default=None,
                    dest="zero_init", help="start at a zero action (default: on in residual mode)")
    ap.add_argument("--log-std-init", type=float, default=-2.0, dest="log_std_init")
    ap.add_argument("--out", type=Path, default=None, help="output directory")
    ap.add_argument("--address", default=None,
                    help="join a running Ray cluster ('auto' or HOST:PORT); default: start a "
                         "private local instance")
    ap.add_argument("--num-cpus", type=int, default=None, dest="num_cpus",
                    help="logical CPUs of the private local instance (default K + 1)")
    ap.add_argument("--torch-threads", type=int, default=1, dest="torch_threads",
                    help="torch.set_num_threads of the driver (its learner); Ray gives each "
                         "1-CPU env runner OMP_NUM_THREADS=1")
    args = ap.parse_args(argv)
    for name in ("num_env_runners", "num_learners"):
        if getattr(args, name) < 0:
            ap.error(f"--{name.replace('_', '-')} must be >= 0")
    for name in ("iterations", "num_envs_per_env_runner", "train_batch_size",
                 "minibatch_size", "num_epochs", "torch_threads"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.zero_init is None:
        args.zero_init = args.mode == "residual"
    return args


def env_config(args: argparse.Namespace) -> dict[str, Any]:
    """The ``parallel_env`` keyword arguments of this run (validated by building one env)."""
    cfg = _parse_env_items(args.env)
    if "action_mode" in cfg:
        raise ValueError("set the action mode with --mode, not --env action_mode=...")
    cfg["action_mode"] = args.mode
    if args.n_robots is not None:
        cfg["n_robots"] = args.n_robots
    carformation_env.parallel_env(**cfg).close()  # unknown keys fail here, before Ray starts
    return cfg


def build_config(args: argparse.Namespace, env_cfg: dict[str, Any]):
    """The RLlib ``PPOConfig`` of this run (new API stack, one shared module)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    hidden = [int(h) for h in str(args.hidden).split(",") if h.strip()]
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_cfg)
        .framework("torch")
        .env_runners(num_env_runners=args.num_env_runners,
                     num_envs_per_env_runner=args.num_envs_per_env_runner,
                     num_cpus_per_env_runner=1)
        .learners(num_learners=args.num_learners)
        .multi_agent(policies={MODULE_ID},
                     policy_mapping_fn=lambda agent_id, *a, **k: MODULE_ID)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=hidden,
                                                   fcnet_activation="tanh"))
        .training(train_batch_size_per_learner=args.train_batch_size,
                  minibatch_size=args.minibatch_size, num_epochs=args.num_epochs,
                  lr=args.lr, gamma=args.gamma)
        .debugging(seed=args.seed)
    )


def zero_init_action_head(module: Any, log_std_init: float) -> None:
    """Zero the mean half of a default PPO torch module's action head; its log-std half gets
    zero weights and bias ``log_std_init``. The deterministic action is then 0 everywhere."""
    import torch

    last = [m for m in module.pi.modules() if isinstance(m, torch.nn.Linear)][-1]
    n = last.out_features // 2
    with torch.no_grad():
        last.weight.zero_()
        last.bias[:n].zero_()
        last.bias[n:].fill_(float(log_std_init))


def _apply_zero_init(algo: Any, log_std_init: float) -> None:
    def fn(learner):
        zero_init_action_head(learner.module[MODULE_ID], log_std_init)

    algo.learner_group.foreach_learner(fn)
    # wait for the remote env runners to hold the new weights (the default, timeout 0, is
    # fire-and-forget: the first sample could then race the sync and use the random init)
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group,
                                       inference_only=True, timeout_seconds=120.0)


def _scalars(d: Any, prefix: str = "") -> dict[str, Any]:
    """The result dict flattened to ``a/b/c`` keys, numbers only."""
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_scalars(v, f"{prefix}{k}/"))
    elif isinstance(d, (bool, int, float)) or (hasattr(d, "item") and getattr(d, "ndim", 1) == 0):
        v = d.item() if hasattr(d, "item") else d
        if isinstance(v, (bool, int, float)):
            out[prefix[:-1]] = v
    return out


def _num(v: Any) -> Any:
    """A plain int (or float) from RLlib's numpy scalars; None stays None."""
    if v is None:
        return None
    v = v.item() if hasattr(v, "item") else v
    return int(v) if float(v).is_integer() else float(v)


def step_counts(result: dict[str, Any]) -> dict[str, Any]:
    """Env, agent (per agent id) and module (per module id) steps sampled in this iteration,
    from ``result["env_runners"]``, as plain ints."""
    er = result.get("env_runners", {})
    return {
        "env_steps": _num(er.get("num_env_steps_sampled")),
        "agent_steps": {str(k): _num(v) for k, v in
                        sorted((er.get("num_agent_steps_sampled") or {}).items())},
        "module_steps": {str(k): _num(v) for k, v in
                         sorted((er.get("num_module_steps_sampled") or {}).items())},
        "env_steps_lifetime": _num(er.get("num_env_steps_sampled_lifetime")),
    }


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    env_cfg = env_config(args)
    out = args.out or Path("runs") / f"rllib_ppo_{args.mode}_s{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.txt").write_text(
        "python -m training.rllib_train " + shlex.join(str(a) for a in argv) + "\n")

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # this process (and its Ray) only
    import ray
    import torch
    from ray.tune.registry import register_env

    from carformation_env.envs.rllib import make_rllib_env  # needs the rllib extra

    if args.address is None:
        ray.init(include_dashboard=False, num_cpus=args.num_cpus or args.num_env_runners + 1,
                 log_to_driver=True, configure_logging=False)
    else:
        ray.init(address=args.address, include_dashboard=False)
    torch.set_num_threads(args.torch_threads)
    results_path = out / "results.jsonl"
    results_path.write_text("")
    try:
        register_env(ENV_NAME, make_rllib_env)
        algo = build_config(args, env_cfg).build_algo()
        if args.zero_init:
            _apply_zero_init(algo, args.log_std_init)
        t0 = time.perf_counter()
        result: dict[str, Any] = {}
        for it in range(1, args.iterations + 1):
            result = algo.train()
            counts = step_counts(result)
            ret = result.get("env_runners", {}).get("episode_return_mean")
            ret_s = "n/a (no episode ended yet)" if ret is None else f"{ret:.3f}"
            print(f"iter {it:4d}  env_steps {counts['env_steps']}  agent_steps "
                  f"{sum(counts['agent_steps'].values())} over {len(counts['agent_steps'])} "
                  f"agents  module_steps {counts['module_steps']}  "
                  f"episode_return_mean {ret_s}  t {time.perf_counter() - t0:.1f} s",
                  flush=True)
            with results_path.open("a") as f:
                f.write(json.dumps({"iteration": it, **_scalars(result)}) + "\n")
        wall = time.perf_counter() - t0
        ckpt = algo.save_to_path(str((out / "checkpoint").resolve()))
        counts = step_counts(result)
        summary = {
            "iterations": args.iterations, "wall_time_s": wall, "mode": args.mode,
            "num_env_runners": args.num_env_runners, "seed": args.seed,
            "env_config": env_cfg, "last_iteration": counts,
            "episode_return_mean": result.get("env_runners", {}).get("episode_return_mean"),
            "checkpoint": str(ckpt), "ray": ray.__version__,
        }
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
        print(json.dumps(summary, indent=2, default=str))
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
