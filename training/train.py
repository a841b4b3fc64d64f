"""Train a shared policy for every follower with stable-baselines3 (PPO or SAC).

Usage::

    python -m training.train --config training/configs/residual_ppo.yaml \\
        [--algo ppo|sac] [--mode residual|torque] [--timesteps N] [--seed S] [--n-envs K] \\
        [--out DIR] [--resume CHECKPOINT.zip] [--torch-threads 1] [--no-progress-bar]

The YAML config (keys in :data:`DEFAULTS`; an unknown key is an error) holds the environment's
keyword arguments (``env:``, anything ``carformation_env.parallel_env`` accepts), the algorithm's
keyword arguments (``ppo:`` / ``sac:``, passed to the SB3 constructor; the section of the chosen
algorithm is used), ``timesteps``, ``seed``, ``n_envs``, VecNormalize settings and checkpointing.
Command-line flags override the file. ``timesteps`` counts agent-steps (SB3's ``num_timesteps``:
one per slot of the VecEnv, i.e. per robot per environment step) and is the *total*: a resumed
run trains only the remainder.

DIR receives ``model.zip`` and ``vecnormalize.pkl`` (the final policy and observation/reward
statistics), ``config.yaml`` (the resolved config, overrides applied), ``command.txt`` (the exact
command), ``summary.json`` (timesteps, wall time, env-steps/s), ``checkpoints/`` (model,
VecNormalize and, for SAC, replay-buffer checkpoints) and ``tb/`` (TensorBoard logs).

The console shows where the run is written, the mean episode return (per agent) after each
rollout in which episodes ended (at most every 10 s; SB3's own log needs ``verbose: 1``), and
at the end where the model and the logs are. Without torch and stable-baselines3 the command
exits with the extra to install (``training``).

In residual mode the policy starts at zero output (``zero_init``): the mean layer of the action
head has zero weights and bias, and the initial std is small (``log_std_init``, -2 for PPO), so
the first rollout is the paper's controller plus small exploration noise.
"""

from __future__ import annotations

import argparse
import copy
import json
import re
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from baselines.protocol import ALGOS, EVAL_SEED_BASE, INTERFACE_KEYS, algo_class, stats_path_for
from carformation_env import compiled
from carformation_env.envs.actions import ACTION_MODES
from training import console

__all__ = ["DEFAULTS", "load_config", "build_model", "zero_init_action_head", "main"]

ON_POLICY = ("ppo", "recurrentppo")
"""Algorithms whose actor can be frozen for a critic warm-up (``critic_warmup_updates``)."""
MODES = ACTION_MODES
"""The action modes (``carformation_env.envs.actions``), the config's ``mode``."""

DEFAULTS: dict[str, Any] = {
    "algo": "ppo",
    "mode": "residual",
    "seed": 0,
    "timesteps": 100_000,
    "n_envs": 4,
    "backend": "python",
    "env_backend": None,
    "torch_threads": 1,
    "zero_init": True,
    "progress_bar": True,
    "verbose": 0,
    "checkpoint_freq": 50_000,
    "policy": None,
    "stagger_resets": True,
    "critic_warmup_updates": 0,
    "vec_normalize": {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0},
    "env": {},
    "env_variants": None,
    **{name: {} for name in ALGOS},
}
"""Every allowed top-level config key with its default. ``checkpoint_freq`` is in agent-steps
(0: no checkpoints); ``vec_normalize`` is VecNormalize's keyword arguments, or null for none;
``env_variants`` is null or a list of env overrides (mappings merged over ``env``): then
``n_envs`` environments of each variant train side by side (``training.vec_env.ConcatVecEnv``),
environment k of the whole seeded seed + k. ``policy`` is the SB3 policy class name (None: the
algorithm's default in :data:`ALGOS`); ``stagger_resets`` cuts each environment's first episode
at a random length so rollouts are not phase-locked (``training.vec_env``);
``env_backend`` is the environments' ``backend=`` (``"compiled"`` or ``"numpy"``; null: the
env's default, compiled), passed to every training environment (``backend`` names the VecEnv
kind, ``training.vec_env.BACKENDS``); ``critic_warmup_updates`` = K > 0 freezes the actor
(policy network, action head, log-std) for the first K updates of an on-policy algorithm, so
the value function learns the base controller's returns before the policy moves."""


