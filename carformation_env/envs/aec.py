"""The AEC (agent-by-agent) form of the environment, by PettingZoo's own conversion.

``carformation_env.env(**config)`` is ``parallel_to_aec(parallel_env(**config))``: the same
dynamics, spaces, rewards and manual as :mod:`carformation_env.envs.parallel`; agents act in turn
and the world steps once all live agents have acted.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from carformation_env.envs.parallel import CarFormationParallelEnv

__all__ = ["env"]


def env(render_mode: str | None = None, config: Any = None, **kwargs: Any):
    """The AEC environment (wrapped in PettingZoo's OrderEnforcingWrapper)."""
    return parallel_to_aec(
        CarFormationParallelEnv(render_mode=render_mode, config=config, **kwargs)
    )
