"""What the trainer tells its user on the console: a missing ``training`` extra, where the run
is written, and the episode return while it trains (at the default ``verbose: 0``, where SB3
itself prints nothing)."""

from __future__ import annotations

import importlib
import time
from pathlib import Path
from typing import Any

__all__ = ["TRAINING_EXTRA_HINT", "require_training_extra", "describe_outputs",
           "episode_return_printer"]

TRAINING_EXTRA_HINT = ('training needs the "training" extra: pip install torch==2.13.0 && '
                       'pip install -e ".[training]" (torch first and pinned: the CPU build)')


def require_training_extra() -> None:
    """``SystemExit`` naming the extra to install if torch or stable-baselines3 is missing."""
    for name in ("torch", "stable_baselines3"):
        try:
            importlib.import_module(name)
        except ImportError:
            raise SystemExit(f"{name} is not installed; {TRAINING_EXTRA_HINT}") from None


def describe_outputs(out: Path, *, vec_normalize: bool, checkpoints: bool) -> str:
    """The lines printed at the end of a run: where the model and the logs are."""
    lines = [f"model: {out / 'model.zip'}"]
    if vec_normalize:
        lines.append(f"VecNormalize statistics: {out / 'vecnormalize.pkl'}")
    lines.append(f"TensorBoard logs: {out / 'tb'}  (tensorboard --logdir {out / 'tb'})")
    if checkpoints:
        lines.append(f"checkpoints: {out / 'checkpoints'}")
    lines.append(f"config, command and summary: {out / 'config.yaml'}, {out / 'command.txt'}, "
                 f"{out / 'summary.json'}")
    return "\n".join(lines)


def episode_return_printer(interval_s: float = 10.0) -> Any:
    """An SB3 callback printing, after a rollout, the mean return and length of the last
    episodes (per agent; SB3's ``ep_info_buffer``, up to 100) when episodes have ended since
    the last line, at most once per ``interval_s`` seconds (the first at once)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeReturnPrinter(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self._last_t = -float("inf")
            self._last_key: tuple | None = None

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            buf = list(self.model.ep_info_buffer or [])
            now = time.monotonic()
            if not buf or now - self._last_t < interval_s:
                return
            key = (len(buf), buf[-1].get("t"), buf[-1]["r"])  # changes when an episode ends
            if key == self._last_key:
                return
            self._last_t, self._last_key = now, key
            r = sum(e["r"] for e in buf) / len(buf)
            n = sum(e["l"] for e in buf) / len(buf)
            print(f"[{self.num_timesteps:,} agent-steps] episode return {r:.4g} (mean of the "
                  f"last {len(buf)} episodes, per agent), length {n:.0f} steps", flush=True)

    return EpisodeReturnPrinter()