def load_config(path: str | Path | None) -> dict[str, Any]:
    """The config file merged over :data:`DEFAULTS`; unknown keys raise ``ValueError``."""
    cfg = copy.deepcopy(DEFAULTS)
    if path is None:
        return cfg
    import yaml

    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"config {path} must hold a mapping at the top level")
    unknown = sorted(set(data) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown} in {path}; allowed: {sorted(DEFAULTS)}")
    cfg.update(data)
    return cfg


def _check(cfg: dict[str, Any]) -> None:
    if cfg["algo"] not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {cfg['algo']!r}")
    k = cfg["critic_warmup_updates"]
    if isinstance(k, bool) or not isinstance(k, int) or k < 0:
        raise ValueError(f"critic_warmup_updates must be an int >= 0, got {k!r}")
    if k and cfg["algo"] not in ON_POLICY:
        raise ValueError(f"critic_warmup_updates needs an on-policy algorithm {ON_POLICY}, "
                         f"got algo {cfg['algo']!r}")
    if cfg["env_backend"] is not None:
        try:
            compiled.check_backend(cfg["env_backend"])
        except ValueError as e:
            raise ValueError(f"env_backend: {e} (or null)") from None
    if "backend" in (cfg["env"] or {}):
        raise ValueError("set the environments' backend with the top-level 'env_backend' key, "
                         "not env.backend")
    if cfg["mode"] not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {cfg['mode']!r}")
    if "action_mode" in (cfg["env"] or {}):
        raise ValueError("set the action mode with the top-level 'mode' key, not env.action_mode")
    for key in ("timesteps", "n_envs", "torch_threads"):
        if not isinstance(cfg[key], int) or cfg[key] < 1:
            raise ValueError(f"{key} must be an int >= 1, got {cfg[key]!r}")
    variants = cfg["env_variants"]
    if variants is not None:
        if not isinstance(variants, list) or not variants or not all(
                isinstance(v, dict) for v in variants):
            raise ValueError(f"env_variants must be null or a non-empty list of mappings, "
                             f"got {variants!r}")
        if any("action_mode" in v for v in variants):
            raise ValueError("set the action mode with the top-level 'mode' key, not in "
                             "env_variants")
        iface = sorted({k for v in variants for k in v if k in INTERFACE_KEYS})
        if iface:
            raise ValueError(f"env_variants may change the world, not the agent interface "
                             f"{iface} (set those in env:, the evaluator reads them there)")
    _check_seed(cfg["seed"], total_envs(cfg))


def total_envs(cfg: dict[str, Any]) -> int:
    """Environments of the training VecEnv: ``n_envs`` per variant."""
    return cfg["n_envs"] * len(cfg["env_variants"] or [None])


def _check_seed(seed: Any, n_envs: int) -> None:
    """Training envs are seeded seed + k (k < n_envs): keep them below the evaluation seeds."""
    if not isinstance(seed, int) or seed < 0 or seed + n_envs > EVAL_SEED_BASE:
        raise ValueError(f"seed must be an int with 0 <= seed and seed + n_envs <= "
                         f"{EVAL_SEED_BASE} (evaluation seeds start there), got {seed!r}")


