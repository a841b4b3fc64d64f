"""The ParallelEnv in TorchRL (and so BenchMARL) through TorchRL's ``PettingZooWrapper``.

``torchrl.envs.libs.pettingzoo.PettingZooWrapper``; needs the ``torchrl`` extra
(``pip install torch==2.13.0 && pip install -e ".[torchrl]"``). Usage::

    python -m training.torchrl_recipe [--steps 50] [--n-robots 7] [--mode residual] \\
        [--env KEY=VALUE ...] [--seed 0]

runs a rollout of ``--steps`` steps with zero actions (in residual mode: the paper's
controller) and prints the rollout's TensorDict and the mean reward per agent-step.

In code::

    from training.torchrl_recipe import make_torchrl_env
    env = make_torchrl_env({"n_robots": 7, "action_mode": "residual"}, seed=0)
    td = env.rollout(100)            # td["robot", "observation"]: (100, 6, D)
    # td["next", "robot", "reward"]: (100, 6, 1); td["next", "state"]: (100, S)

TorchRL groups the agents by name: ``robot_1 ... robot_{N-1}`` become one group ``"robot"``
whose tensors are stacked over the followers (dim -2 for observations and actions), which is
what a shared-parameter policy (``MultiAgentMLP(share_params=True)``) or a BenchMARL task
consumes. ``return_state=True`` adds the env's global ``state()`` as ``td["state"]`` for
centralised critics (MAPPO, QMIX-style).

One adapter is needed, :class:`NumericInfos`: TorchRL builds its info spec from the infos of the
first ``reset`` and writes every step's info entries as tensors, so the entries must be numbers
and be the same at reset and at every step. The env's infos are richer (strings such as
``formation_mode``, arrays, and at reset only two entries), so :class:`NumericInfos` keeps a fixed
set of numeric entries (``info_keys``, default :data:`INFO_KEYS`) and gives them their neutral
value (0 / False) at reset, where the env reports none. ``info_keys=()`` drops the infos. In the
TensorDict every kept entry is a float32 (TorchRL's default info spec; bools arrive as 0/1).

With ``terminate_on_collision=True`` agents leave mid-episode, so the wrapper is made with
``use_mask=True`` (a ``"mask"`` entry per agent marks the live ones); TorchRL's default
``done_on_any`` ends (and resets) the whole env when any agent is done.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from pettingzoo.utils.wrappers import BaseParallelWrapper

import carformation_env
from carformation_env.envs.actions import ACTION_MODES

__all__ = ["INFO_KEYS", "BOOL_INFO_KEYS", "FLOAT_INFO_KEYS", "NumericInfos", "make_torchrl_env",
           "main"]

INFO_KEYS: tuple[str, ...] = (
    "formation_error", "nearest_robot_distance", "nearest_obstacle_clearance", "collision",
    "saturated",
)
"""The env's info entries kept by default (floats [m] and bools; see the env's manual)."""

BOOL_INFO_KEYS = frozenset({"collision", "body_overlap", "too_close", "obstacle_collision",
                            "saturated", "lagged", "steering_limited", "action_clipped"})
FLOAT_INFO_KEYS = frozenset({"formation_error", "nearest_robot_distance",
                             "nearest_obstacle_clearance", "time", "obs_clipped"})
"""The env's scalar info entries; the others (``formation_mode``, the command arrays) are not
kept."""


class NumericInfos(BaseParallelWrapper):
    """The env with infos restricted to the scalar entries ``info_keys``, present at reset too.

    At reset an entry the env reports (``obs_clipped``, ``time`` = 0) keeps its value and the
    others get their neutral value, 0.0 or False (nothing has been measured yet). Bools stay
    bools, the rest become floats, so every step's info has the same keys and dtypes, which
    TorchRL's info spec needs.
    """

    def __init__(self, env: Any, info_keys: Sequence[str] = INFO_KEYS):
        super().__init__(env)
        unknown = sorted(set(info_keys) - BOOL_INFO_KEYS - FLOAT_INFO_KEYS)
        if unknown:
            raise ValueError(f"info_keys {unknown} are not scalar info entries of the env; "
                             f"allowed: {sorted(BOOL_INFO_KEYS | FLOAT_INFO_KEYS)}")
        self.info_keys = tuple(info_keys)

    def _row(self, info: Mapping[str, Any]) -> dict[str, Any]:
        row: dict[str, Any] = {}
        for k in self.info_keys:
            if k in BOOL_INFO_KEYS:
                row[k] = bool(info.get(k, False))
            else:
                row[k] = float(info.get(k, 0.0))
        return row

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, {a: self._row(info) for a, info in infos.items()}

    def step(self, actions):
        obs, rew, term, trunc, infos = self.env.step(actions)
        return obs, rew, term, trunc, {a: self._row(info) for a, info in infos.items()}


def make_torchrl_env(env_kwargs: Mapping[str, Any] | None = None, *, seed: int | None = None,
                     info_keys: Sequence[str] = INFO_KEYS, return_state: bool = True,
                     device: str = "cpu", **wrapper_kwargs: Any):
    """TorchRL's ``PettingZooWrapper`` around ``carformation_env.parallel_env(**env_kwargs)``
    (through :class:`NumericInfos`). ``wrapper_kwargs`` go to ``PettingZooWrapper``
    (``group_map``, ``done_on_any``, ...); ``use_mask`` defaults to ``terminate_on_collision``."""
    try:
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    except ImportError as e:  # pragma: no cover - depends on the install
        raise ImportError(
            'the TorchRL recipe needs torchrl: pip install torch==2.13.0 && '
            'pip install -e ".[torchrl]"'
        ) from e
    base = carformation_env.parallel_env(**dict(env_kwargs or {}))
    wrapper_kwargs.setdefault("use_mask", bool(base.config.terminate_on_collision))
    return PettingZooWrapper(NumericInfos(base, info_keys), return_state=return_state,
                             seed=seed, device=device, **wrapper_kwargs)


def main(argv: list[str] | None = None) -> int:
    import torch
    import yaml

    ap = argparse.ArgumentParser(prog="python -m training.torchrl_recipe",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--n-robots", type=int, default=None, dest="n_robots")
    ap.add_argument("--mode", default="residual", choices=ACTION_MODES)
    ap.add_argument("--env", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    kw: dict[str, Any] = {"action_mode": args.mode}
    if args.n_robots is not None:
        kw["n_robots"] = args.n_robots
    for item in args.env:
        key, _, value = item.partition("=")
        kw[key] = yaml.safe_load(value)
    env = make_torchrl_env(kw, seed=args.seed)

    def zero_policy(td):
        spec = env.full_action_spec["robot", "action"]
        td["robot", "action"] = torch.zeros(spec.shape, dtype=spec.dtype)
        return td

    td = env.rollout(args.steps, policy=zero_policy, break_when_any_done=False)
    print(td)
    reward = td["next", "robot", "reward"]
    print(f"group map {env.group_map}; reward {tuple(reward.shape)}, "
          f"mean per agent-step {reward.mean().item():.4g}, finite {bool(reward.isfinite().all())}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
