"""The Python entry of the compiled step: the scenario's constants packed once, and one call that
advances B environments x N robots as ``world.step_and_command`` does."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from carformation_env import world
from carformation_env.compiled import kernel
from carformation_env.compiled.equations import (
    LAG_EXACT,
    LAG_NONE,
    LAG_PAPER,
    PATH_CIRCLE,
    PATH_LINE,
    PATH_POLYLINE,
    PATH_SINUSOID,
)
from carformation_env.control.formations import stack_tables
from carformation_env.control.paths import PathSpec, _compile_polyline
from carformation_env.presets import get_preset
from carformation_env.scenario import Scenario

__all__ = ["CompiledScenario", "prepare", "step_and_command", "PARALLEL_FROM", "CHUNK"]

PARALLEL_FROM = 2048
"""Robots in a call (B x N) from which the step runs on numba's threads (below: one thread, no
thread start-up)."""
CHUNK = 256
"""Robots per parallel work item in one large environment."""

_PATH_KINDS = {"line": PATH_LINE, "sinusoid": PATH_SINUSOID, "circle": PATH_CIRCLE,
               "polyline": PATH_POLYLINE}
_LAG_MODES = {"none": LAG_NONE, "exact": LAG_EXACT, "paper": LAG_PAPER}
_PAR_COLS = 12


class CompiledScenario(NamedTuple):
    """A scenario's constant tables as plain arrays and numbers (:func:`prepare`)."""

    scenario: Scenario
    tables: kernel.Tables
    noise_std: np.ndarray | None
    """``(7,)`` std of the measurement noise (columns of ``ControlInfo.measured_predecessor``),
    None without noise."""


def _path_row(spec: PathSpec) -> np.ndarray:
    row = np.zeros(_PAR_COLS)
    row[0] = _PATH_KINDS[spec.kind]
    row[1:3] = spec.start
    row[3] = math.cos(spec.heading)
    row[4] = math.sin(spec.heading)
    row[5] = spec.speed
    row[6] = spec.amplitude
    row[7] = 2 * math.pi / spec.period
    row[8:10] = spec.center
    row[10] = spec.radius
    row[11] = spec.start_angle
    return row