def env_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of ``carformation_env.parallel_env`` for this config (with
    ``backend=`` when ``env_backend`` is set)."""
    kw = {**(cfg["env"] or {}), "action_mode": cfg["mode"]}
    if cfg.get("env_backend") is not None:
        kw["backend"] = cfg["env_backend"]
    return kw


def make_env(cfg: dict[str, Any], seed: int | None = None):
    """The (unnormalised) training VecEnv of ``cfg``."""
    from training.vec_env import make_vec_env

    return make_vec_env(cfg["n_envs"], env_kwargs(cfg), seed=seed, backend=cfg["backend"],
                        variants=cfg["env_variants"], stagger=bool(cfg["stagger_resets"]))


def zero_init_action_head(model: Any) -> None:
    """Zero the weights and bias of the policy's mean layer, so the deterministic action is 0.

    PPO, RecurrentPPO: ``policy.action_net`` (the std is the state-independent ``log_std``, set
    by ``policy_kwargs.log_std_init``); ARS: the linear layer of its ``action_net``. SAC:
    ``actor.mu``, and the state-dependent ``actor.log_std`` layer's weights too, its bias set to
    the actor's ``log_std_init``, so the initial std is exp(log_std_init) for every observation.
    """
    import torch

    pol = model.policy
    with torch.no_grad():
        if hasattr(pol, "action_net"):
            head = pol.action_net
            if isinstance(head, torch.nn.Sequential):  # ARS: Linear, then a squashing Tanh
                head = next(m for m in head if isinstance(m, torch.nn.Linear))
            head.weight.zero_()
            if head.bias is not None:  # ARS's linear policy has no bias
                head.bias.zero_()
        elif hasattr(pol, "actor"):
            actor = pol.actor
            mu = actor.mu[0] if isinstance(actor.mu, torch.nn.Sequential) else actor.mu
            mu.weight.zero_()
            mu.bias.zero_()
            if isinstance(actor.log_std, torch.nn.Linear):
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(float(actor.log_std_init))
        else:  # pragma: no cover - other algorithms
            raise TypeError(f"don't know the action head of {type(pol).__name__}")


def build_model(cfg: dict[str, Any], venv: Any, tensorboard_log: str | None = None) -> Any:
    """A fresh SB3 model for ``cfg`` on ``venv`` (zero-initialised head if ``zero_init``)."""
    kwargs = copy.deepcopy(cfg[cfg["algo"]] or {})
    policy = cfg["policy"] or ALGOS[cfg["algo"]][2]
    model = algo_class(cfg["algo"])(policy, venv, seed=cfg["seed"],
                                     tensorboard_log=tensorboard_log, verbose=cfg["verbose"],
                                     **kwargs)
    if cfg["zero_init"]:
        zero_init_action_head(model)
    return model


def actor_parameters(model: Any) -> list:
    """The actor's parameters of an on-policy SB3 model: the policy network of the MLP
    extractor (and its LSTM, for RecurrentPPO), the action head and the log-std."""
    import torch

    pol = model.policy
    mods = [pol.mlp_extractor.policy_net, pol.action_net]
    if getattr(pol, "lstm_actor", None) is not None:
        mods.append(pol.lstm_actor)
    params = [p for m in mods for p in m.parameters()]
    if isinstance(getattr(pol, "log_std", None), torch.nn.Parameter):
        params.append(pol.log_std)
    return params


def critic_warmup_callback(updates: int):
    """An SB3 callback that freezes :func:`actor_parameters` (``requires_grad = False``) for the
    first ``updates`` updates and unfreezes them before the next rollout."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rollouts = 0

        def _on_training_start(self) -> None:
            self._set(False)

        def _on_rollout_start(self) -> None:
            # called after each update but the last: updates done = rollouts started - 1
            if self.rollouts == updates:
                self._set(True)
            self.rollouts += 1

        def _on_step(self) -> bool:
            return True

        def _set(self, flag: bool) -> None:
            for p in actor_parameters(self.model):
                p.requires_grad_(flag)

    return CriticWarmup()


