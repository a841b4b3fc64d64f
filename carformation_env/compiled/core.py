"""The Python entry of the compiled step: the scenario's constants packed once, and one call that
advances B environments x N robots as ``world.step_and_command`` does.

One step's kernel arrays are a :class:`StepArrays`, made either by :func:`pack_step` (from a
state's NamedTuples, checked) or by :func:`carry_step` (from the previous step's arrays, for an
environment that steps on from the state it was returned: ``compiled.entry.Workspace``); the
drivers' argument list is :func:`kernel_args`, the results' NamedTuples :func:`results`."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from carformation_env import world
from carformation_env.actuators import LagState
from carformation_env.compiled import kernel
from carformation_env.compiled.equations import (
    LAG_EXACT,
    LAG_NONE,
    LAG_PAPER,
    PATH_CIRCLE,
    PATH_LINE,
    PATH_POLYLINE,
    PATH_SINUSOID,
    VEHICLE_KINDS,
)
from carformation_env.control.formations import chain_sums, frame_lags, stack_tables
from carformation_env.control.paths import PathSpec, compile_polyline
from carformation_env.dynamics import check_array
from carformation_env.presets import get_preset
from carformation_env.scenario import Scenario

__all__ = ["CompiledScenario", "StepArrays", "prepare", "step_and_command", "kernel_args",
           "pack_step", "carry_step", "carry_inputs", "run_step", "results", "kernel_array",
           "cell_slots", "PARALLEL_FROM", "BATCH_PARALLEL_FROM", "CHUNK", "driver"]

PARALLEL_FROM = 16384
"""Robots of one environment (B = 1) from which its step runs on numba's threads over robot
chunks (below: one thread). On the shared 2-core development machine the chunks paid off at
N = 10,000 (1.45x) but not at N = 1,000; ``numba.set_num_threads`` sets how many threads."""
BATCH_PARALLEL_FROM = 112
"""Robots of a batch (B x N, B > 1) from which its environments run on numba's threads
(``prange`` over environments; below: one thread). Measured on the 2-core development machine
(the fastest of many interleaved windows, pipeline drivers alone, 7 robots): two threads ran
1.9x-2.3x the serial rate from B = 16 (112 robots) to B = 4,096."""
CHUNK = 256
"""Robots per parallel work item in one large environment."""

_PATH_KINDS = {"line": PATH_LINE, "sinusoid": PATH_SINUSOID, "circle": PATH_CIRCLE,
               "polyline": PATH_POLYLINE}
_LAG_MODES = {"none": LAG_NONE, "exact": LAG_EXACT, "paper": LAG_PAPER}
_PAR_COLS = 12


class CompiledScenario(NamedTuple):
    """A scenario's constant tables as plain arrays (:func:`prepare`)."""

    scenario: Scenario
    par: np.ndarray
    """The scalars, at the indices ``kernel.P_*``."""
    tables: tuple
    """(pred (M, N) int64, offs (M, N, 3) (mu, and formations.frame_lags), thresholds,
    schedule times, schedule modes, path rows (P, 12), polyline segments (P, S, 12), segment
    counts (P,), obstacle path rows (K,), rigid offsets (M, N, 2)): the formations, the
    switching schedule, the paths (row 0: the leader's), and each formation's slots relative
    to the leader with every robot on heading 0 (``world.ScenarioConstants.rigid``, for the
    looser formation's predicted signal, ``kernel.loosen_signal``)."""
    noise_std: np.ndarray | None
    """``(7,)`` std of the measurement noise (columns of ``ControlInfo.measured_predecessor``),
    None without noise."""
    sparse: bool
    """Neighbours from cell lists (N > ``world.SPARSE_ABOVE`` and a finite robot cut-off)."""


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


def _vehicle_kind(vehicle, name: str) -> int:
    """The kernel's kind code of ``vehicle.model``, or ``ValueError`` naming the model."""
    if vehicle.model not in VEHICLE_KINDS:
        raise ValueError(f"scenario.{name}.model {vehicle.model!r}: the compiled backend runs "
                         f"the vehicle models {list(VEHICLE_KINDS)}; pass backend='numpy'")
    return VEHICLE_KINDS[vehicle.model]


