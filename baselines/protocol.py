"""What the trainer writes and the evaluator reads: the seed splits, the agent-interface keys,
the files beside a saved model, the algorithms by name.

A leaf module (the standard library only), imported by ``training.train``,
``baselines.evaluate``, ``baselines.policies`` and the scripts built on them, so that none of
them imports another for a constant.

* Seeds: training seeds stay below :data:`EVAL_SEED_BASE`; evaluation (test) seed s resets the
  env with ``EVAL_SEED_BASE + s``, validation seed s with ``VALIDATION_SEED_BASE + s``
  (:data:`SPLITS`).
* :data:`INTERFACE_KEYS`: the env fields a trained policy is evaluated with as it was trained.
* :func:`stats_path_for`: the VecNormalize statistics saved beside a model or checkpoint.
* :data:`ALGOS` and :func:`algo_class`: the SB3 algorithms the trainer trains and a saved
  model is loaded with.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

__all__ = ["EVAL_SEED_BASE", "VALIDATION_SEED_BASE", "SPLITS", "INTERFACE_KEYS",
           "stats_path_for", "ALGOS", "algo_class"]

EVAL_SEED_BASE = 1_000_000_000
"""Evaluation (test) seed s resets the env with EVAL_SEED_BASE + s; training seeds stay below
it."""
VALIDATION_SEED_BASE = 2_000_000_000
"""Validation seed s resets the env with VALIDATION_SEED_BASE + s: the seeds on which
checkpoints are chosen (``baselines.learning_curve``), apart from training and test seeds."""
SPLITS = {"test": EVAL_SEED_BASE, "validation": VALIDATION_SEED_BASE}
"""Seed bases of the evaluation splits."""

INTERFACE_KEYS = ("residual_scale", "residual_base", "lagcomp_gain", "acceleration_scale",
                  "leader_is_agent", "n_obstacles_observed", "n_robots_observed",
                  "obstacle_sensing_range", "robot_sensing_range", "observe_plant",
                  "history_length")
"""Env fields that define what an agent sees and does (not the world): a trained policy is
evaluated with the values it was trained with."""

ALGOS: dict[str, tuple[str, str, str]] = {
    "ppo": ("stable_baselines3", "PPO", "MlpPolicy"),
    "sac": ("stable_baselines3", "SAC", "MlpPolicy"),
    "td3": ("stable_baselines3", "TD3", "MlpPolicy"),
    "ars": ("sb3_contrib", "ARS", "LinearPolicy"),
    "recurrentppo": ("sb3_contrib", "RecurrentPPO", "MlpLstmPolicy"),
    "tqc": ("sb3_contrib", "TQC", "MlpPolicy"),
}
"""The algorithms the trainer takes by name: (module, class, default policy). ``sb3_contrib``
(ARS, RecurrentPPO, TQC) is part of the ``training`` extra. The config's section of the same
name holds the constructor's keyword arguments."""


def algo_class(name: str):
    """The SB3 class of algorithm ``name`` (a key of :data:`ALGOS`), imported on demand."""
    if name not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {name!r}")
    module, cls, _ = ALGOS[name]
    return getattr(importlib.import_module(module), cls)


def stats_path_for(checkpoint: str | Path) -> Path:
    """The VecNormalize statistics saved with a model: ``X_vecnormalize_N_steps.pkl`` beside a
    checkpoint ``X_N_steps.zip``, else ``vecnormalize.pkl`` in the model's directory."""
    p = Path(checkpoint)
    m = re.fullmatch(r"(.*)_(\d+)_steps", p.stem)
    if m:
        return p.with_name(f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl")
    return p.with_name("vecnormalize.pkl")
