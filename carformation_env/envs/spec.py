"""One environment's constants, built once from its ``EnvConfig``.

:class:`EnvSpec` is what the PettingZoo ParallelEnv, ``BatchedCore`` and the vector envs built
on it share: the agents (names and robot rows), the observation layout with its named slices,
the actuator limits, the residual scale, the controller's ``u_min``, the body radius, the
formation mode names, the observation, action and state spaces, and the backend's prepared
tables (the numpy core's ``world.prepare`` constants, and for ``backend="compiled"`` the
kernel's ``compiled.prepare`` tables). It is frozen; its arrays are read-only.

::

    spec = make_spec(n_robots=5, action_mode="torque", backend="numpy")
    spec.observation_layout["slot_position"]   # slice(...)
    spec.agent_rows                             # robot rows of spec.agent_names
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from gymnasium import spaces

from carformation_env import compiled, world
from carformation_env.envs import checks
from carformation_env.envs.actions import ACTIONS
from carformation_env.envs.config import EnvConfig
from carformation_env.envs.observations import ObservationLayout, make_layout
from carformation_env.presets import get_preset

__all__ = ["EnvSpec", "build_spec", "make_config", "make_spec", "lag_pole", "STATE_BOUND",
           "OBSTACLE_STATE"]

STATE_BOUND = 100.0
"""Bound of every entry of the global state vector (``ParallelEnv.state()``)."""
OBSTACLE_STATE = 8
"""Columns per obstacle in the global state vector (``ParallelEnv.state()``)."""


def lag_pole(sc) -> float:
    """a = exp(-dt / tau_f) of the scenario's actuator lag (0 without lag): the ``plant``
    observation entry."""
    act = sc.actuator
    if act.lag_mode == "none" or act.lag_time_constant == 0.0:
        return 0.0
    return math.exp(-sc.dt / act.lag_time_constant)


def _read_only(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class EnvSpec:
    """The constants of one environment config (:func:`build_spec`); see the module docstring."""

    config: EnvConfig
    backend: str
    """``"compiled"`` or ``"numpy"`` (``compiled.BACKENDS``)."""
    agent_names: tuple[str, ...]
    """``robot_1`` ... (``robot_0`` too with ``leader_is_agent``), the agents' order."""
    agent_rows: np.ndarray
    """``(A,)`` int64 robot row of each agent (contiguous: ``first .. N-1``)."""
    layout: ObservationLayout
    mode_names: tuple[str, ...]
    limits: np.ndarray
    """``(2,)`` (tau1max [N], tau2max [rad/s]) of eq (13)."""
    residual_scale: np.ndarray
    """``(2,)`` the residual per unit action [N, rad/s] (residual mode)."""
    u_min: float
    """[m/s] the controller's speed regularisation (erratum 12), for the acceleration mode."""
    body_radius: float
    """[m] half the body diagonal (the robots observation's size entry)."""
    plant: float
    """The lag's pole exp(-dt/tau_f) (the ``plant`` observation entry; 0 without lag)."""
    n_obstacles: int
    """Obstacles of the world (fixed and random)."""
    observation_space: spaces.Box
    action_space: spaces.Box
    state_space: spaces.Box
    constants: Any
    """``world.prepare(scenario)``: the numpy core's constant tables."""
    prep: compiled.CompiledScenario | None
    """``compiled.prepare(scenario)`` for the compiled backend, else None."""
    pipeline: compiled.pipeline.CompiledPipeline | None
    """The env step's constants for the compiled backend (``compiled.pipeline``), else None."""

    @property
    def scenario(self):
        return self.config.scenario

    @property
    def n_robots(self) -> int:
        return self.config.scenario.n_robots

    @property
    def n_agents(self) -> int:
        return len(self.agent_names)

    @property
    def rows(self) -> slice:
        """The agents' robot rows as a slice (a view, not a copy, of per-robot arrays)."""
        return slice(int(self.agent_rows[0]), int(self.agent_rows[-1]) + 1)

    @property
    def episode_steps(self) -> int:
        return self.config.episode_steps

    @property
    def observation_layout(self) -> Mapping[str, slice]:
        """The observation's entries as named slices, read-only."""
        return MappingProxyType(self.layout.slices())


