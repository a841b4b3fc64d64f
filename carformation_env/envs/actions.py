"""The action modes as one table: how an agent's action becomes a command, and back.

::

    mode = get_action_mode(cfg.action_mode)     # an ActionMode row of ACTIONS
    scales = ActionScales.from_config(cfg)
    command_rows = mode.command(a, base_used_rows, robot_rows, scales)   # a clipped to [-1, 1]
    a = mode.action(command_rows, base_used_rows, robot_rows, scales)    # the inverse

Each row of :data:`ACTIONS` gives, for one mode: the command ``(..., A, 2)`` [tau1 N, tau2
rad/s] before the actuators from the agents' clipped actions; its inverse, any command (the
scripted one, for a scripted policy) expressed as this mode's action (not clipped; the caller
clips it into the action space); whether the observation carries the base command (the
``base_command`` entry); whether the action is a residual on that base (then eq (13)'s
saturation counts against the agent only where the residual caused it,
``rewards.residual_saturated``); and an integer code for compiled code. :data:`ACTION_MODES`
is the one list of mode names (``EnvConfig.action_mode``, the trainer's and the evaluator's
``--mode``, the policies, ``baselines.scripted``).

The modes (the env's manual, ``envs/parallel.py``, *Action modes*):

* ``"torque"``: ``tau = a * limits``; inverse ``command / limits``.
* ``"residual"``: ``tau = base_used + a * residual_scale`` (``base_used``:
  :func:`residual_base`); inverse ``(command - base_used) / residual_scale`` (exactly 0 for
  the scripted command on the "raw" base).
* ``"acceleration"``: ``a * acceleration_scale`` is the V of eq (8)/(11), turned into torques by
  the feedback linearization of eq (10) (``tracking.linearizing_command``, with the vehicle the
  controller assumes); inverse: the V whose linearization is the command, from the
  linearization itself (eq (10) is affine in V: ``command = c0 + J V``, solved for V), divided
  by ``acceleration_scale``.

To add a mode: one :class:`ActionMode` entry in :data:`ACTIONS` (its two functions) and its
tests (the round trip in ``tests/envs/test_actions.py`` runs over every entry).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from carformation_env import actuators
from carformation_env.control import tracking
from carformation_env.params import VehicleParams
from carformation_env.presets import get_preset

if TYPE_CHECKING:
    from carformation_env.envs.config import EnvConfig

__all__ = ["ActionScales", "ActionMode", "ACTIONS", "ACTION_MODES", "RESIDUAL_BASES",
           "get_action_mode", "residual_base", "actions_to_command"]

RESIDUAL_BASES: tuple[str, ...] = ("raw", "saturated", "lagcomp")
"""The allowed values of ``EnvConfig.residual_base`` (see :func:`residual_base`)."""


class ActionScales(NamedTuple):
    """What turns a normalised action into a command (one environment's constants)."""

    limits: np.ndarray
    """``(2,)`` (tau1max N, tau2max rad/s), the actuator limits of eq (13)."""
    residual_scale: np.ndarray
    """``(2,)`` (N, rad/s), the residual's scale (``EnvConfig.residual_scale``)."""
    acceleration_scale: float
    """[m/s^2], the commanded acceleration at a = 1 (``EnvConfig.acceleration_scale``)."""
    vehicle: VehicleParams
    """The vehicle the controller assumes (``scenario.assumed_vehicle``), for eq (10)."""
    u_min: float
    """[m/s], eq (10)'s speed regularisation (erratum 12; the preset's ``controller.u_min``)."""

    @classmethod
    def from_config(cls, cfg: EnvConfig) -> ActionScales:
        """The scales of an ``EnvConfig`` (its scenario's limits, vehicle and preset)."""
        sc = cfg.scenario
        return cls(np.asarray(sc.actuator.limits, dtype=np.float64),
                   np.asarray(cfg.residual_scale, dtype=np.float64),
                   float(cfg.acceleration_scale), sc.assumed_vehicle,
                   get_preset(sc.preset).controller.u_min)


class ActionMode(NamedTuple):
    """One action mode: a row of :data:`ACTIONS`. The two functions take the agents' rows,
    ``(..., A, 2)`` actions or commands, ``base_used (..., A, 2)`` and ``robots (..., A, 5)``."""

    name: str
    """The mode's name (``EnvConfig.action_mode``)."""
    code: int
    """Integer code of the mode, for compiled code (its index in :data:`ACTION_MODES`)."""
    command: Callable[[np.ndarray, np.ndarray, np.ndarray, ActionScales], np.ndarray]
    """``command(a, base_used, robots, scales)``: the command before the actuators from the
    clipped action."""
    action: Callable[[np.ndarray, np.ndarray, np.ndarray, ActionScales], np.ndarray]
    """``action(command, base_used, robots, scales)``: the inverse, ``command`` as this mode's
    action (not clipped)."""
    base_observed: bool
    """The observation has the ``base_command`` entry (``base_used`` divided by the limits)."""
    residual: bool
    """The action is a residual on ``base_used``: eq (13)'s saturation is the agent's doing only
    where the base alone would not have saturated (``rewards.residual_saturated``)."""


def _torque_command(a, base_used, robots, s: ActionScales):
    return a * s.limits


def _torque_action(command, base_used, robots, s: ActionScales):
    return command / s.limits


def _residual_command(a, base_used, robots, s: ActionScales):
    return base_used + a * s.residual_scale


def _residual_action(command, base_used, robots, s: ActionScales):
    return (command - base_used) / s.residual_scale


def _acceleration_command(a, base_used, robots, s: ActionScales):
    return tracking.linearizing_command(robots, a * s.acceleration_scale, s.vehicle, s.u_min)


def _acceleration_action(command, base_used, robots, s: ActionScales):
    # Eq (10) is affine in V: command = c0 + J V, J's columns from unit accelerations.
    def lin(V):
        return tracking.linearizing_command(robots, V, s.vehicle, s.u_min)

    shape = np.broadcast_shapes(np.shape(command), robots.shape[:-1] + (2,))
    c0 = lin(np.zeros(shape))
    J = np.stack((lin(np.broadcast_to([1.0, 0.0], shape)) - c0,
                  lin(np.broadcast_to([0.0, 1.0], shape)) - c0), axis=-1)
    V = np.linalg.solve(J, (np.asarray(command, dtype=np.float64) - c0)[..., None])[..., 0]
    return V / s.acceleration_scale


ACTIONS: dict[str, ActionMode] = {m.name: m for m in (
    ActionMode("torque", 0, _torque_command, _torque_action, base_observed=False,
               residual=False),
    ActionMode("residual", 1, _residual_command, _residual_action, base_observed=True,
               residual=True),
    ActionMode("acceleration", 2, _acceleration_command, _acceleration_action,
               base_observed=False, residual=False),
)}
"""The action modes by name."""
ACTION_MODES: tuple[str, ...] = tuple(ACTIONS)
"""The allowed values of ``EnvConfig.action_mode`` (and of the scripts' ``--mode``)."""


def get_action_mode(name: str) -> ActionMode:
    """The :data:`ACTIONS` row of ``name``; ``ValueError`` listing the allowed names otherwise."""
    try:
        return ACTIONS[name]
    except (KeyError, TypeError):
        raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {name!r}") from None


def residual_base(base, applied, cfg: EnvConfig, limits) -> tuple[np.ndarray, np.ndarray | None]:
    """The command ``(..., N, 2)`` the residual is added to (``cfg.residual_base``), from the
    scripted ``base`` and the input ``applied`` over the last step (both ``(..., N, 2)``).

    Returns ``(base_used, saturated)``: ``saturated`` ``(..., N)`` flags where eq (13) scaled the
    scripted command ("saturated" and "lagcomp" bases), else None.

    * "raw": the scripted command itself.
    * "saturated": ``sat(tau_s)``, eq (13).
    * "lagcomp": ``sat(tau_s) + clip(k (sat(tau_s) - tau_applied), -limits, limits)``, the lead
      compensation of the actuator lag with k = ``cfg.lagcomp_gain`` (``EnvConfig``).
    """
    kind = cfg.residual_base
    if kind == "raw":
        return base, None
    lim = np.asarray(limits, dtype=np.float64)
    sat, saturated = actuators.saturate(base, lim)
    if kind == "saturated":
        return sat, saturated
    comp = np.minimum(np.maximum(cfg.lagcomp_gain * (sat - applied), -lim), lim)
    return sat + comp, saturated


def actions_to_command(base, base_used, robots, rows, clipped_a, cfg: EnvConfig, limits,
                       residual_scale, vehicle, u_min: float) -> np.ndarray:
    """The command ``(..., N, 2)`` before the actuators from the agents' clipped actions
    ``(..., A, 2)`` (rows ``rows`` of the robots) by ``cfg.action_mode``'s row of
    :data:`ACTIONS`; every other robot (the leader, unless it is an agent) keeps the scripted
    command ``base``. ``robots`` (and ``vehicle``) may be None in the modes that do not read
    them (torque, residual)."""
    scales = ActionScales(limits, residual_scale, cfg.acceleration_scale, vehicle, u_min)
    command = base.copy()
    command[..., rows, :] = ACTIONS[cfg.action_mode].command(
        clipped_a, base_used[..., rows, :], None if robots is None else robots[..., rows, :],
        scales)
    return command