def prepare(scenario: Scenario) -> CompiledScenario:
    """Pack ``scenario``'s constants (formation tables, paths, parameters) for the kernel.

    Every feature of the numpy world is supported: both presets, every formation (registered
    ones too), path kinds line / sinusoid / circle / polyline for the leader and for obstacles,
    constant-velocity and random obstacles, a formation schedule, every lag mode, RK4 or Euler
    with substeps, ``controller_vehicle`` and ``sensor_noise``. Raises ``TypeError`` for a
    ``scenario`` that is not a :class:`Scenario`.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    pre = get_preset(scenario.preset)
    n = scenario.n_robots
    tab = stack_tables(scenario.formations, n, pre.formation)
    L = np.where(tab.predecessor < 0, 0.0, tab.distance)
    offs = np.ascontiguousarray(np.stack((L * np.cos(tab.bearing), L * np.sin(tab.bearing)),
                                         axis=-1))
    specs = [scenario.leader_path] + [ob.path for ob in scenario.obstacles
                                      if ob.path is not None]
    segs = [_compile_polyline(s.waypoints, s.corner_radius) if s.kind == "polyline"
            else np.zeros((1, 12)) for s in specs]
    n_seg = max(len(s) for s in segs)
    path_seg = np.zeros((len(specs), n_seg, 12))
    for r, s in enumerate(segs):
        path_seg[r, :len(s)] = s
    obs_row, r = [], 1
    for ob in scenario.obstacles:
        obs_row.append(r if ob.path is not None else -1)
        r += ob.path is not None
    if scenario.random_obstacles is not None:
        obs_row += [-1] * scenario.random_obstacles.count
    idx = {nm: i for i, nm in enumerate(scenario.formations)}
    act, veh, cv = scenario.actuator, scenario.vehicle, scenario.assumed_vehicle
    ctl, fp, sw = pre.controller, pre.field, pre.switching
    tf = act.lag_time_constant
    lag_mode = LAG_NONE if tf == 0.0 else _LAG_MODES[act.lag_mode]
    diag = math.hypot(veh.length, veh.width)
    sparse = n > world.SPARSE_ABOVE and math.isfinite(fp.robot_cutoff)
    T = kernel.Tables(
        pred=np.ascontiguousarray(tab.predecessor, dtype=np.int64), offs=offs,
        n_modes=len(scenario.formations),
        init_mode=scenario.formations.index(scenario.initial_formation),
        thresholds=np.asarray(sw.thresholds, dtype=np.float64), hysteresis=float(sw.hysteresis),
        dwell_time=float(sw.dwell_time), blend_time=float(sw.blend_time),
        leader_progress=sw.blend_clock == "leader_progress",
        min_blend_rate=float(sw.min_blend_rate),
        sched_t=np.array([t for t, _ in scenario.schedule], dtype=np.float64),
        sched_mode=np.array([idx[nm] for _, nm in scenario.schedule], dtype=np.int64),
        path_par=np.stack([_path_row(s) for s in specs]), path_seg=path_seg,
        path_nseg=np.array([len(s) for s in segs], dtype=np.int64),
        obs_row=np.array(obs_row, dtype=np.int64),
        dt=float(scenario.dt), lim1=float(act.tau1_max), lim2=float(act.tau2_max),
        phi_max=float(act.phi_max), lag_mode=lag_mode,
        lag_a=math.exp(-scenario.dt / tf) if tf > 0 else 0.0,
        lag_h=scenario.dt / (2.0 * tf) if tf > 0 else 0.0,
        rk4=scenario.integrator == "rk4", substeps=int(scenario.substeps),
        mass=float(veh.mass), inertia=float(veh.inertia), wheelbase=float(veh.wheelbase),
        il2=veh.inertia / veh.wheelbase ** 2, half_length=0.5 * veh.length,
        half_width=0.5 * veh.width, diag=diag,
        c_mass=float(cv.mass), c_inertia=float(cv.inertia), c_wheelbase=float(cv.wheelbase),
        c_il2=cv.inertia / cv.wheelbase ** 2, c_cn=float(cv.c_n),
        k1=float(ctl.k1), k2=float(ctl.k2), k3=float(ctl.k3), k4=float(ctl.k4),
        u_min=float(ctl.u_min), bound=float(ctl.position_error_bound),
        k_p=float(fp.k_p), k_d=float(fp.k_d), R_R=float(fp.R_R),
        robot_cutoff=float(fp.robot_cutoff), k_po=float(fp.k_po), k_do=float(fp.k_do),
        R_o=float(fp.R_o), obstacle_cutoff=float(fp.obstacle_cutoff), delta=float(fp.delta),
        sparse=sparse, cell=max(fp.robot_cutoff, diag) if sparse else 1.0,
    )
    std = None
    if scenario.noisy:
        sn = scenario.sensor_noise
        std = np.array([sn.position, sn.position, sn.heading, sn.velocity, sn.velocity,
                        sn.acceleration, sn.acceleration])
    return CompiledScenario(scenario, T, std)


def _batch(a, batched: bool, dtype=np.float64) -> np.ndarray:
    a = np.asarray(a, dtype=dtype)
    return np.ascontiguousarray(a if batched else a[None])


def _noise(prep: CompiledScenario, rng, B: int, n: int, batched: bool) -> np.ndarray:
    """The measurement noise ``(B, N, 7)``, drawn as ``world.sensor_noise`` draws it: one
    ``standard_normal((N, 7))`` per environment from its own generator; zero leader rows."""
    if rng is None:
        raise ValueError("scenario.sensor_noise is set: pass rng= (the environment's "
                         "np.random.Generator; for a batch, a sequence of one per environment)")
    if batched:
        if isinstance(rng, np.random.Generator) or len(rng) != B:
            raise ValueError(f"rng must be a sequence of {B} generators (one per environment "
                             f"of the batch), got {rng!r}")
        gens = list(rng)
    else:
        gens = [rng]
    for g in gens:
        if not isinstance(g, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(g).__name__}")
    z = np.stack([g.standard_normal((n, 7)) for g in gens]) * prep.noise_std
    z[:, 0] = 0.0
    return z


def _check_state(W: world.WorldState, prep: CompiledScenario):
    if not isinstance(W, world.WorldState):
        raise TypeError(f"state must be a WorldState, got {type(W).__name__}")
    r = np.asarray(W.robots)
    n = prep.scenario.n_robots
    if r.ndim not in (2, 3) or r.shape[-2:] != (n, 5):
        raise ValueError(f"state.robots must have shape (N, 5) or (B, N, 5) with N = {n} (the "
                         f"scenario's n_robots), got {r.shape}")
    k = prep.tables.obs_row.shape[0]
    if np.shape(W.obstacle_radii)[-1] != k:
        raise ValueError(f"state has {np.shape(W.obstacle_radii)[-1]} obstacles, the scenario "
                         f"{k}: was the state reset with another scenario?")
    return r.ndim == 3


def _check_command(command, shape) -> np.ndarray:
    try:
        cmd = np.asarray(command, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"command must be a numeric array of shape {shape}") from None
    if cmd.shape != shape:
        raise ValueError(f"command must have shape {shape}, got {cmd.shape}")
    if not np.isfinite(cmd).all():
        raise ValueError("command must be finite (no NaN or inf)")
    return cmd


def _alloc_outputs(B: int, n: int, k: int) -> kernel.Outputs:
    f2 = [np.empty((B, n, 2)) for _ in range(15)]
    return kernel.Outputs(
        robots=np.empty((B, n, 5)), lag_out=f2[0], lag_in=f2[1], applied=f2[2],
        obs_pos=np.empty((B, k, 2)), obs_vel=np.empty((B, k, 2)),
        mode=np.empty(B, dtype=np.int64), mode_time=np.empty(B), blend_offset=f2[3],
        blend_elapsed=np.empty(B), signal=np.empty(B), switched=np.empty(B, dtype=np.bool_),
        saturated=np.empty((B, n), dtype=np.bool_), lagged=np.empty((B, n), dtype=np.bool_),
        steering_limited=np.empty((B, n), dtype=np.bool_),
        body_overlap=np.empty((B, n), dtype=np.bool_),
        too_close=np.empty((B, n), dtype=np.bool_),
        obstacle_collision=np.empty((B, n), dtype=np.bool_),
        collision=np.empty((B, n), dtype=np.bool_), nearest_robot=np.empty((B, n)),
        nearest_obstacle=np.empty((B, n)), formation_error=np.empty((B, n)), report_slot=f2[4],
        slot=f2[5], desired_vel=f2[6], feedforward_acc=f2[7], field_acc=f2[8],
        desired_acc=f2[9], V=f2[10], obstacle_force=np.empty((B, n)),
        obstacle_force_sum=np.empty(B), velocity=f2[11], acceleration=f2[12],
        blend=np.empty(B), base=f2[13], measured=np.empty((B, n, 7)),
    )


_NO_NOISE = np.zeros((1, 1, 7))


def step_and_command(state: world.WorldState, command, prep: CompiledScenario,
                     control_info: world.ControlInfo | None = None, rng=None
                     ) -> tuple[world.WorldState, world.StepInfo, np.ndarray, world.ControlInfo]:
    """``world.step_and_command`` by the compiled kernel: ``(new_state, sinfo, base, cinfo)``.

    Args:
        state: a single (``robots (N, 5)``) or batched (``(B, N, 5)``) :class:`WorldState`.
        command: ``(..., N, 2)`` [N, rad/s] before the actuators.
        prep: :func:`prepare` of the scenario ``state`` was reset with.
        control_info: the :class:`ControlInfo` at ``state``, if at hand (its switching signal is
            used; without it the signal is computed from ``state``).
        rng: the environment's generator (a sequence of B for a batch), from which the sensor
            noise is drawn (``scenario.sensor_noise`` only), in ``world.sensor_noise``'s order.

    ``StepInfo.neighbors`` is None (the kernel's cell lists stay inside it).
    """
    if not isinstance(prep, CompiledScenario):
        raise TypeError(f"prep must be a CompiledScenario (compiled.prepare(scenario)), got "
                        f"{type(prep).__name__}")
    batched = _check_state(state, prep)
    T = prep.tables
    robots = _batch(state.robots, batched)
    B, n = robots.shape[:2]
    cmd = _check_command(command, robots.shape[:-1] + (2,) if batched else (n, 2))
    obs_pos = _batch(state.obstacle_positions, batched)
    obs_radii = _batch(state.obstacle_radii, batched)
    if control_info is not None:
        signal = _batch(control_info.obstacle_force_sum, batched).reshape(B)
    else:
        signal = np.empty(B)
        kernel.signals(T, robots, obs_pos, obs_radii, signal)
    noisy = prep.noise_std is not None
    S = kernel.Inputs(
        robots=robots, lag_out=_batch(state.lag.output, batched),
        lag_in=_batch(state.lag.previous_input, batched), command=_batch(cmd, batched),
        obs_origin=_batch(state.obstacle_origin, batched),
        obs_vel=_batch(state.obstacle_velocities, batched), obs_radii=obs_radii,
        t=_batch(state.t, batched).reshape(B),
        step_count=_batch(state.step_count, batched, np.int64).reshape(B),
        mode=_batch(state.mode, batched, np.int64).reshape(B),
        mode_time=_batch(state.mode_time, batched).reshape(B),
        blend_offset=_batch(state.blend_offset, batched),
        blend_elapsed=_batch(state.blend_elapsed, batched).reshape(B), signal=signal,
        noise=_noise(prep, rng, B, n, batched) if noisy else _NO_NOISE, noisy=noisy,
    )
    k = obs_radii.shape[1]
    O = _alloc_outputs(B, n, k)
    cells = n if T.sparse else 1
    Wk = kernel.Work(rate=np.empty(B), elapsed=np.empty(B), env=np.empty((B, 10)),
                     trig=np.empty((B, n, 4)), keys=np.empty((B, cells), dtype=np.int64),
                     order=np.empty((B, cells), dtype=np.int64), grid=np.empty((B, 3)))
    if B * n < PARALLEL_FROM:
        kernel.step_serial(T, S, O, Wk)
    elif B == 1:
        kernel.step_env_parallel(T, S, O, Wk, CHUNK)
    else:
        kernel.step_batch_parallel(T, S, O, Wk)
    return _results(state, cmd, prep, O, batched)


def _results(state, cmd, prep, O: kernel.Outputs, batched: bool):
    """The kernel's outputs as ``world``'s NamedTuples (single environments unbatched)."""
    from carformation_env.actuators import LagState

    def arr(a):
        return a if batched else a[0]

    def num(a, cast=float):
        return a if batched else cast(a[0])

    mode = O.mode.astype(np.intp)
    t_new = (np.asarray(state.step_count) + 1) * prep.scenario.dt
    new_state = world.WorldState(
        t=t_new if batched else float(t_new),
        step_count=np.asarray(state.step_count) + 1 if batched else int(state.step_count) + 1,
        robots=arr(O.robots), lag=LagState(arr(O.lag_out), arr(O.lag_in)),
        command=cmd.copy(), applied=arr(O.applied), obstacle_positions=arr(O.obs_pos),
        obstacle_velocities=arr(O.obs_vel), obstacle_radii=state.obstacle_radii,
        obstacle_origin=state.obstacle_origin, obstacle_path=state.obstacle_path,
        mode=num(mode, int), mode_time=num(O.mode_time), blend_offset=arr(O.blend_offset),
        blend_elapsed=num(O.blend_elapsed), switch_signal=num(O.signal),
    )
    sinfo = world.StepInfo(
        command=cmd, applied=arr(O.applied), saturated=arr(O.saturated),
        lagged=arr(O.lagged), steering_limited=arr(O.steering_limited),
        body_overlap=arr(O.body_overlap), too_close=arr(O.too_close),
        obstacle_collision=arr(O.obstacle_collision), collision=arr(O.collision),
        nearest_robot_distance=arr(O.nearest_robot),
        nearest_obstacle_clearance=arr(O.nearest_obstacle),
        formation_error=arr(O.formation_error), slot=arr(O.report_slot),
        mode=num(mode, int), switched=num(O.switched, bool), switch_signal=num(O.signal),
        neighbors=None,
    )
    cinfo = world.ControlInfo(
        slot=arr(O.slot), desired_vel=arr(O.desired_vel),
        feedforward_acc=arr(O.feedforward_acc), field_acc=arr(O.field_acc),
        desired_acc=arr(O.desired_acc), V=arr(O.V),
        predecessor=prep.tables.pred[mode] if batched else prep.tables.pred[int(mode[0])],
        obstacle_force=arr(O.obstacle_force),
        obstacle_force_sum=num(O.obstacle_force_sum), velocity=arr(O.velocity),
        acceleration=arr(O.acceleration), blend=num(O.blend), command=arr(O.base),
        measured_predecessor=arr(O.measured),
    )
    return new_state, sinfo, arr(O.base), cinfo
