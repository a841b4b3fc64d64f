"""Argument checks of the environments whose errors name the cause (seed, actions, agent names,
the config at construction). Each is one call from the adapters.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["LAG_DT_RATIO", "UnknownAgentError", "validate_seed", "validate_seeds",
           "check_action_dtypes",
           "unknown_agent", "check_config"]

LAG_DT_RATIO = 5.0
"""``dt`` above this many actuator-lag time constants warns: the lag (eq 15) then settles within
one step (to e^-5 < 1 %), so it has no effect the step can show."""


class UnknownAgentError(KeyError, ValueError):
    """An agent name the environment does not have (a ``KeyError``, as a dict lookup would
    raise, and a ``ValueError``); its message lists the possible agents."""

    def __str__(self) -> str:  # KeyError would print the message quoted
        return str(self.args[0]) if self.args else ""


def validate_seed(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as a Python int >= 0 (numpy integers accepted), or None.

    Raises ``TypeError`` for anything that is not an integer (floats, strings, booleans: True is
    an int to Python, but a seed of True is a mistake) and ``ValueError`` for negative ones."""
    if seed is None:
        return None
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer):
        raise TypeError(f"{name} must be None or an integer >= 0, got {seed!r} "
                        f"({type(seed).__name__})")
    if seed < 0:
        raise ValueError(f"{name} must be None or an integer >= 0, got {seed!r}")
    return int(seed)


def validate_seeds(seed: Any, name: str = "seed") -> int | list[int | None] | None:
    """A vector env's ``seed``: None, one integer (:func:`validate_seed`) or a sequence of
    them (each None or an integer >= 0)."""
    if isinstance(seed, list | tuple | np.ndarray):
        return [validate_seed(s, f"{name}[{k}]") for k, s in enumerate(seed)]
    return validate_seed(seed, name)


def check_action_dtypes(names: Sequence[str], values: Sequence[Any]) -> None:
    """``TypeError`` naming the agents whose action is complex or boolean (numpy would drop an
    imaginary part with only a warning, and read booleans as 0 and 1)."""
    bad = {}
    for name, v in zip(names, values, strict=True):
        dtype = v.dtype if isinstance(v, np.ndarray) else np.asarray(v).dtype
        if dtype.kind in "bc":
            bad[name] = dtype.name
    if bad:
        raise TypeError(f"actions must be real numbers (float arrays of shape (2,)); "
                        f"complex or boolean for {bad}")


def unknown_agent(agent: Any, possible: Sequence[str]) -> UnknownAgentError:
    """The error for an agent name that is not one of ``possible``."""
    return UnknownAgentError(f"unknown agent {agent!r}; possible agents: {list(possible)}")


def check_config(cfg: Any) -> None:
    """Checks of an ``EnvConfig`` made once at construction, so a mistake surfaces there and not
    at the first ``reset()``: every formation builder runs (and its table is validated), no
    fixed obstacle overlaps a robot's body at its start (the initial formation's slots, before
    any random perturbation), and a ``dt`` far above the actuator lag's time constant warns."""
    sc = cfg.scenario
    _build_formations(sc)
    _check_obstacle_starts(sc)
    act = sc.actuator
    tau = act.lag_time_constant
    if act.lag_mode != "none" and tau > 0 and sc.dt > LAG_DT_RATIO * tau:
        warnings.warn(f"dt = {sc.dt} s is more than {LAG_DT_RATIO:g} times the actuator lag's "
                      f"time constant (lag_time_constant = {tau} s): the lag settles within "
                      f"one step and has no visible effect; use a smaller dt",
                      UserWarning, stacklevel=3)


def _build_formations(sc: Any) -> None:
    from carformation_env.control.formations import formation_table
    from carformation_env.presets import get_preset

    params = get_preset(sc.preset).formation
    for name in sc.formations:
        try:
            formation_table(name, sc.n_robots, params)
        except Exception as exc:
            if hasattr(exc, "add_note"):  # Python >= 3.11
                exc.add_note(f"(building formation {name!r} for n_robots={sc.n_robots})")
            raise


def start_positions(sc: Any) -> tuple[np.ndarray, float]:
    """The robots' centres ``(N, 2)`` and common heading at t = 0 without perturbation (as
    ``world.reset`` places them: the initial formation's slots behind the leader's path)."""
    from carformation_env.control.formations import formation_table, rigid_offsets
    from carformation_env.control.paths import path_eval
    from carformation_env.presets import get_preset

    lp, lv, _ = path_eval(sc.leader_path, 0.0)
    th0 = math.atan2(lv[1], lv[0])
    table = formation_table(sc.initial_formation, sc.n_robots, get_preset(sc.preset).formation)
    return lp + rigid_offsets(table, th0), th0


def _check_obstacle_starts(sc: Any) -> None:
    if not sc.obstacles:
        return
    from carformation_env import obstacles
    from carformation_env.control.paths import path_eval

    pos, th0 = start_positions(sc)
    kind, shape, angle = obstacles.geometry_rows(sc.obstacles)
    for k, ob in enumerate(sc.obstacles):
        centre = np.asarray(ob.position if ob.path is None else path_eval(ob.path, 0.0)[0])
        hit = np.flatnonzero(obstacles.overlaps_box(kind[k], shape[k], angle[k], centre, pos,
                                                    th0, 0.5 * sc.vehicle.length,
                                                    0.5 * sc.vehicle.width))
        if hit.size:
            i = int(hit[0])
            what = (f"radius {ob.radius} m" if ob.shape == "circle"
                    else f"{ob.shape} {list(ob.size)} m at {ob.angle} rad")
            raise ValueError(
                f"obstacles[{k}] (centre {tuple(np.round(centre, 3).tolist())}, {what}) "
                f"overlaps robot_{i}'s body at its start "
                f"{tuple(np.round(pos[i], 3).tolist())}"
                + (f" (and robots {hit[1:].tolist()})" if hit.size > 1 else "")
                + "; move the obstacle or the leader path's start")
