"""The paper's controller as a policy object, and a rollout that records a trajectory log.

``ScriptedPolicy`` wraps :func:`carformation_env.world.scripted_command` (paper sections 3-7 with
the project's corrections): given a :class:`~carformation_env.world.WorldState` and its
:class:`~carformation_env.scenario.Scenario` it returns the ``(N, 2)`` command before the
actuators. ``ScriptedPolicy.action`` gives the same command in an environment action mode (the
inverse of its row of ``carformation_env.envs.actions.ACTIONS``): ``"torque"`` (normalised to
[-1, 1] by the actuator limits, clipped), ``"residual"`` (zero: the scripted command itself is
the base), ``"acceleration"`` (the V of eq 8, divided by the acceleration scale, clipped).

``rollout(scenario, seed)`` runs one episode with a policy and returns the trajectory log whose
keys and shapes are those of ``trajectory.npz`` (see :mod:`baselines.plots`), plus per-step
collision reports.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from carformation_env import compiled, world
from carformation_env.envs.actions import ActionScales, get_action_mode
from carformation_env.presets import get_preset
from carformation_env.scenario import Scenario

__all__ = ["ScriptedPolicy", "rollout"]


class ScriptedPolicy:
    """The paper's scripted controller (feedback linearisation + formation chain + field)."""

    def __call__(self, state: world.WorldState, scenario: Scenario,
                 rng: np.random.Generator | None = None) -> np.ndarray:
        """Command ``(N, 2)`` [tau1 N, tau2 rad/s] before the actuators (``rng`` draws the
        scenario's sensor noise, if it has any)."""
        return world.scripted_command(state, scenario, rng=rng)[0]

    def command(self, state: world.WorldState, scenario: Scenario,
                rng: np.random.Generator | None = None):
        """``(command, ControlInfo)`` as :func:`carformation_env.world.scripted_command`."""
        return world.scripted_command(state, scenario, rng=rng)

    def action(self, state: world.WorldState, scenario: Scenario,
               mode: str = "torque", rng: np.random.Generator | None = None, *,
               acceleration_scale: float = 1.0) -> np.ndarray:
        """The scripted command expressed in an environment action mode, ``(N, 2)``: the
        inverse of the mode's row of ``carformation_env.envs.actions.ACTIONS``, clipped to
        [-1, 1], on the "raw" residual base with a unit residual scale.

        ``"torque"``: command / (tau1max, tau2max), clipped (the env rescales it and applies the
        actuator chain, whose saturation then changes only the clipped rows: eq (13) scales both
        channels, clipping does not); ``"residual"``: zeros; ``"acceleration"``: the V of eq (8)
        whose linearization (eq 10) is the command, divided by ``acceleration_scale`` [m/s^2].
        """
        spec = get_action_mode(mode)
        cmd = world.scripted_command(state, scenario, rng=rng)[0]
        scales = ActionScales(np.asarray(scenario.actuator.limits, dtype=np.float64),
                              np.ones(2), float(acceleration_scale), scenario.assumed_vehicle,
                              get_preset(scenario.preset).controller.u_min)
        return np.clip(spec.action(cmd, cmd, state.robots, scales), -1.0, 1.0)


