"""world.reset / scripted_command / step: API, validation, determinism, pickling."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from carformation_env import world
from carformation_env.control.paths import PathSpec
from carformation_env.scenario import ObstacleSpec, PerturbationSpec, Scenario, paper_scenario


def _run(sc, seed, steps, pass_info=True):
    st = world.reset(sc, np.random.default_rng(seed))
    traj = []
    for _ in range(steps):
        cmd, ci = world.scripted_command(st, sc)
        st, si = world.step(st, cmd, sc, ci if pass_info else None)
        traj.append(st.robots.copy())
    return st, np.array(traj)


def test_reset_starts_in_formation_at_path_speed():
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    assert st.robots.shape == (7, 5) and st.t == 0.0 and st.mode == 0
    assert np.allclose(st.robots[:, 4], 0.5) and np.allclose(st.robots[:, 2:4], 0.0)
    slot = world.formation_slots(st, sc)
    assert np.allclose(slot, st.robots[:, :2], atol=1e-12)
    # Arrowhead: robot 6 is 3 x 1.6 m behind-right of the leader at 225 deg.
    assert np.allclose(st.robots[6, :2], 4.8 * np.array([np.cos(1.25 * np.pi),
                                                         np.sin(1.25 * np.pi)]))


def test_same_seed_bit_identical_and_info_reuse_changes_nothing():
    sc = paper_scenario(perturbation=PerturbationSpec(0.2, 0.1), duration=5.0)
    _, a = _run(sc, 3, 60)
    _, b = _run(sc, 3, 60)
    _, c = _run(sc, 3, 60, pass_info=False)
    _, d = _run(sc, 4, 60)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert not np.array_equal(a, d)


def test_state_pickles_and_deepcopies_and_continues_identically():
    sc = paper_scenario()
    st, _ = _run(sc, 0, 10)
    for clone in (pickle.loads(pickle.dumps(st)), copy.deepcopy(st)):
        x, y = st, clone
        for _ in range(20):
            x, _ = world.step(x, world.scripted_command(x, sc)[0], sc)
            y, _ = world.step(y, world.scripted_command(y, sc)[0], sc)
        assert np.array_equal(x.robots, y.robots)


def test_step_info_and_control_info_shapes():
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    cmd, ci = world.scripted_command(st, sc)
    assert cmd.shape == (7, 2)
    for name in ("slot", "desired_vel", "desired_acc", "field_acc", "V", "velocity"):
        assert getattr(ci, name).shape == (7, 2), name
    assert ci.predecessor.tolist() == [-1, 0, 0, 1, 2, 3, 4]
    st2, si = world.step(st, cmd, sc, ci)
    assert st2.t == pytest.approx(0.05) and st2.step_count == 1
    for name in ("saturated", "steering_limited", "body_overlap", "collision",
                 "formation_error", "nearest_robot_distance", "nearest_obstacle_clearance"):
        assert getattr(si, name).shape == (7,), name
    assert not si.collision.any()
    assert np.allclose(si.nearest_robot_distance[5:], 1.6, atol=0.01)


@pytest.mark.parametrize("bad", [np.zeros((6, 2)), np.zeros((7, 3)), np.zeros(14)])
def test_command_shape_errors_name_the_argument(bad):
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    with pytest.raises(ValueError, match="command"):
        world.step(st, bad, sc)


def test_nan_command_error_names_robot():
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    cmd = np.zeros((7, 2))
    cmd[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"command.*\[3\]"):
        world.step(st, cmd, sc)


def test_actuator_chain_limits_applied_command():
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    cmd = np.tile([5.0, 0.5], (7, 1))
    _, si = world.step(st, cmd, sc)
    assert si.saturated.all()
    assert np.all(np.abs(si.applied) <= 1.0 + 1e-12)
    assert np.array_equal(si.command, cmd)


def test_obstacles_move_static_constant_velocity_and_path():
    circ = PathSpec("circle", center=(0.0, 5.0), radius=1.0, speed=0.5)
    sc = Scenario(obstacles=(ObstacleSpec((3, 3), 0.2), ObstacleSpec((5, 5), 0.2, (0.0, -0.3)),
                             ObstacleSpec(radius=0.2, path=circ)), duration=2.0)
    st = world.reset(sc, np.random.default_rng(0))
    for _ in range(20):
        st, _ = world.step(st, np.zeros((7, 2)), sc)
    assert np.allclose(st.obstacle_positions[0], (3, 3))
    assert np.allclose(st.obstacle_positions[1], (5, 5 - 0.3 * 1.0))
    ang = -np.pi / 2 + 0.5 * 1.0
    assert np.allclose(st.obstacle_positions[2], (np.cos(ang), 5 + np.sin(ang)))


def test_collision_flags():
    sc = Scenario(n_robots=2, formations=("convoy",), initial_formation="convoy",
                  obstacles=(ObstacleSpec((0.0, -0.2), 0.05),))
    st = world.reset(sc, np.random.default_rng(0))
    robots = st.robots.copy()
    robots[1, :2] = (0.25, 0.05)  # bodies overlap, centres 0.255 m apart (> R_R)
    st = st._replace(robots=robots)
    _, si = world.step(st, np.zeros((2, 2)), sc)
    assert si.body_overlap.all() and not si.too_close.any()
    assert si.collision.all()
    assert si.nearest_obstacle_clearance[0] < 0.2 and si.obstacle_collision[0]


def _same(a, b):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and (a == b or (a != a and b != b))


@pytest.mark.parametrize("batch", [False, True])
@pytest.mark.parametrize("noise", [False, True])
def test_step_and_command_equals_step_then_scripted_command(batch, noise):
    from carformation_env import batched
    from carformation_env.scenario import SensorNoiseSpec

    kw = {"perturbation": PerturbationSpec(0.2, 0.1), "duration": 10.0}
    if noise:
        kw["sensor_noise"] = SensorNoiseSpec(0.02, 0.02, 0.0175, 0.05)
    sc = paper_scenario(**kw)

    def rngs():
        return [np.random.default_rng(s) for s in (5, 6)] if batch else np.random.default_rng(5)

    ra, rb = rngs(), rngs()
    if batch:
        st = batched.stack([world.reset(sc, np.random.default_rng(s)) for s in (1, 2)])
    else:
        st = world.reset(sc, np.random.default_rng(1))
    cmd, ci = world.scripted_command(st, sc, rng=ra)
    world.scripted_command(st, sc, rng=rb)
    a = b = st
    ca = cb = ci
    drive = np.random.default_rng(0)
    for _ in range(80):
        c = cmd + drive.normal(0.0, 0.3, cmd.shape)
        a, sa = world.step(a, c, sc, ca)
        cmd_a, ca = world.scripted_command(a, sc, sa.neighbors, rng=ra)
        b, sb, cmd_b, cb = world.step_and_command(b, c, sc, cb, rng=rb)
        assert _same(tuple(a), tuple(b)) and _same(tuple(sa), tuple(sb))
        assert _same(cmd_a, cmd_b) and _same(tuple(ca), tuple(cb))
        assert not np.shares_memory(sb.slot, cb.slot)
        cmd = cmd_a


@pytest.mark.parametrize("batch", [False, True])
def test_step_is_its_five_phases_composed(batch):
    """actuate -> integrate -> move_obstacles -> switch (one WorldState) -> report gives what
    step gives, bit for bit, over a run that saturates the actuators and switches formation."""
    from carformation_env import batched

    sc = paper_scenario(perturbation=PerturbationSpec(0.2, 0.1), duration=16.0)
    if batch:
        st = batched.stack([world.reset(sc, np.random.default_rng(s)) for s in (1, 2)])
    else:
        st = world.reset(sc, np.random.default_rng(1))
    drive = np.random.default_rng(0)
    saturated = switched = False
    for k in range(int(sc.duration / sc.dt)):
        cmd, ci = world.scripted_command(st, sc)
        if k % 5 == 0:  # now and then beyond the actuator limits
            cmd = cmd * (1.0 + drive.uniform(0.0, 3.0, cmd.shape))
        ci = ci if k % 2 else None  # the switch phase with and without the controller's signal
        new, si = world.step(st, cmd, sc, ci)
        act = world.actuate(st, cmd, sc)
        robots = world.integrate(st.robots, act.applied, sc)
        t = (st.step_count + 1) * sc.dt
        pos, vel = world.move_obstacles(st, t, sc)
        dec = world.switch(st, robots, sc, ci)
        # the obstacles' geometry (radii, shapes, paths) carried over from st unchanged
        after = st._replace(
            t=t, step_count=st.step_count + 1, robots=robots, lag=act.lag,
            command=act.command, applied=act.applied, obstacle_positions=pos,
            obstacle_velocities=vel, mode=dec.mode,
            mode_time=dec.mode_time, blend_offset=dec.blend_offset,
            blend_elapsed=dec.blend_elapsed, switch_signal=dec.signal)
        assert _same(tuple(after), tuple(new))
        tr = world.Transition(st, after, act, dec, si.neighbors)
        assert _same(tuple(world.report(tr, sc)), tuple(si))
        assert _same(tuple(world.advance(st, cmd, sc, ci)), tuple(tr))
        saturated |= bool(np.any(act.report.saturated))
        switched |= bool(np.any(dec.switched))
        st = new
    assert saturated and switched


def test_actuate_phase_checks_the_command():
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    with pytest.raises(ValueError, match="shape"):
        world.actuate(st, np.zeros((6, 2)), sc)
    bad = np.zeros((7, 2))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"finite.*\[3\]"):
        world.actuate(st, bad, sc)


def test_prepared_constants_give_the_same_run_and_belong_to_their_scenario():
    sc = paper_scenario(perturbation=PerturbationSpec(0.2, 0.1), duration=5.0)
    const = world.prepare(sc)
    a = world.reset(sc, np.random.default_rng(3))
    b = world.reset(sc, np.random.default_rng(3), const)
    for _ in range(30):
        a, _, _, _ = world.step_and_command(a, world.scripted_command(a, sc)[0], sc)
        cmd, ci = world.scripted_command(b, sc, constants=const)
        b, _ = world.step(b, cmd, sc, ci, constants=const)
    assert np.array_equal(a.robots, b.robots)
    assert world.prepare(paper_scenario(perturbation=PerturbationSpec(0.2, 0.1), duration=5.0)
                         ).scenario == sc  # an equal scenario's constants are accepted
    with pytest.raises(ValueError, match="another scenario"):
        world.step(b, cmd, paper_scenario(), constants=const)
    with pytest.raises(TypeError, match="ScenarioConstants"):
        world.scripted_command(b, sc, constants=object())


@pytest.mark.parametrize("w", [0.0, 0.5, 1.0])
def test_slot_frame_turns_from_the_predecessor_towards_the_path(monkeypatch, w):
    """``FormationParams.slot_frame_path`` w (deviation 42): robot 1's slot is
    p_0 + R(theta_0 + w (psi - theta_0)) mu, psi the straight path's heading; the measured
    heading theta_0 of its predecessor (the leader) turned 40 deg off the path."""
    import dataclasses

    from carformation_env import presets
    from carformation_env.control.formations import body_offsets, world_offset

    pre = presets.get_preset()
    monkeypatch.setitem(presets.PRESETS, pre.name, dataclasses.replace(
        pre, formation=dataclasses.replace(pre.formation, slot_frame_path=w)))
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    c = world.prepare(sc)
    v = np.asarray(world.path_eval(sc.leader_path, 0.0)[1])
    psi = float(np.arctan2(v[1], v[0]))
    robots = st.robots.copy()
    robots[0, 2] = psi + np.radians(40.0)
    st = st._replace(robots=robots)
    slot = world.formation_slots(st, sc, constants=c)
    mu = body_offsets(c.tables)[st.mode, 1]
    want = robots[0, :2] + world_offset(robots[0, 2] + w * (psi - robots[0, 2]), mu)
    np.testing.assert_allclose(slot[1], want, atol=1e-12)
