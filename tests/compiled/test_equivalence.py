"""The compiled step against the numpy reference, one step at a time from the same state.

Each setup runs the numpy core (``world.step_and_command``) and, at every step, the compiled
step (``compiled.step_and_command``) from the numpy run's state and ControlInfo, so that the
chaos of long chains does not amplify rounding; every field of the new state, of StepInfo and of
ControlInfo, and the scripted command, must agree within ``RTOL`` relative (``ATOL`` absolute
near zero; booleans and integers exactly) at each step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from carformation_env import batched, compiled, world
from carformation_env.control import switching
from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.envs.parallel import make_config
from carformation_env.params import ActuatorParams, VehicleParams
from carformation_env.presets import get_preset
from carformation_env.scenario import (
    ObstacleSpec,
    PerturbationSpec,
    RandomObstacleSpec,
    Scenario,
    SensorNoiseSpec,
    paper_scenario,
)

RTOL = 1e-9
ATOL = 1e-11
"""[units of the field] for values near zero (forces that cancel to rounding, e.g. the field of
two robots at rest in a convoy)."""

_PERTURBED = PerturbationSpec(0.3, 0.17)


def shipped(name: str) -> Scenario:
    return make_config(name).scenario


def _as_float(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def assert_same(c, n, where: str) -> None:
    """Every field of two world NamedTuples (or arrays) within the tolerance."""
    if isinstance(n, tuple):
        assert type(c) is type(n), where
        for name, a, b in zip(n._fields, c, n, strict=True):
            if name == "neighbors":
                continue  # the compiled core keeps its cell lists inside the kernel
            if name == "lag":
                assert_same(np.stack(a), np.stack(b), f"{where}.lag")
                continue
            assert_same(a, b, f"{where}.{name}")
        return
    a, b = np.asarray(c), np.asarray(n)
    assert a.shape == b.shape, f"{where}: shape {a.shape} != {b.shape}"
    if b.dtype == bool or np.issubdtype(b.dtype, np.integer):
        assert np.array_equal(a, b), f"{where}: {a} != {b}"
        return
    np.testing.assert_allclose(_as_float(a), _as_float(b), rtol=RTOL, atol=ATOL, err_msg=where)


def vetoed_loosenings(W, ctl, sc: Scenario) -> int:
    """Environments of ``W`` where ``world.loosen_signal`` (``predict_loosening``) holds back a
    loosening that the switching rule would otherwise make at this step (numpy's rule, with and
    without the predicted signal)."""
    sw = get_preset(sc.preset).switching
    state = switching.SwitchState(np.asarray(W.mode), np.asarray(W.mode_time), W.blend_offset,
                                  np.asarray(W.blend_elapsed))
    args = (state, ctl.switch_signal, sc.dt, sw, len(sc.formations), None, 1.0)
    free = switching.switch_update(*args)[0].mode
    held = switching.switch_update(*args, world.loosen_signal(W, sc))[0].mode
    return int(np.sum(free < held))


def run_lockstep(sc: Scenario, steps: int, *, seeds=(0,), commands=None, reset_at=None,
                 count_vetoes=False):
    """Step numpy and compiled side by side from numpy's states; returns what happened.

    ``seeds``: one environment (a single state) for one seed, a batch for several.
    ``commands(k, base)``: the command of step k (default: the scripted ``base``).
    ``reset_at``: ``{step: [env, ...]}`` partial resets of a batch. ``count_vetoes``: count
    the loosenings the predicted signal held back (:func:`vetoed_loosenings`)."""
    prep = compiled.prepare(sc)
    single = len(seeds) == 1
    rng_n = [np.random.default_rng(s) for s in seeds]
    rng_c = [np.random.default_rng(s) for s in seeds]  # the same draws for the compiled noise
    if single:
        W = world.reset(sc, rng_n[0])
        world.reset(sc, rng_c[0])
    else:
        W = batched.reset(sc, rng_n)
        batched.reset(sc, rng_c)
    arg_n = rng_n[0] if single else rng_n
    arg_c = rng_c[0] if single else rng_c
    base, ctl = world.scripted_command(W, sc, rng=arg_n)
    if sc.noisy:  # the compiled generators draw the reset's noise too, to stay in step
        world.scripted_command(W, sc, rng=arg_c)
    seen = {"switched": 0, "saturated": 0, "collision": 0, "lagged": 0, "limited": 0,
            "vetoed": 0}
    for k in range(steps):
        if reset_at and k in reset_at:
            idx = reset_at[k]
            W = batched.reset_envs(W, sc, rng_n, idx)
            batched.reset_envs(W, sc, rng_c, idx)
            base, ctl = world.scripted_command(W, sc, rng=arg_n)
            if sc.noisy:
                world.scripted_command(W, sc, rng=arg_c)
        cmd = base if commands is None else commands(k, base)
        if count_vetoes:
            seen["vetoed"] += vetoed_loosenings(W, ctl, sc)
        got = compiled.step_and_command(W, cmd, prep, ctl, rng=arg_c)
        W, sinfo, base, ctl = world.step_and_command(W, cmd, sc, ctl, rng=arg_n)
        for what, c, n in zip(("state", "sinfo", "base", "cinfo"), got, (W, sinfo, base, ctl),
                              strict=True):
            assert_same(c, n, f"step {k} {what}")
        seen["switched"] += int(np.sum(sinfo.switched))
        seen["saturated"] += int(np.sum(sinfo.saturated))
        seen["collision"] += int(np.sum(sinfo.collision))
        seen["lagged"] += int(np.sum(sinfo.lagged))
        seen["limited"] += int(np.sum(sinfo.steering_limited))
    return W, seen


def _late_paper() -> Scenario:
    """The paper run started 5 m on (3.4 m before the first obstacle): switching, blends,
    saturation and the steering limit all happen within 200 steps."""
    return paper_scenario(leader_path=PathSpec("line", start=(5.0, 0.0), speed=0.5))


def test_paper_run_through_the_obstacles():
    _, seen = run_lockstep(_late_paper(), 200)
    assert seen["switched"] >= 1 and seen["saturated"] > 0


def test_paper_run_from_the_start():
    run_lockstep(paper_scenario(), 200)


def test_predicted_loosening_holds_the_formation(monkeypatch):
    """``predict_loosening`` (the default preset): a convoy past its dwell and release time on a
    quiet signal (from step 60) would loosen, but the double line's slots placed around the
    leader would meet the obstacle beside its path (``world.loosen_signal``): the prediction
    holds the convoy until the obstacle is behind them, then it loosens once; the kernel's own
    prediction (``kernel.loosen_signal``) decides the same at every step. (The rigid
    prediction alone: ``passage_clearance`` off, it is tested below.)"""
    import dataclasses

    from carformation_env import presets

    sc = paper_scenario(initial_formation="convoy",
                        obstacles=(ObstacleSpec(position=(1.0, 1.2), radius=0.3),))
    pre = get_preset(sc.preset)
    assert pre.switching.predict_loosening
    monkeypatch.setitem(presets.PRESETS, sc.preset, dataclasses.replace(
        pre, switching=dataclasses.replace(pre.switching, passage_clearance=0.0)))
    W, seen = run_lockstep(sc, 250, count_vetoes=True)
    assert seen["vetoed"] >= 100 and seen["switched"] == 1 and W.mode == 1


def test_passage_clearance_holds_the_formation(monkeypatch):
    """``SwitchingParams.passage_clearance`` (deviation 39): a convoy past its dwell and release
    time (from step 60), quiet (the obstacle 3.5 m beside the path, out of every cut-off and of
    the rigid prediction's reach), but its robots closing on the obstacle within the passage
    clearance (5 m here): ``world.passage_pending`` and ``kernel.passage_pending`` hold the
    convoy alike at every step; without the clearance it loosens."""
    import dataclasses

    from carformation_env import presets

    sc = paper_scenario(initial_formation="convoy",
                        obstacles=(ObstacleSpec(position=(4.0, 3.5), radius=0.3),))
    pre = presets.get_preset(sc.preset)
    assert pre.switching.passage_clearance > 0
    wide = dataclasses.replace(pre, switching=dataclasses.replace(pre.switching,
                                                                  passage_clearance=5.0))
    monkeypatch.setitem(presets.PRESETS, sc.preset, wide)
    W, seen = run_lockstep(sc, 120, count_vetoes=True)
    assert seen["vetoed"] >= 40 and seen["switched"] == 0 and W.mode == 2
    off = dataclasses.replace(pre, switching=dataclasses.replace(pre.switching,
                                                                 passage_clearance=0.0))
    monkeypatch.setitem(presets.PRESETS, sc.preset, off)
    _, seen = run_lockstep(sc, 120, count_vetoes=True)
    assert seen["vetoed"] == 0 and seen["switched"] == 1


@pytest.mark.parametrize("mode,tf", [("paper", 0.2), ("exact", 0.3), ("none", 0.1)])
def test_actuator_lag_modes(mode, tf):
    sc = _late_paper().replace(actuator=ActuatorParams(lag_mode=mode, lag_time_constant=tf))
    _, seen = run_lockstep(sc, 200)
    assert (seen["lagged"] > 0) == (mode != "none")


def test_sensor_noise_and_model_mismatch():
    sc = _late_paper().replace(
        vehicle=VehicleParams(mass=7.8, inertia=0.0845), controller_vehicle=VehicleParams(),
        sensor_noise=SensorNoiseSpec(0.02, 0.02, 0.0175, 0.05), perturbation=_PERTURBED)
    run_lockstep(sc, 200, seeds=(3,))


def test_random_moving_obstacles():
    sc = shipped("random_obstacles").replace(
        random_obstacles=RandomObstacleSpec(count=6, region=(2.0, 12.0, -3.0, 3.0),
                                            speed_range=(0.0, 0.3)))
    run_lockstep(sc, 200, seeds=(5,))


def test_crossing_obstacle():
    sc = shipped("crossing")
    run_lockstep(sc.replace(obstacles=(ObstacleSpec((3.0, -2.0), 0.3, (0.0, 0.3)),)), 200)


def test_head_on_obstacle_with_the_lookahead(monkeypatch):
    """An obstacle coming head-on at 0.2 m/s (FieldParams.obstacle_lookahead, deviation 38:
    the spring and the signal on the geometry at closest approach): in lockstep, and the same
    run without the look-ahead differs, so the lockstep went through it."""
    import dataclasses

    from carformation_env import presets

    sc = paper_scenario(obstacles=(ObstacleSpec((4.0, 0.1), 0.3, (-0.2, 0.0)),))
    W, seen = run_lockstep(sc, 200)
    assert seen["switched"] >= 1
    pre = presets.get_preset(sc.preset)
    assert pre.field.obstacle_lookahead > 0
    off = dataclasses.replace(pre, field=dataclasses.replace(pre.field, obstacle_lookahead=0.0))
    monkeypatch.setitem(presets.PRESETS, sc.preset, off)
    U = world.reset(sc, np.random.default_rng(0))
    for _ in range(200):
        U = world.step(U, world.scripted_command(U, sc)[0], sc)[0]
    assert np.abs(U.robots - W.robots).max() > 1e-2


def test_walls_funnel_and_corridor():
    """The rectangle kind (the shipped walls scenario, started 1 m before the funnel so that
    the walls act, switch the formation and push robots within 200 steps)."""
    sc = shipped("walls").replace(leader_path=PathSpec("line", start=(7.0, 0.0), speed=0.5))
    _, seen = run_lockstep(sc, 200)
    assert seen["switched"] >= 1


def test_moving_turned_rectangles_and_circles_mixed():
    """Rectangles turned by several angles, static, at constant velocity and on a path, with
    circles, a robot inside one (negative clearance, the face normals) and random circles."""
    walls = (ObstacleSpec((3.0, 1.6), shape="rectangle", size=(3.0, 0.2), angle=0.4,
                          velocity=(0.05, -0.1)),
             ObstacleSpec(shape="rectangle", size=(1.0, 0.5), angle=-1.2, path=PathSpec(
                 "circle", center=(5.0, 0.0), radius=1.5, speed=0.3)),
             ObstacleSpec((6.0, -1.8), 0.3),
             ObstacleSpec((-1.0, -1.5), shape="rectangle", size=(2.0, 2.0), angle=0.1))
    sc = paper_scenario(obstacles=walls, perturbation=_PERTURBED,
                        random_obstacles=RandomObstacleSpec(count=2, region=(2, 8, -2, 2)))
    _, seen = run_lockstep(sc, 200, seeds=(6, 7))
    assert seen["collision"] > 0  # robots start inside the last one


def test_circle_path():
    W, _ = run_lockstep(shipped("circle"), 200)
    assert W.t == pytest.approx(10.0)


def test_torque_like_arbitrary_commands():
    rng = np.random.default_rng(11)
    sc = paper_scenario(perturbation=_PERTURBED)

    def commands(k, base):
        return rng.uniform(-3.0, 3.0, size=base.shape)  # saturating, steering into the limit

    _, seen = run_lockstep(sc, 200, seeds=(1,), commands=commands)
    assert seen["saturated"] > 0 and seen["limited"] > 0


def test_euler_substeps_schedule_and_paths():
    sc = paper_scenario(
        integrator="euler", substeps=3, perturbation=_PERTURBED,
        leader_path=PathSpec("sinusoid", speed=0.5, amplitude=1.0, period=15.0),
        obstacles=(ObstacleSpec(radius=0.3, path=PathSpec(
            "polyline", speed=0.3, waypoints=((3.0, -3.0), (4.0, 0.0), (2.0, 2.0)))),
            ObstacleSpec(radius=0.3, path=PathSpec("circle", center=(5.0, 0.0), radius=1.0,
                                                   speed=0.2))),
        schedule=((2.0, "double_line"), (5.0, "convoy"), (8.0, "arrowhead")))
    _, seen = run_lockstep(sc, 200, seeds=(2,))
    assert seen["switched"] == 3


def test_forward_guard_on_robots_started_turned_away(monkeypatch):
    """Followers start up to 69 deg off the path's heading at 0.5 m/s: past the heading
    guard's 30 deg, where the forward guard (ControllerParams.forward_guard) floors their
    braking; the same run without it differs, so the lockstep went through the guard."""
    import dataclasses

    from carformation_env import presets

    sc = _late_paper().replace(perturbation=PerturbationSpec(0.3, 1.2))
    W, _ = run_lockstep(sc, 120, seeds=(8,))
    pre = presets.get_preset(sc.preset)
    off = dataclasses.replace(pre, controller=dataclasses.replace(pre.controller,
                                                                  forward_guard=0.0))
    monkeypatch.setitem(presets.PRESETS, sc.preset, off)
    U = world.reset(sc, np.random.default_rng(8))
    for _ in range(120):
        U = world.step(U, world.scripted_command(U, sc)[0], sc)[0]
    assert np.abs(U.robots - W.robots).max() > 1e-3


def test_leader_wait_on_a_circle_blocked_ahead():
    """A 0.5 m obstacle on the 5 m circle 2 m ahead of the leader holds it up: from about 8 s
    on its reference waits for it (ControllerParams.leader_wait, the default preset's 5 s),
    i.e. the nearest-point search and its Newton steps run in both backends."""
    from carformation_env.control.guards import leader_reference_time

    path = PathSpec("circle", center=(0.0, 5.0), radius=5.0, speed=0.4)
    ahead = tuple(float(v) for v in np.asarray(path_eval(path, 5.0)[0]))
    sc = paper_scenario(leader_path=path, obstacles=(ObstacleSpec(ahead, 0.5),),
                        perturbation=_PERTURBED)
    W, _ = run_lockstep(sc, 240, seeds=(5,))
    ctl = get_preset(sc.preset).controller
    t_ref = float(leader_reference_time(path, W.t, W.robots[0, :2], ctl.leader_wait,
                                        ctl.leader_wait_window))
    assert t_ref < W.t - 2.0


def test_paper_literal_preset():
    sc = paper_scenario(preset="paper-literal", perturbation=_PERTURBED)
    run_lockstep(sc, 200, seeds=(4,))


@pytest.mark.parametrize("n", [30, 100])
def test_larger_formations(n):
    sc = Scenario(n_robots=n, formations=("arrowhead", "convoy"), perturbation=_PERTURBED,
                  obstacles=(ObstacleSpec((6.0, 0.5), 0.4),))
    run_lockstep(sc, 200, seeds=(n,))


@pytest.mark.parametrize("threads", [False, True], ids=["serial", "robot_chunks"])
def test_3000_robots_cell_lists(threads, monkeypatch):
    if threads:  # the driver over robot chunks of one environment (prange)
        monkeypatch.setattr(compiled.core, "PARALLEL_FROM", 1)
    sc = Scenario(n_robots=3000, formations=("arrowhead",), perturbation=_PERTURBED,
                  obstacles=(ObstacleSpec((3.0, 0.5), 0.4),))
    run_lockstep(sc, 4, seeds=(7,))


def test_batch_of_8_with_partial_resets():
    sc = paper_scenario(perturbation=PerturbationSpec(0.2, 0.1),
                        random_obstacles=RandomObstacleSpec(count=2, region=(2, 8, -2, 2),
                                                            speed_range=(0.0, 0.3)))
    W, _ = run_lockstep(sc, 200, seeds=tuple(range(8)), reset_at={60: [1, 6], 130: [3]})
    assert W.step_count.tolist() == [200, 140, 200, 70, 200, 200, 140, 200]


def test_batch_noisy_on_threads(monkeypatch):
    monkeypatch.setattr(compiled.core, "BATCH_PARALLEL_FROM", 1)  # prange over environments
    sc = _late_paper().replace(sensor_noise=SensorNoiseSpec(0.02, 0.02, 0.0175, 0.05),
                               perturbation=_PERTURBED)
    run_lockstep(sc, 60, seeds=tuple(range(16)))


def test_same_seed_same_backend_is_bit_identical():
    sc = _late_paper().replace(sensor_noise=SensorNoiseSpec(0.02, 0.02, 0.0175, 0.05),
                               perturbation=_PERTURBED)
    prep = compiled.prepare(sc)

    def run():
        rng = np.random.default_rng(9)
        W = world.reset(sc, rng)
        base, ctl = world.scripted_command(W, sc, rng=rng)
        out = []
        for _ in range(150):
            W, sinfo, base, ctl = compiled.step_and_command(W, base, prep, ctl, rng=rng)
            out.append(np.concatenate((W.robots.ravel(), base.ravel(), sinfo.formation_error)))
        return np.stack(out), W

    a, Wa = run()
    b, Wb = run()
    assert np.array_equal(a, b)
    assert Wa.mode == Wb.mode and math.isfinite(Wa.t)


def _reversed_convoy(n, p):
    """A convoy listed backwards: robot n - 1 follows the leader, robot i < n - 1 follows
    i + 1 (every predecessor has the higher index)."""
    idx = np.arange(n)
    pred = np.where(idx == n - 1, 0, idx + 1)
    pred[0] = -1
    dist = np.where(idx == 0, 0.0, p.convoy_distance)
    return pred, dist, np.where(idx == 0, 0.0, np.pi)


@pytest.mark.parametrize("formation,n", [("convoy", 12), ("test_reversed_convoy", 6)])
def test_blend_slot_angle_slows_a_long_blend(formation, n):
    """SwitchingParams.blend_slot_angle (the default preset's 65 deg): an arrowhead -> convoy
    switch at 1 s (a schedule) slows the blend clock below the leader's progress (the
    chain's last slots would move backwards), in lockstep; also with a formation listed out of
    order, whose chain sums take 5 passes in the kernel (kernel.blend_limit)."""
    from carformation_env.compiled import kernel
    from carformation_env.control.formations import register_formation

    register_formation("test_reversed_convoy", _reversed_convoy, overwrite=True)
    sc = paper_scenario(n_robots=n, obstacles=(), formations=("arrowhead", formation),
                        schedule=((1.0, formation),))
    assert get_preset(sc.preset).switching.blend_slot_angle == 65.0
    if n == 6:
        assert compiled.prepare(sc).par[kernel.P_CHAIN_PASSES] == 5
    W, seen = run_lockstep(sc, 200)
    assert seen["switched"] == 1
    assert W.blend_elapsed < 0.9 * (W.t - 1.0)  # the leader at its path speed: progress 1


def test_paper_literal_has_no_blend_limit():
    """paper-literal (no blend, the limit off): the kernel's limit flag is off and the step is
    the printed one (``test_paper_literal_preset`` runs it in lockstep)."""
    from carformation_env.compiled import kernel

    sc = paper_scenario(preset="paper-literal")
    assert get_preset(sc.preset).switching.blend_slot_angle == math.inf
    assert compiled.prepare(sc).par[kernel.P_BLEND_COT] < 0
