"""The per-agent reward, term by term (weights: ``envs.config.RewardWeights``).

Every robot i gets, each step (the leader too, for ``leader_is_agent=True``)::

    formation            - w_formation * min(e_i, formation_cap)      e_i: distance to the slot [m]
    collision            - w_collision * c_i                          c_i: any collision this step
    overlap              - w_overlap * o_i                            o_i: body overlap this step
    effort               - w_effort * |a_i|^2                         a_i: the normalised action
    residual_saturation  - w_residual_saturation * s_i                s_i: eq (13) scaled the
                                                                      command, its base would not
                                                                      have

and the reward is their sum. The terms are reported one by one in ``info`` (``reward_formation``
...), so a user can re-weight returns offline. Why these forms: ``docs/training.md``, *The
reward*.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from carformation_env.envs.config import RewardWeights

__all__ = ["REWARD_TERMS", "RewardTerms", "reward_terms", "residual_saturated"]

REWARD_TERMS: tuple[str, ...] = ("formation", "collision", "overlap", "effort",
                                 "residual_saturation")
"""The reward's terms, in :class:`RewardTerms` order; ``info["reward_" + name]``."""


class RewardTerms(NamedTuple):
    """Each term of every robot's reward ``(..., N)`` (already weighted and signed)."""

    formation: np.ndarray
    collision: np.ndarray
    overlap: np.ndarray
    effort: np.ndarray
    residual_saturation: np.ndarray

    @property
    def total(self) -> np.ndarray:
        """The reward: the sum of the terms, in :data:`REWARD_TERMS` order."""
        return self.formation + self.collision + self.overlap + self.effort \
            + self.residual_saturation


def residual_saturated(chain_saturated: np.ndarray, base_used: np.ndarray,
                       limits: np.ndarray) -> np.ndarray:
    """``(..., N)`` bool: eq (13) scaled the command (``chain_saturated``) but would not have
    scaled the residual's base ``base_used (..., N, 2)`` alone (rho > 1 iff an input exceeds its
    limit)."""
    over = np.abs(base_used) > limits
    return chain_saturated & ~(over[..., 0] | over[..., 1])


def reward_terms(w: RewardWeights, formation_error: np.ndarray, collision: np.ndarray,
                 overlap: np.ndarray, rows, clipped_a: np.ndarray,
                 residual_sat: np.ndarray) -> RewardTerms:
    """The weighted terms ``(..., N)`` of one step; effort only for the agents' ``rows``.

    Args:
        formation_error, collision, overlap, residual_sat: ``(..., N)`` per robot
            (``StepInfo`` fields and :func:`residual_saturated`).
        rows: the agents' robot rows (an index or slice into N).
        clipped_a: ``(..., A, 2)`` the agents' actions, clipped to [-1, 1].
    """
    effort = np.zeros(formation_error.shape)
    effort[..., rows] = np.sum(clipped_a * clipped_a, axis=-1)
    return RewardTerms(
        formation=-w.formation * np.minimum(formation_error, w.formation_cap),
        collision=-w.collision * collision,
        overlap=-w.overlap * overlap,
        effort=-w.effort * effort,
        residual_saturation=-w.residual_saturation * residual_sat,
    )
