"""The kinematic bicycle against closed forms, highway-env's slip-angle form, its own eq (10),
the paper run, and the Farama checkers."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import carformation_env
from carformation_env import dynamics, integrators, vehicles, world
from carformation_env.params import VehicleParams
from carformation_env.presets import ControllerParams
from carformation_env.scenario import paper_scenario
from carformation_env.vehicles import kinematic_bicycle as kb

BIKE = VehicleParams(model="kinematic_bicycle")
DT = 0.05


def _run(state, control, steps, vehicle=BIKE, deriv=None):
    """RK4 steps of the bicycle (or of ``deriv``) with the control held; (steps + 1, 5)."""
    deriv = deriv or vehicles.get_model(vehicle.model).derivative
    out = [np.asarray(state, dtype=np.float64)]
    for _ in range(steps):
        out.append(integrators.integrate(deriv, out[-1], np.asarray(control, float), DT,
                                         vehicle))
    return np.array(out)


@pytest.mark.parametrize("phi", [0.2, -0.5, 1.0])
def test_constant_steering_is_a_circle_of_radius_l_over_tan_phi(phi):
    """No slip: the rear axle turns on a circle of radius l / tan(phi) about a fixed centre,
    the centre c on one of radius sqrt((l/tan phi)^2 + (l/2)^2), at constant speed."""
    l, u0 = BIKE.wheelbase, 0.5
    s = _run([1.0, -2.0, 0.3, phi, u0], [0.0, 0.0], 400)  # 20 s: several turns
    th = s[:, 2]
    rear = s[:, :2] - 0.5 * l * np.stack((np.cos(th), np.sin(th)), axis=-1)
    R = l / math.tan(phi)
    centre = rear[0] + R * np.array([-math.sin(th[0]), math.cos(th[0])])
    assert np.max(np.abs(np.hypot(*(rear - centre).T) - abs(R))) < 1e-8  # RK4 at dt = 0.05
    assert np.max(np.abs(np.hypot(*(s[:, :2] - centre).T) - math.hypot(R, 0.5 * l))) < 1e-8
    assert np.max(np.abs(s[:, 4] - u0)) < 1e-12
    # the heading turns at u sin(phi) / l
    assert np.max(np.abs(th - (0.3 + u0 * math.sin(phi) / l * DT * np.arange(401)))) < 1e-9


def test_straight_line_constant_acceleration():
    """phi = 0, tau1 held: x = x0 + v0 t + a t^2 / 2 with a = tau1 / M (RK4 is exact on it)."""
    tau1 = 0.6
    s = _run([0.5, 1.0, 0.0, 0.0, 0.2], [tau1, 0.0], 200)
    t = DT * np.arange(201)
    a = tau1 / BIKE.mass
    np.testing.assert_allclose(s[:, 0], 0.5 + 0.2 * t + 0.5 * a * t * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[:, 4], 0.2 + a * t, rtol=0, atol=1e-12)
    assert np.all(s[:, 1] == 1.0) and np.all(s[:, 2] == 0.0)


def test_the_centre_speed_grows_at_tau1_over_m_whatever_the_steering():
    """v_dot = a for the bicycle, while the steering moves (tau2 != 0); the dynamic car under
    the same command does not keep v_dot = tau1 / M (it has inertia)."""
    cmd, steps = [0.3, 0.4], 40  # phi from -0.6 to 0.2 rad
    s = _run([0.0, 0.0, 0.0, -0.6, 0.3], cmd, steps)
    v = kb.center_speed(s)
    np.testing.assert_allclose(v, v[0] + cmd[0] / BIKE.mass * DT * np.arange(steps + 1),
                               rtol=0, atol=1e-9)
    car = _run([0.0, 0.0, 0.0, -0.6, 0.3], cmd, steps, VehicleParams())
    assert np.max(np.abs(kb.center_speed(car) - v)) > 1e-3


def _slip_angle_form(s, c, p):
    """highway-env's / Polack et al.'s kinematic bicycle on [x, y, theta, phi, v], l_r = l/2."""
    th, ph, v = s[..., 2], s[..., 3], s[..., 4]
    beta = np.arctan(0.5 * np.tan(ph))
    return np.stack((v * np.cos(th + beta), v * np.sin(th + beta),
                     v * np.sin(beta) / (0.5 * p.wheelbase), c[..., 1] + 0 * v,
                     c[..., 0] / p.mass + 0 * v), axis=-1)


def test_same_trajectories_as_the_slip_angle_form():
    rng = np.random.default_rng(4)
    ours = np.array([0.0, 0.0, 0.2, 0.1, 0.4])
    theirs = ours.copy()
    theirs[4] = kb.center_speed(ours)
    for _ in range(200):
        c = np.array([rng.uniform(-1, 1), rng.uniform(-0.8, 0.8)])
        c[1] = np.clip(c[1], (-1.0 - ours[3]) / DT, (1.0 - ours[3]) / DT)  # |phi| <= 1 rad
        ours = integrators.integrate(kb.derivative, ours, c, DT, BIKE, substeps=4)
        theirs = integrators.integrate(_slip_angle_form, theirs, c, DT, BIKE, substeps=4)
    assert math.hypot(ours[0], ours[1]) > 0.5  # it went somewhere
    np.testing.assert_allclose(ours[:4], theirs[:4], rtol=0, atol=1e-8)
    assert abs(kb.center_speed(ours) - theirs[4]) < 1e-8


def _states(n, seed):
    rng = np.random.default_rng(seed)
    s = np.empty((n, 5))
    s[:, :2] = rng.uniform(-5, 5, (n, 2))
    s[:, 2] = rng.uniform(-np.pi, np.pi, n)
    s[:, 3] = rng.uniform(-1.0, 1.0, n)
    s[:, 4] = rng.choice([-1, 1], n) * rng.uniform(0.06, 2.0, n)  # |u| > u_min
    return s


def test_linearization_round_trip_command_to_output_acceleration():
    """Eq (11) for the bicycle: its eq (10) command gives x_ddot = V, both through its
    acceleration and through a finite difference of the centre velocity along the derivative."""
    s = _states(2000, 0)
    V = np.random.default_rng(1).normal(0, 2, (2000, 2))
    cmd = kb.linearizing_command(s, V, BIKE, ControllerParams().u_min)
    assert np.max(np.abs(world.measured_acceleration(s, cmd, BIKE) - V)) < 1e-11
    h = 1e-6
    d = kb.derivative(s, cmd, BIKE)
    vel = [dynamics.center_velocity(s + sign * h * d) for sign in (1.0, -1.0)]
    assert np.max(np.abs((vel[0] - vel[1]) / (2 * h) - V)) < 1e-6
    # the controller dispatches on the model; the car's inverse differs on the same V
    from carformation_env.control.tracking import linearizing_command
    assert np.array_equal(linearizing_command(s, V, BIKE, 0.05), cmd)
    car = linearizing_command(s, V, VehicleParams(), 0.05)
    assert np.array_equal(car[:, 1], cmd[:, 1]) and np.max(np.abs(car[:, 0] - cmd[:, 0])) > 0.1


def test_scripted_controller_holds_the_formation_on_the_paper_run():
    """The paper run (obstacles, three formations) with the bicycle: the same switch sequence
    as the car, no collision, every formation error below 5 cm over the last 5 s (measured
    2.2 cm at most, below 5 cm from t = 60.6 s)."""
    sc = paper_scenario(vehicle=BIKE)
    c = world.prepare(sc)
    st = world.reset(sc, np.random.default_rng(0), c)
    cmd, ci = world.scripted_command(st, sc, constants=c)
    n = int(round(sc.duration / sc.dt))
    ferr, modes, collided = [], [], False
    for _ in range(n):
        st, si, cmd, ci = world.step_and_command(st, cmd, sc, ci, constants=c)
        ferr.append(si.formation_error[1:].max())
        modes.append(si.mode)
        collided |= bool(si.collision.any())
    seq = [m for k, m in enumerate(modes) if k == 0 or m != modes[k - 1]]
    assert seq == [0, 1, 2, 1, 0] and not collided
    assert max(ferr[-100:]) < 0.05


@pytest.mark.parametrize("mode", ["residual", "torque", "acceleration"])
def test_parallel_api_with_the_bicycle(mode):
    env = carformation_env.parallel_env(action_mode=mode, max_episode_steps=60,
                                        vehicle={"model": "kinematic_bicycle"}, backend="numpy")
    assert env.scenario.vehicle.model == "kinematic_bicycle"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=100)
