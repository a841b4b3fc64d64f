"""The simulation as three pure functions on a plain-array state.

::

    state = reset(scenario, rng)                          # WorldState
    command, cinfo = scripted_command(state, scenario)   # the paper's controller, (N, 2)
    state, sinfo = step(state, command, scenario, cinfo) # actuators, RK4, obstacles, switching
    state, sinfo, command, cinfo = step_and_command(state, command, scenario, cinfo, rng)
                                                          # both, one after the other
    constants = prepare(scenario)                         # the scenario's constant tables,
    state, sinfo = step(..., constants=constants)         # built once (optional keyword)

:class:`WorldState` is a NamedTuple of numpy arrays and Python scalars (no callables): it pickles
and deep-copies, and the same seed gives a bit-identical trajectory. ``step`` never calls the
controller: an environment may pass any command (torque mode), the scripted one plus a residual
(residual mode), or the scripted one alone (the paper's run).

The scripted command for every robot at time t (paper sections 3-7, with spec section 7's
findings; every deviation is listed in docs/paper-reproduction.md):

- the leader tracks its path (position, velocity, acceleration of ``scenario.leader_path``);
- each follower tracks its slot, computed from its predecessor's *current* measured pose (one
  gather by predecessor index, no loop along the chain): ``slot = p_pred + R(theta_pred) mu``;
  after a switch the slot moves from where it was to the new formation's along a smooth step
  (:mod:`carformation_env.control.switching`);
- desired velocity and acceleration are the predecessor's measured ones, plus the blend's terms
  (no theta-dot feed-forward, errata 18 and 20); the measured acceleration of a robot is that of
  its current state under the input it applied over the last step, computed with the vehicle
  parameters the controller assumes (``scenario.assumed_vehicle``; the true ones unless
  ``scenario.controller_vehicle`` sets a model mismatch);
- with ``scenario.sensor_noise``, each follower's measurement of its predecessor (position,
  heading, velocity, acceleration) carries Gaussian noise drawn from the generator passed as
  ``rng`` (the environment's own; never the global RNG); the plant and the reports stay exact;
- the field of eq (21), corrected (erratum 21), is added to the desired acceleration of every
  robot, the leader included;
- eq (8)-(10) in closed form give the command (before the actuators), with the assumed vehicle
  parameters (as is the field's 1/M);
- issue 15's robustness terms, each a preset parameter (:mod:`carformation_env.control.guards`):
  the obstacle term's braking part added sideways (``FieldParams.obstacle_swirl``), moving
  obstacles' springs (and the switching signal) evaluated at the time of closest approach
  (``FieldParams.obstacle_lookahead``, :func:`obstacle_surfaces`), the slot
  velocity and acceleration of a formation turning with the leader path's steady rate
  (``ControllerParams.path_rate_feedforward``), and the heading guard on V
  (``ControllerParams.heading_guard``, with ``forward_guard``), judged against the leader
  path's heading; with ``ControllerParams.leader_wait`` the leader's reference (and the path
  heading and rate used above, in the blend clock and in :func:`loosen_signal`) is taken at the
  path time ``guards.leader_reference_time`` (held back to wait for a leader held up), not t;
  and with ``SwitchingParams.blend_slot_angle`` the blend clock slowed so that no slot of a
  long formation moves backwards along a straight path (``switching.blend_limit``).

``step`` is five named phases, each a function of its own (``step_and_command`` runs the same
ones, then the controller at the new state)::

    act = actuate(state, command, scenario)               # command checked; eq 13-16
    robots = integrate(state.robots, act.applied, scenario)  # RK4 (default), phi clamped
    obs_pos, obs_vel = move_obstacles(state, t + dt, scenario)
    decision = switch(state, robots, scenario, cinfo)     # section 7: the formation at t + dt
    # advance(...) runs these four into a Transition (before, after, the phases' values, the
    # neighbour pairs of the new state), which report() and the next command share:
    sinfo = report(transition, scenario)                   # contacts, slots, errors, flags

**Batches.** Every function also takes a state of B environments of the same scenario: arrays
with one leading batch axis (``robots (B, N, 5)``, ``obstacle_positions (B, K, 2)``...) and
``(B,)`` arrays in place of the scalars (``t``, ``step_count``, ``mode``, ``mode_time``,
``blend_elapsed``, ``switch_signal``). The same physics and control functions run on the
batch, so environment b of a batch equals the single environment to rounding (a 1e-9 relative
tolerance per step from the same state is tested in ``tests/test_batched.py``; numpy may
round a batch's sums and scalars differently); :mod:`carformation_env.batched` stacks single
states and resets selected environments.

**Constants.** :func:`prepare` builds a scenario's constant tables (formation tables and
offsets, schedule, path obstacles, search radius) into a :class:`ScenarioConstants`; every
function takes it as an optional ``constants=`` keyword and builds it when not given (the
environments build it once).

**Large formations.** Above :data:`SPARSE_ABOVE` robots per environment, robot-robot pairs are
found once per step by cell lists (:func:`neighbor_pairs`, radius :func:`pair_radius`) and shared
by the potential field (``scripted_command(..., neighbors=...)``) and the collision and
nearest-distance reports, so the cost grows about linearly in N; ``StepInfo.neighbors`` hands the
pairs of the new state to the next ``scripted_command`` (and to the observations). Dense tables
and cell lists evaluate the same per-pair expressions; the sums over neighbours may add them in
another order, so the two agree to rounding (tested to 1e-9 relative).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from carformation_env import actuators, dynamics, geometry, integrators, obstacles
from carformation_env.control.field import field_acceleration, lookahead_shift, obstacle_signal
from carformation_env.control.formations import (
    FormationTable,
    body_offsets,
    formation_table,
    frame_lags,
    path_frame_heading,
    rigid_offsets,
    stack_tables,
    world_offset,
)
from carformation_env.control.guards import (
    leader_reference_time,
    obstacle_swirl,
    path_heading_rate,
    path_rate_terms,
    steady_path_rate,
    wrap_angle,
)
from carformation_env.control.paths import path_eval
from carformation_env.control.switching import (
    SwitchState,
    blend_limit,
    blend_rate,
    blend_targets,
    reanchor,
    smooth_step,
    switch_update,
)
from carformation_env.control.tracking import tracking_command
from carformation_env.neighbors import radius_pairs
from carformation_env.presets import FieldParams, Preset, get_preset
from carformation_env.scenario import ObstacleSpec, Scenario
from carformation_env.vehicles import get_model

__all__ = [
    "WorldState",
    "ControlInfo",
    "StepInfo",
    "ScenarioConstants",
    "Actuation",
    "SwitchDecision",
    "Transition",
    "prepare",
    "reset",
    "scripted_command",
    "step",
    "step_and_command",
    "actuate",
    "integrate",
    "move_obstacles",
    "switch",
    "advance",
    "report",
    "formation_slots",
    "loosen_signal",
    "obstacle_surfaces",
    "state_signal",
    "relative_errors",
    "measured_acceleration",
    "sensor_noise",
    "mode_names",
    "neighbor_pairs",
    "pair_radius",
    "SPARSE_ABOVE",
    "NEAREST_SEARCH_RADIUS",
]

SPARSE_ABOVE = 64
"""Robots per environment above which neighbour pairs come from cell lists, not (N, N) tables."""
NEAREST_SEARCH_RADIUS = 2.0
"""[m], least cell-list radius of the shared neighbour search (nearest-robot reports and the
observations' robot sensing usually fit in it; farther nearest robots are found exactly by a
fallback over the environment's robots)."""


class WorldState(NamedTuple):
    """Everything that evolves in one run (N robots, K obstacles, M formation levels)."""

    t: float
    """[s], simulated time."""
    step_count: int
    """Number of steps taken since reset."""
    robots: np.ndarray
    """``(N, 5)`` reduced states [x m, y m, theta rad, phi rad, u m/s]; robot 0 is the leader.
    theta is not wrapped."""
    lag: actuators.LagState
    """Actuator lag state (eq 14-15), ``(N, 2)`` arrays."""
    command: np.ndarray
    """``(N, 2)`` last command passed to :func:`step`, before the actuators [N, rad/s]."""
    applied: np.ndarray
    """``(N, 2)`` input held over the last step, after the actuators [N, rad/s]."""
    obstacle_positions: np.ndarray
    """``(K, 2)`` [m], obstacle centres at ``t``."""
    obstacle_velocities: np.ndarray
    """``(K, 2)`` [m/s], obstacle velocities at ``t``."""
    obstacle_radii: np.ndarray
    """``(K,)`` [m], each obstacle's bounding radius (a circle's radius; a rectangle's half
    diagonal: ``obstacles.bounding_radius``), for culling and plot extents; the shape itself is
    in ``obstacle_kind``, ``obstacle_shape`` and ``obstacle_angle``."""
    obstacle_kind: np.ndarray
    """``(K,)`` int, each obstacle's kind, an index into ``obstacles.KINDS``."""
    obstacle_shape: np.ndarray
    """``(K, 2)`` [m], the kind's shape parameters (circle: (r, 0); rectangle: half length,
    half width)."""
    obstacle_angle: np.ndarray
    """``(K,)`` [rad], each obstacle's (fixed) orientation (0 for circles)."""
    obstacle_origin: np.ndarray
    """``(K, 2)`` [m], centres at t = 0 of constant-velocity obstacles (centre = origin + v t)."""
    obstacle_path: np.ndarray
    """``(K,)`` int, index into ``scenario.obstacles`` of obstacles moving along a path, else -1."""
    mode: int
    """Index into ``scenario.formations`` of the current (target) formation."""
    mode_time: float
    """[s], time since the last formation switch (or reset)."""
    blend_offset: np.ndarray
    """``(N, 2)`` [m], each slot's offset from its (new) predecessor at the last switch, held in
    the world frame during the blend (row 0 unused; see :func:`scripted_command`)."""
    blend_elapsed: float
    """[s], the blend clock since the last switch: seconds of the leader's nominal progress along
    its path (``SwitchingParams.blend_clock``); inf: no switch since reset."""
    switch_signal: float
    """[1/m], the last switching signal sum |F_obstacle| / k_po (section 7)."""


class ControlInfo(NamedTuple):
    """What :func:`scripted_command` computed, per robot (everything observations and plots use)."""

    slot: np.ndarray
    """``(N, 2)`` [m], desired position (x_d, y_d) in the world frame (leader: its path)."""
    desired_vel: np.ndarray
    """``(N, 2)`` [m/s], desired velocity fed to eq (8)."""
    feedforward_acc: np.ndarray
    """``(N, 2)`` [m/s^2], desired acceleration from the chain / path, without the field."""
    field_acc: np.ndarray
    """``(N, 2)`` [m/s^2], Lambda_dd of eq (21) (agents + obstacles, /M), plus the obstacle
    swirl (``FieldParams.obstacle_swirl``)."""
    desired_acc: np.ndarray
    """``(N, 2)`` [m/s^2], total desired acceleration = feedforward_acc + field_acc."""
    V: np.ndarray
    """``(N, 2)`` [m/s^2], the artificial input V of eq (8)."""
    predecessor: np.ndarray
    """``(N,)`` int, predecessor in the current formation (-1 for the leader)."""
    obstacle_force: np.ndarray
    """``(N,)`` [1/m], per robot sum over obstacles of |spring force| / k_po."""
    switch_signal: float
    """[1/m], the switching signal (section 7), shared by all robots."""
    velocity: np.ndarray
    """``(N, 2)`` [m/s], measured centre velocities."""
    acceleration: np.ndarray
    """``(N, 2)`` [m/s^2], measured centre accelerations (current state, last applied input,
    the controller's ``scenario.assumed_vehicle``; without the sensor noise)."""
    blend: float
    """Blend progress q in [0, 1] since the last switch (1: the slots are the formation's)."""
    command: np.ndarray
    """``(N, 2)`` [N, rad/s], the scripted command (before the actuators)."""
    measured_predecessor: np.ndarray
    """``(N, 7)`` what each follower measured of its predecessor [x m, y m, theta rad, vx m/s,
    vy m/s, ax m/s^2, ay m/s^2] (with ``scenario.sensor_noise``, noisy; the leader's row is its
    own exact state, unused)."""


class StepInfo(NamedTuple):
    """What happened in one :func:`step`, evaluated at the new state (per robot unless said)."""

    command: np.ndarray
    """``(N, 2)``, the command passed in, before the actuators."""
    applied: np.ndarray
    """``(N, 2)``, the input held over the step, after saturation, lag and steering limit."""
    saturated: np.ndarray
    """``(N,)`` bool, eq (13) scaled the command."""
    lagged: np.ndarray
    """``(N,)`` bool, the lag's output differed from its input."""
    steering_limited: np.ndarray
    """``(N,)`` bool, tau2 was clipped to keep |phi| <= phi_max."""
    body_overlap: np.ndarray
    """``(N,)`` bool, the robot's body rectangle overlaps another's."""
    too_close: np.ndarray
    """``(N,)`` bool, centre distance to another robot < R_R."""
    obstacle_collision: np.ndarray
    """``(N,)`` bool, the centre's clearance to an obstacle (``obstacles.surface``: the
    distance to its boundary, negative inside) < R_o."""
    collision: np.ndarray
    """``(N,)`` bool, any of the three above."""
    nearest_robot_distance: np.ndarray
    """``(N,)`` [m], centre distance to the nearest other robot."""
    nearest_obstacle_clearance: np.ndarray
    """``(N,)`` [m], the centre's clearance to the nearest obstacle (``obstacles.surface``; inf
    without obstacles)."""
    formation_error: np.ndarray
    """``(N,)`` [m], distance from each robot to its (blended) slot; the leader's to its path."""
    slot: np.ndarray
    """``(N, 2)`` [m], the slots at the new state."""
    mode: int
    """Formation index after the step."""
    switched: bool
    """The formation changed in this step."""
    switch_signal: float
    """[1/m], the switching signal the decision used."""
    neighbors: tuple | None = None
    """Ordered robot pairs ``(i, j)`` within :func:`pair_radius` at the new state, over the
    flattened ``(..., N)`` robots (None below :data:`SPARSE_ABOVE` robots: dense tables)."""


class ScenarioConstants(NamedTuple):
    """The constant tables of one scenario, built once by :func:`prepare` and passed to the
    world's functions as ``constants=`` (built on each call when not given)."""

    scenario: Scenario
    """The scenario the tables were built from."""
    preset: Preset
    """``get_preset(scenario.preset)``: controller, field, switching and formation parameters."""
    tables: FormationTable
    """``(M, N)`` predecessor, distance and bearing of every formation level."""
    offsets: np.ndarray
    """``(M, N, 2)`` [m], each slot's offset mu = L [cos alpha, sin alpha] in its predecessor's
    frame (0 for the leader)."""
    schedule_t: np.ndarray
    """``(S,)`` [s], times of ``scenario.schedule``."""
    schedule_mode: np.ndarray
    """``(S,)`` int, the formation index scheduled from each of those times."""
    path_obstacles: tuple
    """``((k, PathSpec), ...)`` the obstacles moving along a path."""
    init_mode: int
    """Index of ``scenario.initial_formation``."""
    radius: float
    """[m], the neighbour search radius (:func:`pair_radius`)."""
    sparse_field: bool
    """The field may use the neighbour pairs (finite robot cut-off)."""
    rigid: np.ndarray
    """``(M, N, 2)`` [m], each formation's slots relative to the leader, in the leader's frame
    with every robot on its heading (for :func:`loosen_signal`)."""
    frame_lag: np.ndarray
    """``(M, N)`` [m], ``formations.frame_lags``: where along the path the heading is taken
    that each slot's frame is turned towards (``FormationParams.slot_frame_path``)."""


def prepare(scenario: Scenario) -> ScenarioConstants:
    """The constant tables of ``scenario`` (formation tables and offsets, schedule, path
    obstacles, search radius), to build once and pass as ``constants=`` to :func:`reset`,
    :func:`step`, :func:`scripted_command` and :func:`step_and_command`."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    preset = get_preset(scenario.preset)
    tables = stack_tables(scenario.formations, scenario.n_robots, preset.formation)
    idx = {nm: i for i, nm in enumerate(scenario.formations)}
    st = np.array([t for t, _ in scenario.schedule], dtype=np.float64)
    sm = np.array([idx[nm] for _, nm in scenario.schedule], dtype=np.intp)
    paths = tuple((k, ob.path) for k, ob in enumerate(scenario.obstacles) if ob.path is not None)
    offs = body_offsets(tables)
    for a in (st, sm, offs):
        a.setflags(write=False)
    rigid = np.stack([rigid_offsets(formation_table(nm, scenario.n_robots, preset.formation), 0.0)
                      for nm in scenario.formations])
    rigid.setflags(write=False)
    lag = frame_lags(tables)
    lag.setflags(write=False)
    return ScenarioConstants(scenario, preset, tables, offs, st, sm, paths,
                             scenario.formations.index(scenario.initial_formation),
                             _search_radius(scenario, preset),
                             math.isfinite(preset.field.robot_cutoff), rigid, lag)


def _constants(scenario: Scenario, constants: ScenarioConstants | None) -> ScenarioConstants:
    """``constants``, checked to belong to ``scenario``, or :func:`prepare` of it."""
    if constants is None:
        return prepare(scenario)
    if not isinstance(constants, ScenarioConstants):
        raise TypeError("constants must be the ScenarioConstants of world.prepare(scenario), "
                        f"got {type(constants).__name__}")
    if constants.scenario is not scenario and constants.scenario != scenario:
        raise ValueError("constants were prepared for another scenario")
    return constants


def _search_radius(scenario: Scenario, preset: Preset) -> float:
    fp = preset.field
    veh = scenario.vehicle
    return max(NEAREST_SEARCH_RADIUS, geometry.overlap_radius(veh.length, veh.width), fp.R_R,
               fp.robot_cutoff if math.isfinite(fp.robot_cutoff) else 0.0)


def mode_names(scenario: Scenario) -> tuple[str, ...]:
    """Names of the formation levels, indexed by ``WorldState.mode``."""
    return scenario.formations


def pair_radius(scenario: Scenario, extra: float = 0.0) -> float:
    """[m], radius of the shared neighbour search: at least the robot cut-off of the field (when
    finite), the body diagonal (overlap), :data:`NEAREST_SEARCH_RADIUS` and ``extra``."""
    return max(_search_radius(scenario, get_preset(scenario.preset)), float(extra))


def neighbor_pairs(positions, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs ``(i, j)`` of robots of one environment within ``radius``, over the
    flattened ``(..., N)`` robots of ``positions (..., N, 2)`` (cell lists)."""
    p = np.asarray(positions, dtype=np.float64)
    n = p.shape[-2]
    flat = p.reshape(-1, 2)
    groups = None if p.ndim == 2 else np.repeat(np.arange(flat.shape[0] // n), n)
    return radius_pairs(flat, radius, groups=groups)


def _rows(arr, idx):
    """Rows ``idx (..., N)`` of ``arr (..., N, k)``, per environment: ``arr[..., idx, :]``."""
    return np.take_along_axis(arr, idx[..., None], axis=-2)


def _scalar(x, batched: bool):
    """A Python float of a 0-d result (single environment), else the ``(B,)`` array."""
    return x if batched else float(x)


def _obstacles_at(c: ScenarioConstants, state_like, t):
    """Obstacle centres and velocities ``(..., K, 2)`` at time ``t``: constant-velocity ones at
    origin + v t, path ones on their path."""
    vel = state_like.obstacle_velocities.copy()
    const = state_like.obstacle_path < 0
    tt = t if np.ndim(t) == 0 else np.asarray(t)[..., None, None]
    origin = state_like.obstacle_origin
    pos = np.where(const[..., None], origin + vel * tt, origin)
    for k, spec in c.path_obstacles:
        p, v, _ = path_eval(spec, t)
        pos[..., k, :] = p
        vel[..., k, :] = v
    return pos, vel


def _world_offsets(c: ScenarioConstants, robots, mode) -> np.ndarray:
    """The formation's slot offsets from each predecessor, in the world frame, ``(..., N, 2)``."""
    pi = np.maximum(c.tables.predecessor[mode], 0)
    return world_offset(np.take_along_axis(robots[..., 2], pi, axis=-1), c.offsets[mode])


def reset(scenario: Scenario, rng: np.random.Generator,
          constants: ScenarioConstants | None = None) -> WorldState:
    """The state at t = 0: robots in the initial formation's slots, moving at the leader's path
    speed with phi = 0, followers perturbed per ``scenario.perturbation``; obstacles placed
    (random ones drawn from ``rng``, never the global RNG). ``constants``: :func:`prepare` of
    ``scenario``, if at hand."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    c = _constants(scenario, constants)
    n = scenario.n_robots
    lp, lv, _ = path_eval(scenario.leader_path, 0.0)
    th0 = math.atan2(lv[1], lv[0])
    speed = float(np.hypot(lv[0], lv[1]))
    table0 = formation_table(scenario.initial_formation, n, c.preset.formation)
    robots = np.zeros((n, 5))
    robots[:, :2] = lp + rigid_offsets(table0, th0)
    robots[:, 2] = th0
    robots[:, 4] = speed
    pert = scenario.perturbation
    if pert.position > 0:
        robots[1:, :2] += rng.uniform(-pert.position, pert.position, size=(n - 1, 2))
    if pert.heading > 0:
        robots[1:, 2] += rng.uniform(-pert.heading, pert.heading, size=n - 1)
    specs = list(scenario.obstacles)
    ro = scenario.random_obstacles
    if ro is not None:  # circles, drawn by rejection sampling
        for _ in range(ro.count):
            for _attempt in range(1000):
                ctr = (rng.uniform(ro.region[0], ro.region[1]), rng.uniform(ro.region[2],
                                                                            ro.region[3]))
                r = rng.uniform(*ro.radius_range)
                clear = np.hypot(robots[:, 0] - ctr[0], robots[:, 1] - ctr[1]) - r
                if clear.min() >= ro.min_start_clearance:
                    break
            else:
                raise ValueError("random_obstacles: could not place an obstacle with "
                                 f"min_start_clearance={ro.min_start_clearance} in 1000 draws")
            sp = rng.uniform(*ro.speed_range)
            a = rng.uniform(0.0, 2.0 * math.pi)
            specs.append(ObstacleSpec(ctr, r, (sp * math.cos(a), sp * math.sin(a))))
    k = len(specs)
    origin = np.array([ob.position for ob in specs], dtype=np.float64).reshape(k, 2)
    kind, shape, angle = obstacles.geometry_rows(specs)
    zero2 = np.zeros((n, 2))
    mode = c.init_mode
    proto = WorldState(
        t=0.0, step_count=0, robots=robots, lag=actuators.lag_init(zero2),
        command=zero2.copy(), applied=zero2.copy(),
        obstacle_positions=origin,
        obstacle_velocities=np.array([ob.velocity for ob in specs],
                                     dtype=np.float64).reshape(k, 2),
        obstacle_radii=obstacles.bounding_radius(kind, shape),
        obstacle_kind=kind, obstacle_shape=shape, obstacle_angle=angle,
        obstacle_origin=origin.copy(),
        obstacle_path=np.array([j if ob.path is not None else -1 for j, ob in enumerate(specs)],
                               dtype=np.intp).reshape(k),
        mode=mode, mode_time=0.0, blend_offset=_world_offsets(c, robots, mode),
        blend_elapsed=math.inf,
        switch_signal=0.0,
    )
    pos, vel = _obstacles_at(c, proto, 0.0)
    proto = proto._replace(obstacle_positions=pos, obstacle_velocities=vel)
    return proto._replace(switch_signal=float(state_signal(proto, robots, c.preset.field)))


def measured_acceleration(robots, applied, vehicle) -> np.ndarray:
    """World-frame centre accelerations ``(..., N, 2)`` of ``robots`` under ``applied``."""
    robots = dynamics.check_array(robots, "robots", dynamics.REDUCED_DIM)
    applied = dynamics.check_array(applied, "applied", dynamics.CONTROL_DIM)
    dynamics.check_batch(robots, applied, "robots", "applied")
    return _measured_acceleration(robots, applied, vehicle)


def _measured_acceleration(robots: np.ndarray, applied: np.ndarray, vehicle, tr=None
                           ) -> np.ndarray:
    """[x_ddot, y_ddot] of the vehicle model ``vehicle.model`` (for the dynamic car
    R(theta) [a_t, a_n], spec section 2) on the world's own float arrays (``tr``:
    ``dynamics.trig(robots)``, if at hand)."""
    return get_model(vehicle.model).acceleration(robots, applied, vehicle, tr)


def _switch_state(state: WorldState) -> SwitchState:
    return SwitchState(np.asarray(state.mode), np.asarray(state.mode_time), state.blend_offset,
                       np.asarray(state.blend_elapsed))


def _slot_frame(c: ScenarioConstants, t_ref, mode, velocity=None):
    """The path headings ``(..., N)`` that the slots' frames are turned towards, with the
    leader's reference at time ``t_ref`` (``formations.path_frame_heading``; ``velocity``: the
    path's there, if at hand), or None with ``FormationParams.slot_frame_path`` 0 (each
    predecessor's measured body angle, eq (19)/(20))."""
    if c.preset.formation.slot_frame_path == 0:
        return None
    return path_frame_heading(c.scenario.leader_path, t_ref, c.frame_lag[mode], velocity)


def _slot_targets(c: ScenarioConstants, robots, mode, blend_offset, blend_elapsed, rate=1.0,
                  vel=None, acc=None, noise=None, frame=None):
    """``(slot, desired velocity, desired acceleration, measured predecessor)``, each
    ``(..., N, 2)`` (the last ``(..., N, 7)``, columns as ``ControlInfo.measured_predecessor``):
    each follower's slot from what it measures of its predecessor (its pose, ``vel`` and ``acc``
    (zero when not given), plus ``noise (..., N, 7)`` if given), blended since the last switch,
    its offset turned by the predecessor's measured heading theta_p, or, given the path headings
    ``frame (..., N)`` (:func:`_slot_frame`), by theta_p + w wrap(frame - theta_p), w =
    ``FormationParams.slot_frame_path``. The leader's rows are to be replaced by its path."""
    pi = np.maximum(c.tables.predecessor[mode], 0)
    pr = _rows(robots, pi)
    pp, pth = pr[..., :2], pr[..., 2]
    pv = _rows(vel, pi) if vel is not None else np.zeros(pp.shape)
    pa = _rows(acc, pi) if acc is not None else np.zeros(pp.shape)
    if noise is not None:  # what the follower measures of its predecessor
        pp = pp + noise[..., 0:2]
        pth = pth + noise[..., 2]
        pv = pv + noise[..., 3:5]
        pa = pa + noise[..., 5:7]
    turn = pth  # the slot's frame (deviation 42)
    if frame is not None:
        turn = pth + c.preset.formation.slot_frame_path * wrap_angle(frame - pth)
    slot, vd, ad = blend_targets(pp, turn, pv, pa, blend_offset, c.offsets[mode], blend_elapsed,
                                 c.preset.switching.blend_time, rate)
    meas = np.concatenate((pp, pth[..., None], pv, pa), axis=-1)
    return slot, vd, ad, meas


def _blend_clock_rate(c: ScenarioConstants, state: WorldState, leader_velocity, path_velocity,
                      path_acceleration):
    """d(blend clock)/dt ``(...)`` at ``state`` (the leader path's velocity and acceleration at
    its reference): the leader-progress rate (``switching.blend_rate``), with
    ``SwitchingParams.blend_slot_angle`` times ``switching.blend_limit`` (no slot moving
    backwards along a straight path)."""
    sw = c.preset.switching
    rate = blend_rate(leader_velocity, path_velocity, sw)
    if math.isfinite(sw.blend_slot_angle):
        mode = np.asarray(state.mode)
        rate = rate * blend_limit(state.blend_offset, c.tables.predecessor[mode], c.rigid[mode],
                                  state.blend_elapsed, path_velocity,
                                  path_heading_rate(path_velocity, path_acceleration)[1], sw)
    return rate


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def sensor_noise(state: WorldState, scenario: Scenario, rng, *,
                 constants: ScenarioConstants | None = None) -> np.ndarray | None:
    """The noise ``(..., N, 7)`` on each follower's measurement of its predecessor (columns as
    ``ControlInfo.measured_predecessor``; zero rows for the leader), or None without noise.

    One ``standard_normal((N, 7))`` draw from ``rng`` per environment, scaled by the stds of
    ``scenario.sensor_noise``; for a batch ``rng`` is a sequence of B generators, environment b
    drawing from ``rng[b]`` (the same draws as the single environment).
    """
    if not scenario.noisy:
        return None
    if rng is None:
        raise ValueError("scenario.sensor_noise is set: pass rng= (the environment's "
                         "np.random.Generator; for a batch, a sequence of one per environment)")
    robots = state.robots
    n = robots.shape[-2]
    if robots.ndim == 3:
        if isinstance(rng, np.random.Generator) or len(rng) != robots.shape[0]:
            raise ValueError(f"rng must be a sequence of {robots.shape[0]} generators (one per "
                             f"environment of the batch), got {rng!r}")
        z = np.stack([_check_rng(r).standard_normal((n, 7)) for r in rng])
    else:
        z = _check_rng(rng).standard_normal((n, 7))
    sn = scenario.sensor_noise
    std = np.array([sn.position, sn.position, sn.heading, sn.velocity, sn.velocity,
                    sn.acceleration, sn.acceleration])
    follower = _constants(scenario, constants).tables.predecessor[state.mode] >= 0
    return z * std * follower[..., None]


def _leader_time(c: ScenarioConstants, state: WorldState):
    """The time ``(...)`` of the leader's reference on its path: ``state.t``, or with
    ``ControllerParams.leader_wait`` held back to wait for the leader
    (``guards.leader_reference_time``)."""
    return _reference_time(c, state.t, state.robots)


def _reference_time(c: ScenarioConstants, t, robots):
    """:func:`_leader_time` at time ``t`` with the robots ``robots (..., N, 5)``."""
    ctl = c.preset.controller
    return leader_reference_time(c.scenario.leader_path, t, robots[..., 0, :2],
                                 ctl.leader_wait, ctl.leader_wait_window)


def _pairs_for(c: ScenarioConstants, robots, neighbors):
    """The neighbour pairs to use at ``robots`` (None: dense tables)."""
    if robots.shape[-2] <= SPARSE_ABOVE:
        return None
    if neighbors is None:
        neighbors = neighbor_pairs(robots[..., :2], c.radius)
    return neighbors


def obstacle_surfaces(state: WorldState, robots, velocities, params: FieldParams
                      ) -> tuple[obstacles.Surface, obstacles.Surface | None]:
    """The obstacles of ``state`` seen from ``robots (..., N, 5)`` moving at ``velocities
    (..., N, 2)``, and (``FieldParams.obstacle_lookahead`` > 0) seen moved on by
    ``field.lookahead_shift``, where eq (21)'s spring and the switching signal are evaluated
    (None when off)."""
    surface = obstacles.surface_of(state, robots[..., :2])
    if params.obstacle_lookahead <= 0:
        return surface, None
    shift = lookahead_shift(surface, velocities, params.obstacle_lookahead)
    return surface, obstacles.surface_of(state, robots[..., :2], shift)


def state_signal(state: WorldState, robots, params: FieldParams):
    """The switching signal ``(...)`` [1/m] of ``robots`` among the obstacles of ``state``
    (``field.obstacle_signal``, with the look-ahead as in :func:`scripted_command`)."""
    surface, ahead = obstacle_surfaces(state, robots, dynamics.center_velocity_unchecked(robots),
                                       params)
    return obstacle_signal((surface if ahead is None else ahead).clearance, params)


def scripted_command(state: WorldState, scenario: Scenario, neighbors=None, rng=None, *,
                     constants: ScenarioConstants | None = None
                     ) -> tuple[np.ndarray, ControlInfo]:
    """The paper's controller for every robot: command ``(..., N, 2)`` before actuators, and info.

    ``neighbors``: the ``StepInfo.neighbors`` of the step that produced ``state``, if at hand
    (large formations: saves the neighbour search; the pairs are the same either way).
    ``rng``: the environment's ``np.random.Generator`` (a sequence of B for a batch), from which
    the sensor noise is drawn; required when ``scenario.sensor_noise`` is active (else unused).
    ``constants``: :func:`prepare` of ``scenario``, if at hand.
    The controller uses ``scenario.assumed_vehicle`` (eq 10, measured accelerations, the field's
    1/M).
    """
    c = _constants(scenario, constants)
    pre = c.preset
    veh = scenario.assumed_vehicle
    robots = state.robots
    batched = robots.ndim == 3
    # Measurements: centre velocities and accelerations (under the input applied last step).
    tr = dynamics.trig(robots)
    vel = dynamics.center_velocity_unchecked(robots, tr)
    acc = _measured_acceleration(robots, state.applied, veh, tr)
    # Targets: the leader's path; each follower's (blended) slot on its predecessor.
    t_ref = _leader_time(c, state)
    lp, lv, la = path_eval(scenario.leader_path, t_ref)
    psi = path_heading_rate(lv, la)[0]
    rate = _blend_clock_rate(c, state, vel[..., 0, :], lv, la)
    noise = sensor_noise(state, scenario, rng, constants=c)
    slot, vd, ad, meas = _slot_targets(c, robots, state.mode, state.blend_offset,
                                       state.blend_elapsed, rate, vel, acc, noise,
                                       _slot_frame(c, t_ref, state.mode, lv))
    if pre.controller.path_rate_feedforward > 0:  # the formation turning with the path
        steady = steady_path_rate(scenario.leader_path, t_ref,
                                  pre.controller.path_rate_window)
        dv, da = path_rate_terms(slot - meas[..., :2], steady,
                                 pre.controller.path_rate_feedforward)
        vd, ad = vd + dv, ad + da
    slot[..., 0, :] = lp
    vd[..., 0, :] = lv
    ad[..., 0, :] = la
    # The field of eq (21), then eq (8)-(10).
    pairs = _pairs_for(c, robots, neighbors) if c.sparse_field else None
    surface, ahead = obstacle_surfaces(state, robots, vel, pre.field)
    fr = field_acceleration(robots[..., :2], vel, surface, pre.field, veh.mass, pairs, ahead)
    field = fr.acc
    if pre.field.obstacle_swirl > 0:  # an obstacle dead ahead pushes sideways, not only back
        field = field + obstacle_swirl(fr.obstacle_acc, tr[0], tr[1], pre.field.obstacle_swirl)
    total = ad + field
    dev = wrap_angle(robots[..., 2] - np.asarray(psi)[..., None]) \
        + pre.controller.heading_guard_lookahead * dynamics.yaw_rate_unchecked(robots, veh, tr)
    command, V = tracking_command(robots, slot, vd, total, pre.controller, veh, tr, vel, dev)
    bt = pre.switching.blend_time
    if bt > 0:
        q = smooth_step(np.asarray(state.blend_elapsed, dtype=np.float64) / bt)[0]
        blend = q if batched else float(q)
    else:
        blend = np.ones(robots.shape[0]) if batched else 1.0
    info = ControlInfo(
        slot=slot, desired_vel=vd, feedforward_acc=ad, field_acc=field, desired_acc=total,
        V=V, predecessor=c.tables.predecessor[state.mode],
        obstacle_force=fr.obstacle_force,
        switch_signal=_scalar(fr.switch_signal, batched),
        velocity=vel, acceleration=acc, blend=blend, command=command,
        measured_predecessor=meas,
    )
    return command, info


def formation_slots(state: WorldState, scenario: Scenario, *,
                    constants: ScenarioConstants | None = None) -> np.ndarray:
    """The (blended) slots ``(..., N, 2)`` at ``state`` (leader row: its path position)."""
    c = _constants(scenario, constants)
    t_ref = _leader_time(c, state)
    slot = _slot_targets(c, state.robots, state.mode, state.blend_offset, state.blend_elapsed,
                         frame=_slot_frame(c, t_ref, state.mode))[0]
    slot[..., 0, :] = path_eval(scenario.leader_path, t_ref)[0]
    return slot


def relative_errors(state: WorldState, scenario: Scenario, slot=None, *,
                    constants: ScenarioConstants | None = None):
    """Distance and bearing errors ``(N,)``, ``(N,)`` of each follower w.r.t. its predecessor.

    In the predecessor's body frame (current formation's predecessor): measured (L, alpha) of the
    robot minus (L, alpha) of its slot; bearing error wrapped to (-pi, pi]. Row 0 (leader) is 0.
    """
    c = _constants(scenario, constants)
    if slot is None:
        slot = formation_slots(state, scenario, constants=c)
    pred = c.tables.predecessor[state.mode]
    pi = np.maximum(pred, 0)
    pos = state.robots[..., :2]
    pp = _rows(pos, pi)
    thp = np.take_along_axis(state.robots[..., 2], pi, axis=-1)
    cos, sin = np.cos(thp), np.sin(thp)

    def polar(v):
        xb = cos * v[..., 0] + sin * v[..., 1]
        yb = -sin * v[..., 0] + cos * v[..., 1]
        return np.hypot(xb, yb), np.arctan2(yb, xb)

    Lm, am = polar(pos - pp)
    Ld, ad = polar(slot - pp)
    de = Lm - Ld
    ae = (am - ad + np.pi) % (2 * np.pi) - np.pi
    lead = np.broadcast_to(pred < 0, de.shape)
    de[lead] = 0.0
    ae[lead] = 0.0
    return de, ae


def _check_command(command, shape: tuple) -> np.ndarray:
    try:
        cmd = np.asarray(command, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"command must be a numeric array of shape {shape}") from None
    if cmd.shape != shape:
        raise ValueError(f"command must have shape {shape}, got {cmd.shape}")
    if not np.isfinite(cmd).all():
        bad = sorted(set(np.argwhere(~np.isfinite(cmd))[:, -2].tolist()))
        raise ValueError(f"command must be finite (no NaN or inf); bad rows (robots) {bad}")
    return cmd


class Actuation(NamedTuple):
    """The actuate phase of a step: the checked command and the input held over the step."""

    command: np.ndarray
    """``(..., N, 2)`` [N, rad/s], the command passed in (checked), before the actuators."""
    applied: np.ndarray
    """``(..., N, 2)``, the input held over the step, after saturation, lag and steering limit."""
    lag: actuators.LagState
    """The lag state after the step."""
    report: actuators.ActuatorReport
    """Which actuator stage acted, per robot."""


class SwitchDecision(NamedTuple):
    """The switch phase of a step: the formation at t + dt and its blend."""

    mode: int
    """Formation index after the step (``(B,)`` for a batch)."""
    mode_time: float
    """[s], time since the last switch, after the step."""
    blend_offset: np.ndarray
    """``(..., N, 2)`` [m], the slots' offsets from their (new) predecessors (``WorldState``)."""
    blend_elapsed: float
    """[s], the blend clock after the step."""
    signal: float
    """[1/m], the switching signal at the pre-step state that the decision used."""
    switched: bool
    """The formation changed in this step (``(B,)`` for a batch)."""


class Transition(NamedTuple):
    """One step from ``before`` to ``after``, with the intermediate values its phases computed
    that the report and the controller at the new state share (:func:`advance`)."""

    before: WorldState
    """The state the step started from."""
    after: WorldState
    """The state at t + dt."""
    actuation: Actuation
    """The actuate phase."""
    decision: SwitchDecision
    """The switch phase."""
    neighbors: tuple | None
    """Robot pairs within :func:`pair_radius` at ``after`` (None below :data:`SPARSE_ABOVE`
    robots), shared by the contact reports and the field of the next command."""


def actuate(state: WorldState, command, scenario: Scenario) -> Actuation:
    """Phase 1 of :func:`step`: ``command`` checked (shape ``(..., N, 2)``, finite), then the
    actuator chain (eq 13 saturation, eq 15 lag, exact steering limit, erratum 16) over
    ``scenario.dt`` from ``state``'s lag and steering angles."""
    robots = state.robots
    cmd = _check_command(command, robots.shape[:-1] + (2,))
    # ``cmd`` is checked, the rest is the world's own (finite) state.
    applied, lag, rep = actuators.actuate_unchecked(cmd, state.lag, robots[..., 3], scenario.dt,
                                                    scenario.actuator)
    return Actuation(cmd, applied, lag, rep)


def integrate(robots: np.ndarray, applied: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Phase 2 of :func:`step`: the world's ``robots (..., N, 5)`` after ``scenario.dt`` with
    ``applied`` held, by the derivative of the vehicle model ``scenario.vehicle.model``
    (``scenario.integrator``, RK4 default, ``scenario.substeps``), phi clamped
    to +-phi_max (``actuators.clamp_steering``, removing integrator rounding)."""
    new_robots = integrators.integrate(get_model(scenario.vehicle.model).derivative, robots,
                                       applied, scenario.dt, scenario.vehicle,
                                       method=scenario.integrator, substeps=scenario.substeps)
    return actuators.clamp_steering_unchecked(new_robots, scenario.actuator.phi_max)


def move_obstacles(state: WorldState, t, scenario: Scenario, *,
                   constants: ScenarioConstants | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Phase 3 of :func:`step`: obstacle centres and velocities ``(..., K, 2)`` at time ``t``
    (constant-velocity ones at origin + v t, path ones on their path)."""
    return _obstacles_at(_constants(scenario, constants), state, t)


def passage_pending(state: WorldState, clearance: float):
    """``(...)`` bool: some robot is within ``clearance`` [m] of an obstacle and closing on it
    (its clearance rate n . (v_i - v_k) < 0, n the surface normal from the obstacle towards the
    robot, v_k the obstacle's velocity there): the formation is still passing an obstacle
    (``SwitchingParams.passage_clearance``)."""
    robots = state.robots
    surf = obstacles.surface_of(state, robots[..., :2])
    rel = dynamics.center_velocity_unchecked(robots)[..., :, None, :] - surf.velocity
    closing = np.einsum("...d,...d->...", surf.normal, rel) < 0.0
    return ((surf.clearance < clearance) & closing).any(axis=(-2, -1))


def loosen_signal(state: WorldState, scenario: Scenario, *,
                  constants: ScenarioConstants | None = None):
    """The switching signal ``(...)`` [1/m] the next looser formation would have (issue 15,
    ``SwitchingParams.predict_loosening``): its slots placed rigidly around the leader's centre
    on the leader path's heading, now and ``loosen_lookahead`` seconds ahead (the leader moved by
    its path velocity, every obstacle by its own), the larger of the two; 0 at level 0. The
    formation loosens only if this, too, is below the loosening threshold, so it does not loosen
    into an obstacle it is still passing (or about to meet)."""
    c = _constants(scenario, constants)
    sw = c.preset.switching
    mode = np.asarray(state.mode)
    robots = state.robots
    _, lv, _ = path_eval(scenario.leader_path, _leader_time(c, state))
    psi = np.arctan2(lv[..., 1], lv[..., 0])
    heading = np.broadcast_to(np.asarray(psi)[..., None], robots.shape[:-1])
    pts = robots[..., :1, :2] + world_offset(heading, c.rigid[np.maximum(mode - 1, 0)])
    out = None
    for T in (0.0, sw.loosen_lookahead):
        clear = obstacles.surface(pts + np.asarray(lv)[..., None, :] * T, state.obstacle_kind,
                                  state.obstacle_shape, state.obstacle_angle,
                                  state.obstacle_positions + state.obstacle_velocities * T,
                                  state.obstacle_velocities).clearance
        sig = obstacle_signal(clear, c.preset.field)
        out = sig if out is None else np.maximum(out, sig)
    if sw.passage_clearance > 0:  # a robot still closing on an obstacle: not passed yet
        out = np.where(passage_pending(state, sw.passage_clearance), np.inf, out)
    return np.where(mode > 0, out, 0.0)


def switch(state: WorldState, new_robots: np.ndarray, scenario: Scenario,
           control_info: ControlInfo | None = None, *,
           constants: ScenarioConstants | None = None) -> SwitchDecision:
    """Phase 4 of :func:`step`: the formation at t + dt (section 7), decided on the switching
    signal at ``state`` (``control_info``'s if given: the same expression on the same values as
    ``field.obstacle_signal``), or by ``scenario.schedule`` when given; where the formation
    changes, the slots (as they are at t + dt under the old formation, on ``new_robots``) are
    re-anchored on the new predecessors so that they are continuous across the switch."""
    c = _constants(scenario, constants)
    robots = state.robots
    batched = robots.ndim == 3
    dt = scenario.dt
    t_new = (state.step_count + 1) * dt
    if control_info is not None:
        signal = _scalar(control_info.switch_signal, batched)
    else:
        signal = _scalar(state_signal(state, robots, c.preset.field), batched)
    forced = None
    if c.schedule_t.size:
        i = np.searchsorted(c.schedule_t, t_new + 1e-9, side="right") - 1
        forced = np.where(i >= 0, c.schedule_mode[np.maximum(i, 0)], c.init_mode)
    _, lv, la = path_eval(scenario.leader_path, _leader_time(c, state))
    rate = _scalar(_blend_clock_rate(c, state,
                                     dynamics.center_velocity_unchecked(robots[..., 0, :]), lv,
                                     la), batched)
    loosen = None
    if c.preset.switching.predict_loosening and forced is None:
        loosen = loosen_signal(state, scenario, constants=c)
    sw, changed = switch_update(_switch_state(state), signal, dt, c.preset.switching,
                                len(scenario.formations), forced, rate, loosen)
    new_mode = sw.mode if batched else int(sw.mode)
    blend_offset = state.blend_offset
    if np.any(changed):
        frame = _slot_frame(c, _reference_time(c, t_new, new_robots), state.mode)
        old_slot = _slot_targets(c, new_robots, state.mode, state.blend_offset,
                                 state.blend_elapsed + dt * rate, frame=frame)[0]
        pi = np.maximum(c.tables.predecessor[new_mode], 0)
        blend_offset = reanchor(old_slot, _rows(new_robots, pi)[..., :2])
        blend_offset[..., 0, :] = 0.0
        if batched:
            blend_offset = np.where(changed[:, None, None], blend_offset, state.blend_offset)
    switched = new_mode != state.mode
    return SwitchDecision(new_mode, _scalar(sw.mode_time, batched), blend_offset,
                          _scalar(sw.blend_elapsed, batched), signal,
                          switched if batched else bool(switched))


def advance(state: WorldState, command, scenario: Scenario,
            control_info: ControlInfo | None = None, *,
            constants: ScenarioConstants | None = None) -> Transition:
    """Phases 1-4 of :func:`step` (actuate, integrate, move obstacles, switch) and the
    neighbour pairs of the new state, as a :class:`Transition`; :func:`report` is phase 5."""
    c = _constants(scenario, constants)
    act = actuate(state, command, scenario)
    new_robots = integrate(state.robots, act.applied, scenario)
    t_new = (state.step_count + 1) * scenario.dt
    obs_pos, obs_vel = move_obstacles(state, t_new, scenario, constants=c)
    dec = switch(state, new_robots, scenario, control_info, constants=c)
    after = WorldState(
        t=t_new, step_count=state.step_count + 1, robots=new_robots, lag=act.lag,
        command=act.command.copy(), applied=act.applied,
        obstacle_positions=obs_pos, obstacle_velocities=obs_vel,
        obstacle_radii=state.obstacle_radii, obstacle_kind=state.obstacle_kind,
        obstacle_shape=state.obstacle_shape, obstacle_angle=state.obstacle_angle,
        obstacle_origin=state.obstacle_origin, obstacle_path=state.obstacle_path,
        mode=dec.mode, mode_time=dec.mode_time, blend_offset=dec.blend_offset,
        blend_elapsed=dec.blend_elapsed, switch_signal=dec.signal,
    )
    return Transition(state, after, act, dec, _pairs_for(c, new_robots, None))


def report(transition: Transition, scenario: Scenario, *,
           constants: ScenarioConstants | None = None) -> StepInfo:
    """Phase 5 of :func:`step`: the :class:`StepInfo` of ``transition``, evaluated at the new
    state (contacts, obstacle clearance, slots and formation error; the actuator flags and
    the switch decision of the earlier phases)."""
    c = _constants(scenario, constants)
    new_state, act, dec = transition.after, transition.actuation, transition.decision
    pos = new_state.robots[..., :2]
    veh = scenario.vehicle
    fp = c.preset.field
    pairs = transition.neighbors
    overlap, near = geometry.robot_contacts(pos, new_state.robots[..., 2], veh.length,
                                            veh.width, pairs)
    clear = geometry.nearest_obstacle_clearance(obstacles.surface_of(new_state, pos).clearance)
    too_close = near < fp.R_R
    obs_hit = clear < fp.R_o
    slot = formation_slots(new_state, scenario, constants=c)
    ferr = np.hypot(pos[..., 0] - slot[..., 0], pos[..., 1] - slot[..., 1])
    rep = act.report
    return StepInfo(
        command=act.command, applied=act.applied, saturated=rep.saturated, lagged=rep.lagged,
        steering_limited=rep.steering_limited, body_overlap=overlap, too_close=too_close,
        obstacle_collision=obs_hit, collision=overlap | too_close | obs_hit,
        nearest_robot_distance=near, nearest_obstacle_clearance=clear, formation_error=ferr,
        slot=slot, mode=dec.mode, switched=dec.switched, switch_signal=dec.signal,
        neighbors=pairs,
    )


def step(state: WorldState, command, scenario: Scenario,
         control_info: ControlInfo | None = None, *,
         constants: ScenarioConstants | None = None) -> tuple[WorldState, StepInfo]:
    """Advance one ``scenario.dt``: the phases :func:`actuate`, :func:`integrate`,
    :func:`move_obstacles`, :func:`switch` (together :func:`advance`) and :func:`report`.

    Args:
        state: the current state.
        command: ``(N, 2)`` [tau1 N, tau2 rad/s] before the actuators (any policy's).
        scenario: the scenario ``state`` was reset with.
        control_info: the :class:`ControlInfo` of ``scripted_command`` at ``state``, if at hand;
            its switching signal is reused (the same expression on the same values as
            ``field.obstacle_signal``, so the result is bit-identical either way).
        constants: :func:`prepare` of ``scenario``, if at hand.

    The actuator chain (eq 13 saturation, eq 15 lag, exact steering limit) is applied, the input
    held over dt with ``scenario.integrator`` (RK4 default), and phi clamped to +-phi_max
    (``actuators.clamp_steering``, removing integrator rounding). The switching signal at ``state``
    decides the formation at t + dt (or ``scenario.schedule`` does, when given).
    """
    c = _constants(scenario, constants)
    tr = advance(state, command, scenario, control_info, constants=c)
    return tr.after, report(tr, scenario, constants=c)


def step_and_command(state: WorldState, command, scenario: Scenario,
                     control_info: ControlInfo | None = None, rng=None, *,
                     constants: ScenarioConstants | None = None
                     ) -> tuple[WorldState, StepInfo, np.ndarray, ControlInfo]:
    """``step`` and then ``scripted_command`` at the new state, in one call: the
    :class:`Transition` of :func:`advance` gives the :func:`report` and the controller the same
    neighbour pairs of the new state (``new_state, sinfo = step(state, command, scenario,
    control_info)`` and ``base, cinfo = scripted_command(new_state, scenario, sinfo.neighbors,
    rng=rng)``, bit for bit). Returns ``(new_state, sinfo, base, cinfo)``."""
    c = _constants(scenario, constants)
    tr = advance(state, command, scenario, control_info, constants=c)
    sinfo = report(tr, scenario, constants=c)
    base, cinfo = scripted_command(tr.after, scenario, tr.neighbors, rng, constants=c)
    return tr.after, sinfo, base, cinfo