def prepare(scenario: Scenario) -> CompiledScenario:
    """Pack ``scenario``'s constants (formation tables, paths, parameters) for the kernel.

    Every feature of the numpy world is supported: the vehicle models of
    ``equations.VEHICLE_KINDS`` (another ``VehicleParams.model`` is a ``ValueError`` saying to
    pass backend="numpy"), both presets, every formation (registered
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
    offs = np.ascontiguousarray(np.stack((L * np.cos(tab.bearing), L * np.sin(tab.bearing),
                                          frame_lags(tab)), axis=-1))
    specs = [scenario.leader_path] + [ob.path for ob in scenario.obstacles
                                      if ob.path is not None]
    segs = [compile_polyline(s.waypoints, s.corner_radius) if s.kind == "polyline"
            else np.zeros((1, 12)) for s in specs]
    n_seg = max(len(s) for s in segs)
    path_seg = np.zeros((len(specs), n_seg, 12))
    for r, s in enumerate(segs):
        path_seg[r, :len(s)] = s
    obs_row, r = [], 1  # obstacle k's path row, or -1 (constant velocity, random ones too)
    for ob in scenario.obstacles:
        obs_row.append(r if ob.path is not None else -1)
        r += ob.path is not None
    if scenario.random_obstacles is not None:
        obs_row += [-1] * scenario.random_obstacles.count
    idx = {nm: i for i, nm in enumerate(scenario.formations)}
    act, veh, cv = scenario.actuator, scenario.vehicle, scenario.assumed_vehicle
    kinds = [_vehicle_kind(v, nm) for v, nm in ((veh, "vehicle"),
                                                 (cv, "assumed_vehicle"))]
    ctl, fp, sw = pre.controller, pre.field, pre.switching
    tf = act.lag_time_constant
    lag_mode = LAG_NONE if tf == 0.0 else _LAG_MODES[act.lag_mode]
    diag = math.hypot(veh.length, veh.width)
    sparse = n > world.SPARSE_ABOVE and math.isfinite(fp.robot_cutoff)
    par = np.zeros(kernel.N_PAR)
    K = kernel
    for i, v in ((K.P_DT, scenario.dt), (K.P_LIM1, act.tau1_max), (K.P_LIM2, act.tau2_max),
                 (K.P_PHI_MAX, act.phi_max), (K.P_LAG_MODE, lag_mode),
                 (K.P_LAG_A, math.exp(-scenario.dt / tf) if tf > 0 else 0.0),
                 (K.P_LAG_H, scenario.dt / (2.0 * tf) if tf > 0 else 0.0),
                 (K.P_RK4, scenario.integrator == "rk4"), (K.P_SUBSTEPS, scenario.substeps),
                 (K.P_MASS, veh.mass), (K.P_IL2, veh.inertia / veh.wheelbase ** 2),
                 (K.P_WHEELBASE, veh.wheelbase), (K.P_HALF_LENGTH, 0.5 * veh.length),
                 (K.P_HALF_WIDTH, 0.5 * veh.width), (K.P_DIAG, diag),
                 (K.P_C_MASS, cv.mass), (K.P_C_INERTIA, cv.inertia),
                 (K.P_C_WHEELBASE, cv.wheelbase), (K.P_C_IL2, cv.inertia / cv.wheelbase ** 2),
                 (K.P_C_CN, cv.c_n), (K.P_K1, ctl.k1), (K.P_K2, ctl.k2), (K.P_K3, ctl.k3),
                 (K.P_K4, ctl.k4), (K.P_U_MIN, ctl.u_min), (K.P_BOUND, ctl.position_error_bound),
                 (K.P_K_P, fp.k_p), (K.P_K_D, fp.k_d), (K.P_R_R, fp.R_R),
                 (K.P_ROBOT_CUTOFF, fp.robot_cutoff), (K.P_K_PO, fp.k_po), (K.P_K_DO, fp.k_do),
                 (K.P_R_O, fp.R_o), (K.P_OBSTACLE_CUTOFF, fp.obstacle_cutoff),
                 (K.P_DELTA, fp.delta), (K.P_N_MODES, len(scenario.formations)),
                 (K.P_INIT_MODE, scenario.formations.index(scenario.initial_formation)),
                 (K.P_HYSTERESIS, sw.hysteresis), (K.P_DWELL, sw.dwell_time),
                 (K.P_BLEND_TIME, sw.blend_time),
                 (K.P_LEADER_PROGRESS, sw.blend_clock == "leader_progress"),
                 (K.P_MIN_RATE, sw.min_blend_rate), (K.P_SPARSE, sparse),
                 (K.P_CELL, max(fp.robot_cutoff, diag) if sparse else 1.0),
                 (K.P_KIND, kinds[0]), (K.P_C_KIND, kinds[1]),
                 (K.P_GUARD, math.radians(ctl.heading_guard)),
                 (K.P_GUARD_WIDTH, math.radians(ctl.heading_guard_width)),
                 (K.P_GUARD_LOOKAHEAD, ctl.heading_guard_lookahead),
                 (K.P_FORWARD, ctl.forward_guard),
                 (K.P_PATH_RATE, ctl.path_rate_feedforward),
                 (K.P_PATH_WINDOW, ctl.path_rate_window), (K.P_SWIRL, fp.obstacle_swirl),
                 (K.P_RELEASE, sw.release_time), (K.P_PREDICT, sw.predict_loosening),
                 (K.P_LOOKAHEAD, sw.loosen_lookahead), (K.P_LEADER_WAIT, ctl.leader_wait),
                 (K.P_WAIT_WINDOW, ctl.leader_wait_window),
                 (K.P_OBS_LOOKAHEAD, fp.obstacle_lookahead),
                 (K.P_PASSAGE, sw.passage_clearance),
                 (K.P_BLEND_COT, 1.0 / np.tan(np.radians(sw.blend_slot_angle))
                  if math.isfinite(sw.blend_slot_angle) else -1.0),
                 (K.P_CHAIN_PASSES, _chain_passes(tab.predecessor)),
                 (K.P_BLEND_TURN, np.radians(sw.blend_limit_turn)),
                 (K.P_SLOT_FRAME, pre.formation.slot_frame_path)):
        par[i] = float(v)
    # Every table a fresh, writable C array: numba compiles one specialization per argument
    # type, and a read-only array (formations' cached tables are) is another type, so a
    # read-only table here would compile every driver twice (about a minute each).
    tables = (
        np.array(tab.predecessor, dtype=np.int64, order="C"), offs,
        np.asarray(sw.thresholds, dtype=np.float64),
        np.array([t for t, _ in scenario.schedule], dtype=np.float64),
        np.array([idx[nm] for _, nm in scenario.schedule], dtype=np.int64),
        np.stack([_path_row(s) for s in specs]), path_seg,
        np.array([len(s) for s in segs], dtype=np.int64), np.array(obs_row, dtype=np.int64),
        np.array(world.prepare(scenario).rigid, order="C"),  # (a writable copy)
    )
    std = None
    if scenario.noisy:
        sn = scenario.sensor_noise
        std = np.array([sn.position, sn.position, sn.heading, sn.velocity, sn.velocity,
                        sn.acceleration, sn.acceleration])
    return CompiledScenario(scenario, par, tables, std, sparse)


def _chain_passes(predecessor) -> int:
    """Passes over the robots in index order that ``kernel.blend_limit``'s chain sums need:
    1 plus the most links along any chain whose predecessor has the higher index (0 for the
    built-in formations)."""
    pred = np.asarray(predecessor)
    later = (pred > np.arange(pred.shape[-1])).astype(np.float64)[..., None]
    return 1 + int(round(float(chain_sums(later, pred).max(initial=0.0))))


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


def _check_state(W: world.WorldState, prep: CompiledScenario) -> bool:
    """True for a batched state; raises naming ``state`` for one that does not fit ``prep``."""
    if not isinstance(W, world.WorldState):
        raise TypeError(f"state must be a WorldState, got {type(W).__name__}")
    r = np.asarray(W.robots)
    n = prep.scenario.n_robots
    if r.ndim not in (2, 3) or r.shape[-2:] != (n, 5):
        raise ValueError(f"state.robots must have shape (N, 5) or (B, N, 5) with N = {n} (the "
                         f"scenario's n_robots), got {r.shape}")
    k = prep.tables[_OBS_ROW].shape[0]
    if np.shape(W.obstacle_radii)[-1] != k:
        raise ValueError(f"state has {np.shape(W.obstacle_radii)[-1]} obstacles, the scenario "
                         f"{k}: was the state reset with another scenario?")
    return r.ndim == 3


def _check_command(command, shape) -> np.ndarray:
    """``command`` as a float array of ``shape``; ``ValueError`` naming it otherwise."""
    cmd = check_array(command, "command", 2)
    if cmd.shape != shape:
        raise ValueError(f"command must have shape {shape}, got {cmd.shape}")
    return cmd


_NO_NOISE = np.zeros((1, 1, 7))
_PATHS = slice(5, 8)  # prep.tables' path rows, polyline segments, segment counts
_OBS_ROW = 8
"""Position of the obstacles' path rows among ``CompiledScenario.tables``."""