def rollout(scenario: Scenario, seed: int = 0, policy=None,
            max_steps: int | None = None, backend: str = "numpy") -> dict[str, Any]:
    """Run ``scenario`` for ``scenario.n_steps`` steps (or ``max_steps``) and log it.

    ``policy(state, scenario) -> (N, 2)`` defaults to :class:`ScriptedPolicy`; the controller's
    info (slots, accelerations) is always the scripted one's. Row k of every per-step array is the
    state at t_k = k dt and what was computed from it; ``collision``-type arrays are the
    :class:`~carformation_env.world.StepInfo` of the step t_k -> t_k+1. ``backend``: the world
    step's, ``"numpy"`` (the reference, the default here) or ``"compiled"`` (the step and the
    scripted command at the new state in one kernel call, ``compiled.step_and_command``, as the
    environments' default backend runs them; the sensor noise drawn in the same order).
    """
    prep = compiled.prepare_backend(backend, scenario)
    steps = scenario.n_steps if max_steps is None else int(max_steps)
    rng = np.random.default_rng(seed)  # the run's one generator: reset, then sensor noise
    const = world.prepare(scenario)  # the scenario's constant tables, built once
    st = world.reset(scenario, rng, const)
    scripted = None  # the compiled step's scripted command at its new state
    n, k = scenario.n_robots, st.obstacle_radii.shape[0]
    log: dict[str, Any] = {
        "t": np.zeros(steps), "robots": np.zeros((steps, n, 5)), "slot": np.zeros((steps, n, 2)),
        "desired_acc": np.zeros((steps, n, 2)), "field_acc": np.zeros((steps, n, 2)),
        "command": np.zeros((steps, n, 2)), "applied": np.zeros((steps, n, 2)),
        "saturated": np.zeros((steps, n), bool), "steering_limited": np.zeros((steps, n), bool),
        "mode": np.zeros(steps, np.int64), "obstacles": np.zeros((steps, k, 3)),
        "dist_error": np.zeros((steps, n)), "angle_error": np.zeros((steps, n)),
        "formation_error": np.zeros((steps, n)), "switch_signal": np.zeros(steps),
        "body_overlap": np.zeros((steps, n), bool), "too_close": np.zeros((steps, n), bool),
        "obstacle_collision": np.zeros((steps, n), bool),
        "nearest_robot_distance": np.zeros((steps, n)),
        "nearest_obstacle_clearance": np.zeros((steps, n)),
    }
    for i in range(steps):
        if scripted is None:
            cmd_s, ci = world.scripted_command(st, scenario, rng=rng, constants=const)
        else:
            cmd_s, ci = scripted
        cmd = cmd_s if policy is None else np.asarray(policy(st, scenario), dtype=np.float64)
        de, ae = world.relative_errors(st, scenario, ci.slot, constants=const)
        log["t"][i] = st.t
        log["robots"][i] = st.robots
        log["slot"][i] = ci.slot
        log["desired_acc"][i] = ci.desired_acc
        log["field_acc"][i] = ci.field_acc
        log["command"][i] = cmd
        log["mode"][i] = st.mode
        log["obstacles"][i, :, :2] = st.obstacle_positions
        log["obstacles"][i, :, 2] = st.obstacle_radii  # the bounding radius (a circle's r)
        log["dist_error"][i] = de
        log["angle_error"][i] = ae
        log["formation_error"][i] = np.hypot(*(st.robots[:, :2] - ci.slot).T)
        log["switch_signal"][i] = ci.switch_signal
        if prep is None:
            st, si = world.step(st, cmd, scenario, ci if policy is None else None,
                                constants=const)
        else:
            st, si, base, cinfo = compiled.step_and_command(st, cmd, prep, ci, rng=rng)
            scripted = (base, cinfo)
        log["applied"][i] = si.applied
        log["saturated"][i] = si.saturated
        log["steering_limited"][i] = si.steering_limited
        log["body_overlap"][i] = si.body_overlap
        log["too_close"][i] = si.too_close
        log["obstacle_collision"][i] = si.obstacle_collision
        log["nearest_robot_distance"][i] = si.nearest_robot_distance
        log["nearest_obstacle_clearance"][i] = si.nearest_obstacle_clearance
    log["mode_names"] = np.array(scenario.formations)
    log["wheelbase"] = np.float64(scenario.vehicle.wheelbase)
    log["length"] = np.float64(scenario.vehicle.length)
    log["width"] = np.float64(scenario.vehicle.width)
    log["tau1_max"] = np.float64(scenario.actuator.tau1_max)
    log["tau2_max"] = np.float64(scenario.actuator.tau2_max)
    log["phi_max"] = np.float64(scenario.actuator.phi_max)
    log["steering_damping"] = np.float64(scenario.actuator.steering_damping)
    log["obstacle_kind"] = st.obstacle_kind.copy()  # the geometry (fixed over the run)
    log["obstacle_shape"] = st.obstacle_shape.copy()
    log["obstacle_angle"] = st.obstacle_angle.copy()
    log["final_state"] = st
    return log