def make_config(config: Any = None, **kwargs: Any) -> EnvConfig:
    """An :class:`EnvConfig` from an EnvConfig, mapping or file path, updated by ``kwargs``."""
    if config is None:
        return EnvConfig.from_kwargs(**kwargs)
    if isinstance(config, EnvConfig):
        if not kwargs:
            return config
        return EnvConfig.from_dict({**config.to_dict(), **kwargs})
    if isinstance(config, (str, bytes)) or hasattr(config, "__fspath__"):
        from carformation_env.envs.config import load_mapping

        return EnvConfig.from_dict({**load_mapping(config), **kwargs})
    if not isinstance(config, Mapping):
        raise ValueError(
            f"config must be None, an EnvConfig, a mapping or a file path (or a shipped "
            f"scenario's name), got {type(config).__name__}"
        )
    return EnvConfig.from_dict({**dict(config), **kwargs})


def build_spec(cfg: EnvConfig, backend: str = compiled.DEFAULT_BACKEND) -> EnvSpec:
    """The :class:`EnvSpec` of ``cfg`` (checked: ``envs.checks.check_config``) for ``backend``
    (``ValueError`` for another value than ``compiled.BACKENDS``)."""
    backend = compiled.check_backend(backend)
    checks.check_config(cfg)
    sc = cfg.scenario
    first = 0 if cfg.leader_is_agent else 1
    rows = _read_only(np.arange(first, sc.n_robots, dtype=np.int64))
    mode_names = tuple(world.mode_names(sc))
    layout = make_layout(cfg.n_obstacles_observed, cfg.n_robots_observed, len(mode_names),
                         ACTIONS[cfg.action_mode].base_observed, plant=cfg.observe_plant,
                         history=cfg.history_length)
    v = sc.vehicle
    n_obstacles = len(sc.obstacles) + (
        sc.random_obstacles.count if sc.random_obstacles is not None else 0)
    state_dim = sc.n_robots * 7 + n_obstacles * OBSTACLE_STATE + len(mode_names) + 1
    body_radius = 0.5 * float(np.hypot(v.length, v.width))
    prep = compiled.prepare_backend(backend, sc)
    cp = None if prep is None else compiled.pipeline.prepare_pipeline(
        prep, action_code=ACTIONS[cfg.action_mode].code,
        residual=ACTIONS[cfg.action_mode].residual, residual_base=cfg.residual_base,
        lagcomp_gain=cfg.lagcomp_gain, residual_scale=cfg.residual_scale,
        acceleration_scale=cfg.acceleration_scale, rewards=cfg.rewards, layout=layout,
        obstacle_range=cfg.obstacle_sensing_range, robot_range=cfg.robot_sensing_range,
        body_radius=body_radius, plant=lag_pole(sc))
    return EnvSpec(
        config=cfg, backend=backend,
        agent_names=tuple(f"robot_{i}" for i in rows.tolist()), agent_rows=rows,
        layout=layout, mode_names=mode_names,
        limits=_read_only(np.asarray(sc.actuator.limits, dtype=np.float64)),
        residual_scale=_read_only(np.asarray(cfg.residual_scale, dtype=np.float64)),
        u_min=float(get_preset(sc.preset).controller.u_min),
        body_radius=body_radius, plant=lag_pole(sc),
        n_obstacles=n_obstacles,
        observation_space=spaces.Box(layout.low, layout.high, dtype=np.float32),
        action_space=spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32),
        state_space=spaces.Box(-STATE_BOUND, STATE_BOUND, shape=(state_dim,), dtype=np.float32),
        constants=world.prepare(sc), prep=prep, pipeline=cp)


def make_spec(config: Any = None, backend: str = compiled.DEFAULT_BACKEND,
              **kwargs: Any) -> EnvSpec:
    """:func:`build_spec` of :func:`make_config` ``(config, **kwargs)``."""
    return build_spec(make_config(config, **kwargs), backend)
