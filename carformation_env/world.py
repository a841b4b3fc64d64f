"""The simulation as three pure functions on a plain-array state.

::

    state = reset(scenario, rng)                          # WorldState
    command, cinfo = scripted_command(state, scenario)   # the paper's controller, (N, 2)
    state, sinfo = step(state, command, scenario, cinfo) # actuators, RK4, obstacles, switching
    state, sinfo, command, cinfo = step_and_command(state, command, scenario, cinfo, rng)
                                                          # both, the shared work done once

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
  parameters (as is the field's 1/M).

``step`` then applies the actuator chain, integrates, moves the obstacles and decides the
formation for the next step from the switching signal (section 7).

**Batches.** Every function also takes a state of B environments of the same scenario: arrays
with one leading batch axis (``robots (B, N, 5)``, ``obstacle_positions (B, K, 2)``...) and
``(B,)`` arrays in place of the scalars (``t``, ``step_count``, ``mode``, ``mode_time``,
``blend_elapsed``, ``switch_signal``). The same physics and control functions run on the
batch, so environment b of a batch equals the single environment bit for bit
(``tests/test_batched.py``); :mod:`carformation_env.batched` stacks single states and resets
selected environments.

**Large formations.** Above :data:`SPARSE_ABOVE` robots per environment, robot-robot pairs are
found once per step by cell lists (:func:`neighbor_pairs`, radius :func:`pair_radius`) and shared
by the potential field (``scripted_command(..., neighbors=...)``) and the collision and
nearest-distance reports, so the cost grows about linearly in N; ``StepInfo.neighbors`` hands the
pairs of the new state to the next ``scripted_command`` (and to the observations).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from carformation_env import actuators, dynamics, geometry, integrators
from carformation_env.control.field import _field_acceleration, obstacle_signal
from carformation_env.control.formations import (
    FormationTable,
    formation_table,
    rigid_offsets,
    stack_tables,
)
from carformation_env.control.paths import path_eval
from carformation_env.control.switching import (
    SwitchState,
    _blend_targets,
    blend_rate,
    reanchor,
    switch_update,
)
from carformation_env.control.tracking import _tracking_command
from carformation_env.neighbors import radius_pairs
from carformation_env.presets import Preset, get_preset
from carformation_env.scenario import Scenario

__all__ = [
    "WorldState",
    "ControlInfo",
    "StepInfo",
    "reset",
    "scripted_command",
    "step",
    "step_and_command",
    "formation_slots",
    "relative_errors",
    "measured_acceleration",
    "sensor_noise",
    "mode_names",
    "neighbor_pairs",
    "pair_radius",
    "SPARSE_ABOVE",
    "NEAREST_SEARCH_RADIUS",
]

_COLUMNS_FROM = 256
"""Entries of an ``(..., N, 2)`` array from which small-axis copies go column by column."""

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
    """``(K,)`` [m], obstacle radii."""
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
    """``(N, 2)`` [m/s^2], Lambda_dd of eq (21) (agents + obstacles, /M)."""
    desired_acc: np.ndarray
    """``(N, 2)`` [m/s^2], total desired acceleration = feedforward_acc + field_acc."""
    V: np.ndarray
    """``(N, 2)`` [m/s^2], the artificial input V of eq (8)."""
    predecessor: np.ndarray
    """``(N,)`` int, predecessor in the current formation (-1 for the leader)."""
    obstacle_force: np.ndarray
    """``(N,)`` [1/m], per robot sum over obstacles of |spring force| / k_po."""
    obstacle_force_sum: float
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
    """``(N,)`` bool, clearance to an obstacle (centre distance - radius) < R_o."""
    collision: np.ndarray
    """``(N,)`` bool, any of the three above."""
    nearest_robot_distance: np.ndarray
    """``(N,)`` [m], centre distance to the nearest other robot."""
    nearest_obstacle_clearance: np.ndarray
    """``(N,)`` [m], clearance to the nearest obstacle (inf without obstacles)."""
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


class _Context(NamedTuple):
    preset: Preset
    tables: FormationTable  # (M, N)
    offsets: np.ndarray  # (M, N, 2), L [cos alpha, sin alpha]; 0 for the leader
    n_modes: int
    schedule_t: np.ndarray
    schedule_mode: np.ndarray
    path_obstacles: tuple  # ((k, PathSpec), ...)
    init_mode: int
    radius: float  # neighbour search radius (pair_radius)
    sparse_field: bool  # the field may use the pairs (finite robot cut-off)


_CTX: dict[int, tuple[Scenario, _Context]] = {}


def _context(scenario: Scenario) -> _Context:
    hit = _CTX.get(id(scenario))
    if hit is not None and hit[0] is scenario:
        return hit[1]
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    preset = get_preset(scenario.preset)
    tables = stack_tables(scenario.formations, scenario.n_robots, preset.formation)
    idx = {nm: i for i, nm in enumerate(scenario.formations)}
    st = np.array([t for t, _ in scenario.schedule], dtype=np.float64)
    sm = np.array([idx[nm] for _, nm in scenario.schedule], dtype=np.intp)
    paths = tuple((k, ob.path) for k, ob in enumerate(scenario.obstacles) if ob.path is not None)
    L = np.where(tables.predecessor < 0, 0.0, tables.distance)
    offs = np.stack((L * np.cos(tables.bearing), L * np.sin(tables.bearing)), axis=-1)
    offs.setflags(write=False)
    fp = preset.field
    veh = scenario.vehicle
    radius = max(NEAREST_SEARCH_RADIUS, geometry.overlap_radius(veh.length, veh.width), fp.R_R,
                 fp.robot_cutoff if math.isfinite(fp.robot_cutoff) else 0.0)
    ctx = _Context(preset, tables, offs, len(scenario.formations), st, sm, paths,
                   scenario.formations.index(scenario.initial_formation), radius,
                   math.isfinite(fp.robot_cutoff))
    if len(_CTX) > 256:
        _CTX.clear()
    if len(_CTX) >= 64:  # bounded: the cache keeps its scenarios alive
        _CTX.clear()
    _CTX[id(scenario)] = (scenario, ctx)
    return ctx


def mode_names(scenario: Scenario) -> tuple[str, ...]:
    """Names of the formation levels, indexed by ``WorldState.mode``."""
    return scenario.formations


def pair_radius(scenario: Scenario, extra: float = 0.0) -> float:
    """[m], radius of the shared neighbour search: at least the robot cut-off of the field (when
    finite), the body diagonal (overlap), :data:`NEAREST_SEARCH_RADIUS` and ``extra``."""
    return max(_context(scenario).radius, float(extra))


def neighbor_pairs(positions, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs ``(i, j)`` of robots of one environment within ``radius``, over the
    flattened ``(..., N)`` robots of ``positions (..., N, 2)`` (cell lists)."""
    p = np.asarray(positions, dtype=np.float64)
    n = p.shape[-2]
    flat = p.reshape(-1, 2)
    groups = None if p.ndim == 2 else np.repeat(np.arange(flat.shape[0] // n), n)
    return radius_pairs(flat, radius, groups=groups)


def _flat_index(idx, n: int):
    """Indices ``(B, N)`` into each environment's N robots, as indices into B * N rows."""
    return idx + (np.arange(idx.shape[0]) * n)[:, None]


def _rows(arr, idx, flat=None):
    """``arr[..., idx, :]`` for ``idx (N,)``, or per environment for ``idx (B, N)`` (``flat``:
    ``_flat_index(idx, N)``, if at hand)."""
    if idx.ndim == 1:
        return arr[..., idx, :]
    if flat is None:
        flat = _flat_index(idx, arr.shape[-2])
    # take(axis=0): the same gather as fancy indexing with the flat indices, much cheaper
    return np.ascontiguousarray(arr).reshape(-1, arr.shape[-1]).take(flat, axis=0)


def _cols(arr, idx, flat=None):
    """``arr[..., idx]`` for ``idx (N,)``, or per environment for ``idx (B, N)`` (``flat``:
    ``_flat_index(idx, N)``, if at hand)."""
    if idx.ndim == 1:
        return arr[..., idx]
    if flat is None:
        flat = _flat_index(idx, arr.shape[-1])
    return np.ascontiguousarray(arr).reshape(-1).take(flat)


def _scalar(x, batched: bool):
    """A Python float of a 0-d result (single environment), else the ``(B,)`` array."""
    return x if batched else float(x)


def _obstacles_at(ctx: _Context, state_like, t):
    vel = state_like.obstacle_velocities.copy()
    const = state_like.obstacle_path < 0
    tt = t if np.ndim(t) == 0 else np.asarray(t)[..., None, None]
    pos = np.where(const[..., None], state_like.obstacle_origin + vel * tt,
                   state_like.obstacle_origin + state_like.obstacle_velocities * 0.0)
    for k, spec in ctx.path_obstacles:
        p, v, _ = path_eval(spec, t)
        pos[..., k, :] = p
        vel[..., k, :] = v
    return pos, vel


_PATHS: dict = {}


def _leader_eval(spec, t):
    """``path_eval(spec, t)`` memoised on (spec, t) (the same t is evaluated up to three times
    per step: the switching rate, the reports' slots, the controller); read-only arrays."""
    if np.ndim(t) == 0:
        key = (id(spec), float(t).hex())
    else:
        ta = np.asarray(t, dtype=np.float64)
        key = (id(spec), ta.shape, ta.tobytes())
    hit = _PATHS.get(key)
    if hit is not None and hit[0] is spec:
        return hit[1]
    out = path_eval(spec, t)
    for a in out:
        a.setflags(write=False)
    if len(_PATHS) >= 16:
        _PATHS.clear()
    _PATHS[key] = (spec, out)
    return out


def _world_offsets(ctx: _Context, robots, mode) -> np.ndarray:
    """The formation's slot offsets from each predecessor, in the world frame, ``(..., N, 2)``."""
    pi = np.maximum(ctx.tables.predecessor[mode], 0)
    th = _cols(robots[..., 2], pi)
    mu = ctx.offsets[mode]
    c, s = np.cos(th), np.sin(th)
    return np.stack((c * mu[:, 0] - s * mu[:, 1], s * mu[:, 0] + c * mu[:, 1]), axis=-1)


def reset(scenario: Scenario, rng: np.random.Generator) -> WorldState:
    """The state at t = 0: robots in the initial formation's slots, moving at the leader's path
    speed with phi = 0, followers perturbed per ``scenario.perturbation``; obstacles placed
    (random ones drawn from ``rng``, never the global RNG)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    ctx = _context(scenario)
    n = scenario.n_robots
    lp, lv, _ = path_eval(scenario.leader_path, 0.0)
    th0 = math.atan2(lv[1], lv[0])
    speed = float(np.hypot(lv[0], lv[1]))
    table0 = formation_table(scenario.initial_formation, n, ctx.preset.formation)
    robots = np.zeros((n, 5))
    robots[:, :2] = lp + rigid_offsets(table0, th0)
    robots[:, 2] = th0
    robots[:, 4] = speed
    pert = scenario.perturbation
    if pert.position > 0:
        robots[1:, :2] += rng.uniform(-pert.position, pert.position, size=(n - 1, 2))
    if pert.heading > 0:
        robots[1:, 2] += rng.uniform(-pert.heading, pert.heading, size=n - 1)
    origin = [ob.position for ob in scenario.obstacles]
    vels = [ob.velocity for ob in scenario.obstacles]
    radii = [ob.radius for ob in scenario.obstacles]
    opath = [k if ob.path is not None else -1 for k, ob in enumerate(scenario.obstacles)]
    ro = scenario.random_obstacles
    if ro is not None:
        for _ in range(ro.count):
            for _attempt in range(1000):
                c = (rng.uniform(ro.region[0], ro.region[1]), rng.uniform(ro.region[2],
                                                                          ro.region[3]))
                r = rng.uniform(*ro.radius_range)
                clear = np.hypot(robots[:, 0] - c[0], robots[:, 1] - c[1]) - r
                if clear.min() >= ro.min_start_clearance:
                    break
            else:
                raise ValueError("random_obstacles: could not place an obstacle with "
                                 f"min_start_clearance={ro.min_start_clearance} in 1000 draws")
            s = rng.uniform(*ro.speed_range)
            a = rng.uniform(0.0, 2.0 * math.pi)
            origin.append(c)
            vels.append((s * math.cos(a), s * math.sin(a)))
            radii.append(r)
            opath.append(-1)
    k = len(origin)
    zero2 = np.zeros((n, 2))
    mode = scenario.formations.index(scenario.initial_formation)
    proto = WorldState(
        t=0.0, step_count=0, robots=robots, lag=actuators.lag_init(zero2),
        command=zero2.copy(), applied=zero2.copy(),
        obstacle_positions=np.asarray(origin, dtype=np.float64).reshape(k, 2),
        obstacle_velocities=np.asarray(vels, dtype=np.float64).reshape(k, 2),
        obstacle_radii=np.asarray(radii, dtype=np.float64).reshape(k),
        obstacle_origin=np.asarray(origin, dtype=np.float64).reshape(k, 2),
        obstacle_path=np.asarray(opath, dtype=np.intp).reshape(k),
        mode=mode, mode_time=0.0, blend_offset=_world_offsets(ctx, robots, mode),
        blend_elapsed=math.inf,
        switch_signal=0.0,
    )
    pos, vel = _obstacles_at(ctx, proto, 0.0)
    signal = float(obstacle_signal(robots[:, :2], pos, proto.obstacle_radii,
                                   ctx.preset.field))
    return proto._replace(obstacle_positions=pos, obstacle_velocities=vel, switch_signal=signal)


def measured_acceleration(robots, applied, vehicle) -> np.ndarray:
    """World-frame centre accelerations ``(..., N, 2)`` of ``robots`` under ``applied``."""
    robots = dynamics.check_array(robots, "robots", dynamics.REDUCED_DIM)
    applied = dynamics.check_array(applied, "applied", dynamics.CONTROL_DIM)
    dynamics.check_batch(robots, applied, "robots", "applied")
    return _measured_acceleration(robots, applied, vehicle)


def _measured_acceleration(robots: np.ndarray, applied: np.ndarray, vehicle, trig=None
                           ) -> np.ndarray:
    """Unchecked kernel of :func:`measured_acceleration` (the world's own float arrays;
    ``trig``: ``dynamics._trig(robots)``, if at hand)."""
    if trig is None:
        trig = dynamics._trig(robots)
    a_t, a_n, _ = dynamics._body_accelerations(robots, applied, vehicle, trig, yaw=False)
    c, s = trig[0], trig[1]
    out = np.empty(a_t.shape + (2,))
    np.subtract(c * a_t, s * a_n, out=out[..., 0])
    np.add(s * a_t, c * a_n, out=out[..., 1])
    return out


def _switch_state(state: WorldState) -> SwitchState:
    return SwitchState(np.asarray(state.mode), np.asarray(state.mode_time), state.blend_offset,
                       np.asarray(state.blend_elapsed))


def _slot_targets(ctx: _Context, robots, mode, blend_offset, blend_elapsed,
                  vel=None, acc=None, rate=1.0, noise=None, trig=None):
    """Slots ``(..., N, 2)``; given vel/acc, ``(slot, desired velocity, desired acceleration,
    measured predecessor (..., N, 7), blend progress q (...) or None)``, the predecessor's
    measurement plus ``noise`` ``(..., N, 7)`` if given (columns as
    ``ControlInfo.measured_predecessor``). ``trig``: ``dynamics._trig(robots)``, if at hand
    (without noise, the predecessors' cos and sin theta are gathered from it: the same
    ``np.cos`` / ``np.sin`` of the same values on the same strided column views)."""
    if robots.ndim == 2:
        # One environment: evaluated as a batch of one and the axis dropped, because numpy
        # scalars take other code paths than arrays (x ** 2 on a float64 scalar calls pow and
        # can differ in the last bit), and a batch must equal its single environments exactly.
        out = _slot_targets(ctx, robots[None], mode, blend_offset[None],
                            np.asarray([blend_elapsed], dtype=np.float64),
                            None if vel is None else vel[None],
                            None if acc is None else acc[None], np.asarray([rate]),
                            None if noise is None else noise[None],
                            None if trig is None else tuple(a[None] for a in trig))
        return out[0] if vel is None else tuple(None if a is None else a[0] for a in out)
    pi = np.maximum(ctx.tables.predecessor[mode], 0)
    flat = _flat_index(pi, robots.shape[-2]) if pi.ndim > 1 else None
    pr = _rows(robots, pi, flat)
    pv = _rows(vel, pi, flat) if vel is not None else np.zeros(pr.shape[:-1] + (2,))
    pa = _rows(acc, pi, flat) if acc is not None else pv
    pp, pth = pr[..., :2], pr[..., 2]
    pred_trig = None
    if noise is not None:  # what the follower measures of its predecessor
        pp = pp + noise[..., 0:2]
        pth = pth + noise[..., 2]
        pv = pv + noise[..., 3:5]
        pa = pa + noise[..., 5:7]
    elif trig is not None:
        pred_trig = (_cols(trig[0], pi, flat), _cols(trig[1], pi, flat))
    slot, vd, ad, q = _blend_targets(pp, pth, pv, pa, blend_offset,
                                     ctx.offsets[mode], blend_elapsed,
                                     ctx.preset.switching.blend_time, rate, pred_trig)
    if vel is None:
        return slot
    if pp.size < _COLUMNS_FROM:
        meas = np.concatenate((pp, pth[..., None], pv, pa), axis=-1)
    else:  # the same copies, column by column (numpy loops over the batch, not over 2 or 3)
        meas = np.empty(pth.shape + (7,))
        for k, col in enumerate((pp[..., 0], pp[..., 1], pth, pv[..., 0], pv[..., 1],
                                 pa[..., 0], pa[..., 1])):
            meas[..., k] = col
    return slot, vd, ad, meas, q


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def sensor_noise(state: WorldState, scenario: Scenario, rng) -> np.ndarray | None:
    """The noise ``(..., N, 7)`` on each follower's measurement of its predecessor (columns as
    ``ControlInfo.measured_predecessor``; zero rows for the leader), or None without noise.

    One ``standard_normal((N, 7))`` draw from ``rng`` per environment, scaled by the stds of
    ``scenario.sensor_noise``; for a batch ``rng`` is a sequence of B generators, environment b
    drawing from ``rng[b]`` (so a batch equals its single environments bit for bit).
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
    follower = _context(scenario).tables.predecessor[state.mode] >= 0
    return z * std * follower[..., None]


def _pairs_for(ctx: _Context, robots, neighbors):
    """The neighbour pairs to use at ``robots`` (None: dense tables)."""
    if robots.shape[-2] <= SPARSE_ABOVE:
        return None
    if neighbors is None:
        neighbors = neighbor_pairs(robots[..., :2], ctx.radius)
    return neighbors


def scripted_command(state: WorldState, scenario: Scenario, neighbors=None, rng=None
                     ) -> tuple[np.ndarray, ControlInfo]:
    """The paper's controller for every robot: command ``(..., N, 2)`` before actuators, and info.

    ``neighbors``: the ``StepInfo.neighbors`` of the step that produced ``state``, if at hand
    (large formations: saves the neighbour search; the result is the same either way).
    ``rng``: the environment's ``np.random.Generator`` (a sequence of B for a batch), from which
    the sensor noise is drawn; required when ``scenario.sensor_noise`` is active (else unused).
    The controller uses ``scenario.assumed_vehicle`` (eq 10, measured accelerations, the field's
    1/M).
    """
    ctx = _context(scenario)
    return _scripted(ctx, state, scenario, neighbors,
                     _controller_targets(ctx, state, scenario, rng))


class _Targets(NamedTuple):
    vel: np.ndarray
    acc: np.ndarray
    slot: np.ndarray
    vd: np.ndarray
    ad: np.ndarray
    meas: np.ndarray
    noisy: bool
    q: np.ndarray | None  # blend progress the slots used (smooth_step of the blend clock)
    table: geometry.PairTable | None = None  # dense robot-robot tables (geometry._pair_table)
    obstacle_dist: geometry.ObstacleTable | None = None  # geometry._obstacle_distances
    trig: tuple | None = None  # dynamics._trig(robots)


def _controller_targets(ctx: _Context, state: WorldState, scenario: Scenario, rng) -> _Targets:
    """The first half of :func:`scripted_command`: measured velocities and accelerations, the
    sensor noise draw, and the slots with their desired velocities and accelerations."""
    robots = state.robots
    batched = robots.ndim == 3
    trig = dynamics._trig(robots)  # taken once here, handed on to the tracking law
    vel = dynamics._center_velocity(robots, trig)
    acc = _measured_acceleration(robots, state.applied, scenario.assumed_vehicle, trig)
    lp, lv, la = _leader_eval(scenario.leader_path, state.t)
    rate = _scalar(blend_rate(vel[..., 0, :], lv, ctx.preset.switching), batched)
    noise = sensor_noise(state, scenario, rng)
    slot, vd, ad, meas, q = _slot_targets(ctx, robots, state.mode, state.blend_offset,
                                          state.blend_elapsed, vel, acc, rate, noise, trig)
    slot[..., 0, :] = lp
    vd[..., 0, :] = lv
    ad[..., 0, :] = la
    return _Targets(vel, acc, slot, vd, ad, meas, noise is not None, q, trig=trig)


def _scripted(ctx: _Context, state: WorldState, scenario: Scenario, neighbors,
              tg: _Targets) -> tuple[np.ndarray, ControlInfo]:
    """The second half of :func:`scripted_command`: the field, eq (8)-(10) and the info."""
    pre = ctx.preset
    veh = scenario.assumed_vehicle
    robots = state.robots
    batched = robots.ndim == 3
    pos = robots[..., :2]
    vel, acc, slot, vd, ad, meas = tg.vel, tg.acc, tg.slot, tg.vd, tg.ad, tg.meas
    pairs = _pairs_for(ctx, robots, neighbors) if ctx.sparse_field else None
    fr = _field_acceleration(pos, vel, state.obstacle_positions, state.obstacle_velocities,
                             state.obstacle_radii, pre.field, veh.mass, pairs, tg.table,
                             tg.obstacle_dist)
    total = ad + fr.acc
    command, V = _tracking_command(robots, slot, vd, total, pre.controller, veh,
                                   dynamics._trig(robots) if tg.trig is None else tg.trig, vel)
    bt = pre.switching.blend_time
    if bt > 0:
        # smooth_step(blend_elapsed / bt)[0], as the slots computed it (the same array values)
        q = tg.q
        blend = q if batched else float(q)
    else:
        blend = np.ones(robots.shape[0]) if batched else 1.0
    info = ControlInfo(
        slot=slot, desired_vel=vd, feedforward_acc=ad, field_acc=fr.acc, desired_acc=total,
        V=V, predecessor=ctx.tables.predecessor[state.mode],
        obstacle_force=fr.obstacle_force,
        obstacle_force_sum=_scalar(fr.obstacle_force_sum, batched),
        velocity=vel, acceleration=acc, blend=blend, command=command,
        measured_predecessor=meas,
    )
    return command, info


def formation_slots(state: WorldState, scenario: Scenario) -> np.ndarray:
    """The (blended) slots ``(..., N, 2)`` at ``state`` (leader row: its path position)."""
    ctx = _context(scenario)
    slot = _slot_targets(ctx, state.robots, state.mode, state.blend_offset, state.blend_elapsed)
    slot[..., 0, :] = _leader_eval(scenario.leader_path, state.t)[0]
    return slot


def relative_errors(state: WorldState, scenario: Scenario, slot=None):
    """Distance and bearing errors ``(N,)``, ``(N,)`` of each follower w.r.t. its predecessor.

    In the predecessor's body frame (current formation's predecessor): measured (L, alpha) of the
    robot minus (L, alpha) of its slot; bearing error wrapped to (-pi, pi]. Row 0 (leader) is 0.
    """
    ctx = _context(scenario)
    if slot is None:
        slot = formation_slots(state, scenario)
    pred = ctx.tables.predecessor[state.mode]
    pi = np.maximum(pred, 0)
    pos = state.robots[..., :2]
    pp = _rows(pos, pi)
    thp = _cols(state.robots[..., 2], pi)
    c, s = np.cos(thp), np.sin(thp)

    def polar(v):
        xb = c * v[..., 0] + s * v[..., 1]
        yb = -s * v[..., 0] + c * v[..., 1]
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


def step(state: WorldState, command, scenario: Scenario,
         control_info: ControlInfo | None = None) -> tuple[WorldState, StepInfo]:
    """Advance one ``scenario.dt``: actuators, integration, obstacles, formation switching.

    Args:
        state: the current state.
        command: ``(N, 2)`` [tau1 N, tau2 rad/s] before the actuators (any policy's).
        scenario: the scenario ``state`` was reset with.
        control_info: the :class:`ControlInfo` of ``scripted_command`` at ``state``, if at hand;
            its switching signal is reused (the result is bit-identical either way).

    The actuator chain (eq 13 saturation, eq 15 lag, exact steering limit) is applied, the input
    held over dt with ``scenario.integrator`` (RK4 default), and phi clamped to +-phi_max
    (``actuators.clamp_steering``, removing integrator rounding). The switching signal at ``state``
    decides the formation at t + dt (or ``scenario.schedule`` does, when given).
    """
    return _step(state, command, scenario, control_info)[:2]


def step_and_command(state: WorldState, command, scenario: Scenario,
                     control_info: ControlInfo | None = None, rng=None
                     ) -> tuple[WorldState, StepInfo, np.ndarray, ControlInfo]:
    """``step`` and then ``scripted_command`` at the new state, in one call, with the work they
    share done once: ``new_state, sinfo = step(state, command, scenario, control_info)`` and
    ``base, cinfo = scripted_command(new_state, scenario, sinfo.neighbors, rng=rng)``, the same
    values bit for bit (the slots of the step's report are the controller's, without sensor
    noise: the same arithmetic on the same inputs; with noise they are computed apart).
    Returns ``(new_state, sinfo, base, cinfo)``."""
    new_state, sinfo, tg = _step(state, command, scenario, control_info, rng, True)
    base, cinfo = _scripted(_context(scenario), new_state, scenario, sinfo.neighbors, tg)
    return new_state, sinfo, base, cinfo


def _step(state: WorldState, command, scenario: Scenario, control_info, rng=None,
          targets: bool = False):
    ctx = _context(scenario)
    robots = state.robots
    batched = robots.ndim == 3
    cmd = _check_command(command, robots.shape[:-1] + (2,))
    dt = scenario.dt
    # ``cmd`` is checked; the lag state and phi are the world's own (finite, float, matching
    # shapes): the unchecked chain, the same arithmetic as ``actuators.actuate``.
    applied, lag, rep = actuators._actuate(cmd, state.lag, robots[..., 3], dt,
                                           scenario.actuator)
    # The state was checked when it was made and ``applied`` comes out of the checked actuator
    # chain: integrate without re-validating (same scheme as ``integrators.step``).
    # The angles' cos and sin the controller and the observation of this state already took
    # (``dynamics._trig``): RK4's first stage and the leader's velocity for the blend rate.
    trig = dynamics._trig(robots)
    if scenario.integrator == "rk4" and scenario.substeps == 1:
        # RK4's first stage at the state.
        k1 = dynamics._reduced_derivative(robots, applied, scenario.vehicle, trig)
        new_robots = integrators._rk4(dynamics._reduced_derivative, robots, applied, dt,
                                      scenario.vehicle, k1)
    else:
        new_robots = integrators.integrate(dynamics._reduced_derivative, robots, applied, dt,
                                           scenario.vehicle, method=scenario.integrator,
                                           substeps=scenario.substeps)
    # (the integrators return a new array: clamped in place)
    new_robots = actuators._clamp_steering(new_robots, scenario.actuator.phi_max,
                                           in_place=new_robots is not robots)
    t_new = (state.step_count + 1) * dt
    # Switching: decided on the signal at the pre-step state.
    if control_info is not None:
        signal = _scalar(control_info.obstacle_force_sum, batched)
    else:
        signal = _scalar(obstacle_signal(robots[..., :2], state.obstacle_positions,
                                         state.obstacle_radii, ctx.preset.field), batched)
    forced = None
    if ctx.schedule_t.size:
        i = np.searchsorted(ctx.schedule_t, t_new + 1e-9, side="right") - 1
        forced = np.where(i >= 0, ctx.schedule_mode[np.maximum(i, 0)], ctx.init_mode)
    rate = _scalar(blend_rate(dynamics._center_velocity(robots[..., 0, :],
                                                        tuple(a[..., 0] for a in trig)),
                              _leader_eval(scenario.leader_path, state.t)[1],
                              ctx.preset.switching), batched)
    sw, changed = switch_update(_switch_state(state), signal, dt, ctx.preset.switching,
                                ctx.n_modes, forced, rate)
    new_mode = sw.mode if batched else int(sw.mode)
    blend_offset = state.blend_offset
    if np.any(changed):
        # Re-anchor the slots (as they are at t + dt under the old formation) on the new
        # predecessors, so that the slots are continuous across the switch.
        old_slot = _slot_targets(ctx, new_robots, state.mode, state.blend_offset,
                                 state.blend_elapsed + dt * rate)
        pi = np.maximum(ctx.tables.predecessor[new_mode], 0)
        blend_offset = reanchor(old_slot, _rows(new_robots, pi)[..., :2])
        blend_offset[..., 0, :] = 0.0
        if batched:
            blend_offset = np.where(changed[:, None, None], blend_offset, state.blend_offset)
    obs_pos, obs_vel = _obstacles_at(ctx, state, t_new)
    new_state = WorldState(
        t=t_new, step_count=state.step_count + 1, robots=new_robots, lag=lag,
        command=cmd.copy(), applied=applied,
        obstacle_positions=obs_pos, obstacle_velocities=obs_vel,
        obstacle_radii=state.obstacle_radii, obstacle_origin=state.obstacle_origin,
        obstacle_path=state.obstacle_path,
        mode=new_mode, mode_time=_scalar(sw.mode_time, batched), blend_offset=blend_offset,
        blend_elapsed=_scalar(sw.blend_elapsed, batched), switch_signal=signal,
    )
    # Reports at the new state.
    pos = new_robots[..., :2]
    th = new_robots[..., 2]
    veh = scenario.vehicle
    fp = ctx.preset.field
    pairs = _pairs_for(ctx, new_robots, None)
    if targets:
        # The distance tables the controller's field takes at this same state, computed once
        # (geometry's and the field's formulas are the same arithmetic).
        table = geometry._pair_table(pos) if pairs is None else None
        overlap, near = geometry._robot_contacts(pos, th, veh.length, veh.width, pairs, table)
        odist = geometry._obstacle_distances(pos, obs_pos, state.obstacle_radii)
        if obs_pos.shape[-2]:  # geometry.nearest_obstacle_clearance
            clear = geometry._nearest_clearance(odist)
        else:
            clear = np.full(pos.shape[:-1], np.inf)
        tg = _controller_targets(ctx, new_state, scenario, rng)._replace(
            table=table, obstacle_dist=odist)
    else:
        overlap, near = geometry.robot_contacts(pos, th, veh.length, veh.width, pairs)
        clear = geometry.nearest_obstacle_clearance(pos, obs_pos, state.obstacle_radii)
        tg = None
    too_close = near < fp.R_R
    obs_hit = clear < fp.R_o
    if tg is not None and not tg.noisy:
        slot = tg.slot.copy()  # formation_slots(new_state): the same arithmetic, done once
    else:
        slot = formation_slots(new_state, scenario)
    ferr = np.hypot(pos[..., 0] - slot[..., 0], pos[..., 1] - slot[..., 1])
    switched = new_mode != state.mode
    info = StepInfo(
        command=cmd, applied=applied, saturated=rep.saturated, lagged=rep.lagged,
        steering_limited=rep.steering_limited, body_overlap=overlap, too_close=too_close,
        obstacle_collision=obs_hit, collision=overlap | too_close | obs_hit,
        nearest_robot_distance=near, nearest_obstacle_clearance=clear, formation_error=ferr,
        slot=slot, mode=new_mode, switched=switched if batched else bool(switched),
        switch_signal=signal, neighbors=pairs,
    )
    return new_state, info, tg