def kernel_array(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a writable C-contiguous array of ``dtype`` (a copy only where it is not one):
    numba compiles a driver once per argument type, and a read-only or strided array is
    another type (another minute of compile on a cold cache)."""
    out = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()


class StepArrays(NamedTuple):
    """One world step's arrays: the drivers' arguments after the scenario's ``par`` and tables
    (:func:`kernel_args`), ``(B, ...)`` rows of ``kernel``'s named columns. The kernel reads
    the inputs (it writes none of them but the command columns of ``rin``, which the env
    pipeline's action part fills) and writes the outputs; :func:`pack_step` makes them from a
    state's NamedTuples, :func:`carry_step` from the previous step's arrays."""

    robots: np.ndarray
    """``(B, N, 5)`` the state stepped from."""
    rin: np.ndarray
    """``(B, N, N_IN)`` the lag's output and input, the command, the blend offset."""
    noise: np.ndarray
    """``(B, N, 7)`` the measurement noise (``(1, 1, 7)`` zeros without)."""
    noisy: bool
    obs_in: np.ndarray
    """``(B, K, N_OBS_IN)`` the obstacles' origin, velocity, geometry and centre."""
    env_in: np.ndarray
    """``(B, N_ENV_IN)`` time, step, mode, mode time, blend time, switching signal, the
    leader's reference time (``kernel.reference_times``)."""
    robots_out: np.ndarray
    rf: np.ndarray
    rb: np.ndarray
    obs_out: np.ndarray
    env_out: np.ndarray
    keys: np.ndarray
    order: np.ndarray
    starts: np.ndarray
    """(outputs: the new robots, the per-robot float and flag rows, the obstacles' centres and
    velocities, the per-environment row, the cell lists: ``(B, N)`` cell keys and robots by
    slot, ``(B, S + 1)`` the cell-start table of :func:`cell_slots` S slots,
    ``kernel.build_cells``)"""


def kernel_args(prep: CompiledScenario, arrays: StepArrays) -> tuple:
    """The world step drivers' arguments (``kernel.env_step``'s without b): the scenario's
    scalars and tables, then ``arrays``."""
    return (prep.par, *prep.tables, *arrays)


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

    The arrays returned are views into a few buffers allocated by this call (rows of named
    columns; the next call allocates its own). ``StepInfo.neighbors`` is None (the kernel's
    cell lists stay inside it).
    """
    batched, cmd, arrays = pack_step(state, command, prep, control_info, rng)
    run_step(kernel_args(prep, arrays))
    return results(state, cmd, prep, arrays, batched)


def driver(B: int, n: int) -> str:
    """The driver of a call of B environments x n robots: ``"serial"``, ``"batch"`` (threads
    over environments, from :data:`BATCH_PARALLEL_FROM` robots) or ``"chunks"`` (one
    environment on threads over robot chunks, from :data:`PARALLEL_FROM` robots)."""
    if B > 1:
        return "batch" if B * n >= BATCH_PARALLEL_FROM else "serial"
    return "chunks" if n >= PARALLEL_FROM else "serial"


def run_step(args: tuple) -> None:
    """The world step's driver for ``args`` (:func:`kernel_args`), by :func:`driver`."""
    B, n = args[kernel.ROBOTS_ARG].shape[:2]
    how = driver(B, n)
    if how == "serial":
        kernel.step_serial(*args)
    elif how == "chunks":
        kernel.step_env_parallel(*args, CHUNK)
    else:
        kernel.step_batch_parallel(*args)


def cell_slots(n: int) -> int:
    """Slots of the cell-start table of n robots: the power of two >= 2 n (``kernel.cell_slot``
    hashes a cell to one; at most half of them hold robots)."""
    return 1 << max(1, (2 * n - 1).bit_length())


def _outputs(B: int, n: int, k: int) -> tuple:
    """Fresh output arrays of one step (robots_out, rf, rb, obs_out, env_out)."""
    K = kernel
    return (np.empty((B, n, 5)), np.empty((B, n, K.N_RF)),
            np.empty((B, n, K.N_RB), dtype=np.bool_), np.empty((B, k, 4)),
            np.empty((B, K.N_ENV)))


def _cell_scratch(prep: CompiledScenario, B: int, n: int) -> tuple:
    """The cell lists' scratch of one step (keys, order, starts)."""
    cells, slots = (n, cell_slots(n)) if prep.sparse else (1, 1)
    return (np.empty((B, cells), dtype=np.int64), np.empty((B, cells), dtype=np.int64),
            np.empty((B, slots + 1), dtype=np.int64))


def pack_step(state: world.WorldState, command, prep: CompiledScenario,
              control_info: world.ControlInfo | None = None, rng=None
              ) -> tuple[bool, np.ndarray, StepArrays]:
    """The kernel's inputs, packed from ``state``'s NamedTuples, and fresh output buffers for
    one step (:func:`step_and_command`'s arguments, checked): ``(batched, command (B, N, 2) or
    (N, 2), arrays)``."""
    if not isinstance(prep, CompiledScenario):
        raise TypeError(f"prep must be a CompiledScenario (compiled.prepare(scenario)), got "
                        f"{type(prep).__name__}")
    batched = _check_state(state, prep)
    K = kernel
    robots = kernel_array(state.robots)
    if not batched:
        robots = robots[None]
    B, n = robots.shape[:2]
    cmd = _check_command(command, (B, n, 2) if batched else (n, 2))
    radii = np.asarray(state.obstacle_radii, dtype=np.float64)
    k = radii.shape[-1]
    lag = state.lag
    rin = np.concatenate((lag.output, lag.previous_input, cmd, state.blend_offset), axis=-1)
    ang = np.asarray(state.obstacle_angle, dtype=np.float64)[..., None]
    obs_in = np.concatenate((state.obstacle_origin, state.obstacle_velocities,
                             np.asarray(state.obstacle_kind, dtype=np.float64)[..., None],
                             state.obstacle_shape, np.cos(ang), np.sin(ang),
                             state.obstacle_positions), axis=-1)
    if batched:
        env_in = np.stack((state.t, state.step_count, state.mode, state.mode_time,
                           state.blend_elapsed, state.switch_signal, state.t),
                          axis=-1).astype(np.float64, copy=False)
    else:
        rin, obs_in = rin[None], obs_in[None]
        env_in = np.array([[state.t, state.step_count, state.mode, state.mode_time,
                            state.blend_elapsed, 0.0, state.t]])
    if control_info is not None:
        env_in[:, K.V_SIGNAL] = control_info.switch_signal
    else:
        signal = np.empty(B)
        K.signals(prep.par, robots, np.reshape(obs_in, (B, k, K.N_OBS_IN)), signal)
        env_in[:, K.V_SIGNAL] = signal
    K.reference_times(prep.par, *prep.tables[_PATHS], robots, env_in)
    noisy = prep.noise_std is not None
    noise = _noise(prep, rng, B, n, batched) if noisy else _NO_NOISE
    arrays = StepArrays(robots, np.ascontiguousarray(rin), noise, noisy,
                        np.ascontiguousarray(obs_in), env_in, *_outputs(B, n, k),
                        *_cell_scratch(prep, B, n))
    return batched, cmd, arrays


@njit(cache=True, error_model="numpy")
def carry_inputs(rf, obs_out, env_out, obs_in_prev, env_in_prev, dt, rin, obs_in, env_in):
    """The next step's ``rin``, ``obs_in`` and ``env_in`` from a step's outputs (``rf``,
    ``obs_out``, ``env_out``) and inputs (``*_prev``), as :func:`pack_step` packs them from the
    state and ``ControlInfo`` :func:`results` makes of those outputs: the lag's output and
    input, the command (the scripted one at the new state; the env pipeline's action part
    overwrites the agents' rows), the blend offset; the obstacles' geometry, their new
    velocities and centres; the step count and t = step dt, the mode, its time, the blend time
    and the signal (``ControlInfo.switch_signal``), the leader's reference time (the one
    ``kernel.env_targets`` found at the new state, as :func:`pack_step`'s
    ``kernel.reference_times`` finds it at that state)."""
    K = kernel
    for b in range(rf.shape[0]):
        for i in range(rf.shape[1]):
            rin[b, i, K.I_LAG_OUT] = rf[b, i, K.R_LAG_OUT]
            rin[b, i, K.I_LAG_OUT + 1] = rf[b, i, K.R_LAG_OUT + 1]
            rin[b, i, K.I_LAG_IN] = rf[b, i, K.R_LAG_IN]
            rin[b, i, K.I_LAG_IN + 1] = rf[b, i, K.R_LAG_IN + 1]
            rin[b, i, K.I_COMMAND] = rf[b, i, K.R_BASE]
            rin[b, i, K.I_COMMAND + 1] = rf[b, i, K.R_BASE + 1]
            rin[b, i, K.I_OFFSET] = rf[b, i, K.R_OFFSET]
            rin[b, i, K.I_OFFSET + 1] = rf[b, i, K.R_OFFSET + 1]
        for k in range(obs_in.shape[1]):
            for c in range(K.N_OBS_IN):
                obs_in[b, k, c] = obs_in_prev[b, k, c]
            obs_in[b, k, K.O_VEL] = obs_out[b, k, 2]
            obs_in[b, k, K.O_VEL + 1] = obs_out[b, k, 3]
            obs_in[b, k, K.O_POS] = obs_out[b, k, 0]
            obs_in[b, k, K.O_POS + 1] = obs_out[b, k, 1]
        step = env_in_prev[b, K.V_STEP] + 1.0
        env_in[b, K.V_T] = step * dt
        env_in[b, K.V_STEP] = step
        env_in[b, K.V_MODE] = env_out[b, K.E_MODE]
        env_in[b, K.V_MODE_TIME] = env_out[b, K.E_MODE_TIME]
        env_in[b, K.V_ELAPSED] = env_out[b, K.E_ELAPSED]
        env_in[b, K.V_SIGNAL] = env_out[b, K.E_FSUM]
        env_in[b, K.V_T_REF] = env_out[b, K.E_T_REF]


def carry_step(prev: StepArrays, prep: CompiledScenario, rng, batched: bool) -> StepArrays:
    """The arrays of the step after the one that wrote ``prev``'s outputs, without packing the
    NamedTuples :func:`results` made of them: the inputs copied from ``prev``'s outputs by
    :func:`carry_inputs` (``robots`` is ``prev.robots_out`` itself: the kernel only reads it;
    ``obs_in`` and ``env_in`` are written over ``prev``'s, which no result views; ``rin`` is
    fresh, ``StepInfo.command`` views it), the sensor noise drawn, ``prev``'s cell-list
    scratch, fresh outputs. The same arrays as :func:`pack_step` of that state with its
    scripted command and ``ControlInfo`` (``tests/compiled/test_entry.py``)."""
    B, n = prev.robots_out.shape[:2]
    rin, obs_in, env_in = np.empty_like(prev.rin), prev.obs_in, prev.env_in
    carry_inputs(prev.rf, prev.obs_out, prev.env_out, obs_in, env_in,
                 prep.par[kernel.P_DT], rin, obs_in, env_in)
    noise = _noise(prep, rng, B, n, batched) if prev.noisy else _NO_NOISE
    return StepArrays(prev.robots_out, rin, noise, prev.noisy, obs_in, env_in,
                      *_outputs(B, n, obs_in.shape[1]), prev.keys, prev.order,
                      prev.starts)


def results(state: world.WorldState, cmd, prep: CompiledScenario, arrays: StepArrays,
            batched: bool, saturated=None):
    """The kernel's outputs as ``world``'s NamedTuples ``(new_state, sinfo, base, cinfo)``,
    views into ``arrays`` (single environments unbatched); ``state`` the world stepped from
    (its obstacle geometry is passed on), ``cmd`` the command's view, ``saturated`` the
    ``StepInfo.saturated`` flags to report if not the actuator chain's (the env pipeline's,
    merged with its residual base's)."""
    K = kernel
    robots_out, rf, rb, ob = arrays.robots_out, arrays.rf, arrays.rb, arrays.obs_out
    e = arrays.env_out
    if batched:
        e = e.T  # (N_ENV, B): one row per output
        mode = e[K.E_MODE].astype(np.intp)
        step = state.step_count + 1
        t, mode_time, elapsed, signal = step * prep.scenario.dt, e[K.E_MODE_TIME], \
            e[K.E_ELAPSED], e[K.E_SIGNAL]
        switched, fsum, blend = e[K.E_SWITCHED] != 0, e[K.E_FSUM], e[K.E_BLEND]
        f = rf.transpose(2, 0, 1)  # (N_RF, B, N): rows of the named columns
        g = rb.transpose(2, 0, 1)
    else:
        e = e[0].tolist()  # Python floats
        mode = int(e[K.E_MODE])
        step = int(state.step_count) + 1
        t = step * prep.scenario.dt
        mode_time, elapsed, signal = e[K.E_MODE_TIME], e[K.E_ELAPSED], e[K.E_SIGNAL]
        switched, fsum, blend = e[K.E_SWITCHED] != 0, e[K.E_FSUM], e[K.E_BLEND]
        rf, robots_out, ob = rf[0], robots_out[0], ob[0]
        f = rf.T  # (N_RF, N)
        g = rb[0].T
    applied = rf[..., K.R_APPLIED:K.R_APPLIED + 2]
    new_state = world.WorldState(
        t=t, step_count=step, robots=robots_out,
        lag=LagState(rf[..., K.R_LAG_OUT:K.R_LAG_OUT + 2], rf[..., K.R_LAG_IN:K.R_LAG_IN + 2]),
        command=cmd.copy(), applied=applied, obstacle_positions=ob[..., 0:2],
        obstacle_velocities=ob[..., 2:4], obstacle_radii=state.obstacle_radii,
        obstacle_kind=state.obstacle_kind, obstacle_shape=state.obstacle_shape,
        obstacle_angle=state.obstacle_angle, obstacle_origin=state.obstacle_origin,
        obstacle_path=state.obstacle_path, mode=mode, mode_time=mode_time,
        blend_offset=rf[..., K.R_OFFSET:K.R_OFFSET + 2], blend_elapsed=elapsed,
        switch_signal=signal)
    sinfo = world.StepInfo(
        command=cmd, applied=applied, saturated=g[K.F_SAT] if saturated is None else saturated,
        lagged=g[K.F_LAGGED], steering_limited=g[K.F_LIMITED], body_overlap=g[K.F_OVERLAP],
        too_close=g[K.F_CLOSE],
        obstacle_collision=g[K.F_OBSTACLE], collision=g[K.F_COLLISION],
        nearest_robot_distance=f[K.R_NEAR], nearest_obstacle_clearance=f[K.R_CLEAR],
        formation_error=f[K.R_FERR], slot=rf[..., K.R_RSLOT:K.R_RSLOT + 2], mode=mode,
        switched=switched, switch_signal=signal, neighbors=None)
    base = rf[..., K.R_BASE:K.R_BASE + 2]
    cinfo = world.ControlInfo(
        slot=rf[..., K.R_SLOT:K.R_SLOT + 2], desired_vel=rf[..., K.R_VD:K.R_VD + 2],
        feedforward_acc=rf[..., K.R_AFF:K.R_AFF + 2], field_acc=rf[..., K.R_FIELD:K.R_FIELD + 2],
        desired_acc=rf[..., K.R_ADES:K.R_ADES + 2], V=rf[..., K.R_V:K.R_V + 2],
        predecessor=prep.tables[0][mode], obstacle_force=f[K.R_OFORCE],
        switch_signal=fsum, velocity=rf[..., K.R_VEL:K.R_VEL + 2],
        acceleration=rf[..., K.R_ACC:K.R_ACC + 2], blend=blend, command=base,
        measured_predecessor=rf[..., K.R_MEAS:K.R_MEAS + 7])
    return new_state, sinfo, base, cinfo