def _replay_path_for(checkpoint: str | Path) -> Path:
    p = Path(checkpoint)
    m = re.fullmatch(r"(.*)_(\d+)_steps", p.stem)
    if m:
        return p.with_name(f"{m.group(1)}_replay_buffer_{m.group(2)}_steps.pkl")
    return p.with_name("replay_buffer.pkl")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m training.train",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, help="YAML config (training/configs/*.yaml)")
    ap.add_argument("--algo", choices=sorted(ALGOS))
    ap.add_argument("--mode", choices=MODES, help="action mode")
    ap.add_argument("--timesteps", type=int, help="total agent-steps")
    ap.add_argument("--seed", type=int)
    ap.add_argument("--n-envs", type=int, dest="n_envs")
    ap.add_argument("--out", type=Path, help="output directory")
    ap.add_argument("--resume", type=Path, help="model .zip to continue from")
    ap.add_argument("--torch-threads", type=int, dest="torch_threads",
                    help="torch.set_num_threads (default 1: fastest on 2 cores)")
    ap.add_argument("--progress-bar", action=argparse.BooleanOptionalAction, default=None,
                    dest="progress_bar")
    return ap.parse_args(argv)


def resolve(args: argparse.Namespace) -> dict[str, Any]:
    cfg = load_config(args.config)
    for key in ("algo", "mode", "timesteps", "seed", "n_envs", "torch_threads", "progress_bar"):
        v = getattr(args, key)
        if v is not None:
            cfg[key] = v
    _check(cfg)
    return cfg


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    cfg = resolve(args)
    console.require_training_extra()
    import torch
    import yaml
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(cfg["torch_threads"])
    stem = args.config.stem if args.config else "default"
    out = args.out or Path("runs") / f"{stem}_{cfg['algo']}_{cfg['mode']}_s{cfg['seed']}"
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.txt").write_text(
        "python -m training.train " + shlex.join(str(a) for a in argv) + "\n")
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    print(f"training {cfg['algo']} ({cfg['mode']} mode, {cfg['timesteps']:,} agent-steps); "
          f"writing to {out}", flush=True)

    venv = make_env(cfg, seed=cfg["seed"])
    algo_cls = algo_class(cfg["algo"])
    tb = str(out / "tb")
    if args.resume is not None:
        stats = stats_path_for(args.resume)
        if cfg["vec_normalize"] is not None:
            if not stats.exists():
                raise FileNotFoundError(f"--resume: VecNormalize statistics {stats} not found")
            venv = VecNormalize.load(str(stats), venv)
            venv.training = True
        model = algo_cls.load(str(args.resume), env=venv, tensorboard_log=tb,
                              verbose=cfg["verbose"])
        # fresh episodes, not a replay of the first run's: env k is seeded seed + steps + k
        _check_seed(cfg["seed"] + model.num_timesteps, total_envs(cfg))
        model.set_random_seed(cfg["seed"] + model.num_timesteps)
        replay = _replay_path_for(args.resume)
        if cfg["algo"] == "sac" and replay.exists():
            model.load_replay_buffer(str(replay))
        reset = False
    else:
        if cfg["vec_normalize"] is not None:
            venv = VecNormalize(venv, gamma=float((cfg[cfg["algo"]] or {}).get("gamma", 0.99)),
                                **cfg["vec_normalize"])
        model = build_model(cfg, venv, tensorboard_log=tb)
        reset = True
    remaining = cfg["timesteps"] - (0 if reset else model.num_timesteps)
    callbacks = [console.episode_return_printer()]
    if cfg["checkpoint_freq"]:
        callbacks.append(CheckpointCallback(
            save_freq=max(1, cfg["checkpoint_freq"] // venv.num_envs),
            save_path=str(out / "checkpoints"), name_prefix="model",
            save_vecnormalize=cfg["vec_normalize"] is not None,
            save_replay_buffer=cfg["algo"] == "sac"))
    if cfg["critic_warmup_updates"] and reset:
        callbacks.append(critic_warmup_callback(cfg["critic_warmup_updates"]))
    start_steps = model.num_timesteps
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=callbacks,
                    reset_num_timesteps=reset, progress_bar=bool(cfg["progress_bar"]),
                    tb_log_name=cfg["algo"].upper())
    wall = time.perf_counter() - t0
    model.save(str(out / "model.zip"))
    if isinstance(venv, VecNormalize):
        venv.save(str(out / "vecnormalize.pkl"))
    agents = venv.unwrapped.agents_per_env if hasattr(venv.unwrapped, "agents_per_env") else 1
    done = model.num_timesteps - start_steps
    summary = {
        "algo": cfg["algo"], "mode": cfg["mode"], "seed": cfg["seed"],
        "num_timesteps": int(model.num_timesteps), "trained_timesteps": int(done),
        "wall_time_s": wall, "agent_steps_per_s": done / wall if wall > 0 else None,
        "env_steps_per_s": done / agents / wall if wall > 0 else None,
        "agents_per_env": agents, "n_envs": cfg["n_envs"], "torch_threads": cfg["torch_threads"],
        "resumed_from": None if args.resume is None else str(args.resume),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    print(console.describe_outputs(out, vec_normalize=isinstance(venv, VecNormalize),
                                   checkpoints=bool(cfg["checkpoint_freq"])))
    venv.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
