"""The vehicle-model seam: one name selects the dynamics, eq (10) and the measured acceleration;
the default is the paper's dynamic car, unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env import actuators, dynamics, integrators, vehicles, world
from carformation_env.params import VehicleParams
from carformation_env.presets import ControllerParams
from carformation_env.scenario import Scenario, paper_scenario
from carformation_env.vehicles import dynamic_car


def test_default_is_the_dynamic_car():
    assert VehicleParams().model == vehicles.VEHICLE_MODELS[0] == "dynamic_car"
    assert vehicles.get_model("dynamic_car").derivative is dynamics.reduced_derivative_unchecked


@pytest.mark.parametrize("bad", ["rigid", "", None])
def test_unknown_model_names_the_allowed_ones(bad):
    with pytest.raises(ValueError, match="dynamic_car"):
        vehicles.get_model(bad)
    if isinstance(bad, str):
        with pytest.raises(ValueError, match=r"Scenario\.vehicle\.model.*dynamic_car"):
            Scenario(vehicle=VehicleParams(model=bad))
        with pytest.raises(ValueError, match=r"Scenario\.controller_vehicle\.model"):
            Scenario(controller_vehicle=VehicleParams(model=bad))
        with pytest.raises(ValueError, match="dynamic_car"):
            integrators.step(np.zeros(5), np.zeros(2), 0.05, VehicleParams(model=bad))
    else:
        with pytest.raises(ValueError, match=r"VehicleParams\.model"):
            VehicleParams(model=bad)


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    s = np.empty((n, 5))
    s[:, :2] = rng.uniform(-5, 5, (n, 2))
    s[:, 2] = rng.uniform(-np.pi, np.pi, n)
    s[:, 3] = rng.uniform(-1.0, 1.0, n)
    s[:, 4] = rng.choice([-1, 1], n) * rng.uniform(0.0, 2.0, n)
    return s


def test_dynamic_car_is_spec_section_3_bit_for_bit():
    """The seam's dynamic car computes eq (10) in the closed form of spec section 3 with the
    same operations (so the default runs are bit-identical to before the seam)."""
    vp, u_min = VehicleParams(), ControllerParams().u_min
    s = _states(500)
    V = np.random.default_rng(1).normal(0, 2, (500, 2))
    ct, st, cp, sp = np.cos(s[:, 2]), np.sin(s[:, 2]), np.cos(s[:, 3]), np.sin(s[:, 3])
    u = s[:, 4]
    xd, yd = u * (cp * ct - 0.5 * sp * st), u * (cp * st + 0.5 * sp * ct)
    thd = u * sp / vp.wheelbase
    ax, ay = V[:, 0] + yd * thd, V[:, 1] - xd * thd
    w_t, w_n = ct * ax + st * ay, -st * ax + ct * ay
    u_reg = np.where(u >= 0.0, np.maximum(u, u_min), np.minimum(u, -u_min))
    expected = np.stack((vp.mass * cp * w_t + 2.0 * vp.c_n * sp * w_n,
                         (2.0 * cp * w_n - sp * w_t) / u_reg), axis=-1)
    assert np.array_equal(dynamic_car.linearizing_command(s, V, vp, u_min), expected)
    a_t, a_n, _ = dynamics.body_accelerations(s, expected, vp)
    acc = np.stack((ct * a_t - st * a_n, st * a_t + ct * a_n), axis=-1)
    assert np.array_equal(world.measured_acceleration(s, expected, vp), acc)


def test_world_step_integrates_the_dynamics_module_by_default():
    sc = paper_scenario()
    st = world.reset(sc, np.random.default_rng(0))
    cmd, ci = world.scripted_command(st, sc)
    new, info = world.step(st, cmd, sc, ci)
    ref = integrators.integrate(dynamics.reduced_derivative_unchecked, st.robots, info.applied,
                                sc.dt, sc.vehicle)
    assert np.array_equal(new.robots, actuators.clamp_steering(ref, sc.actuator.phi_max))


def test_the_registry_entry_is_what_the_world_uses(monkeypatch):
    """Selecting a model is one name: a registered model whose derivative is zero freezes the
    robots (and its eq (10) and acceleration are the ones the controller reports)."""
    car = vehicles.get_model("dynamic_car")
    frozen = vehicles.VehicleModel(
        "frozen", lambda s, c, p: np.zeros(np.broadcast_shapes(s.shape, c.shape[:-1] + (5,))),
        lambda s, V, p, u_min, tr=None, vel=None: np.full(V.shape, 0.25),
        lambda s, a, p, tr=None: np.full(s.shape[:-1] + (2,), 7.0), "test")
    monkeypatch.setitem(vehicles.MODELS, "frozen", frozen)
    sc = paper_scenario(vehicle=VehicleParams(model="frozen"))
    st = world.reset(sc, np.random.default_rng(0))
    cmd, ci = world.scripted_command(st, sc)
    assert np.all(cmd == 0.25) and np.all(ci.acceleration == 7.0)
    new, _ = world.step(st, cmd, sc, ci)
    assert np.array_equal(new.robots[:, :3], st.robots[:, :3])
    assert car is vehicles.get_model("dynamic_car")


def test_the_model_round_trips_through_the_scenario_mapping():
    """A YAML/JSON scenario selects the model by name (``vehicle: {model: ...}``)."""
    sc = paper_scenario(vehicle=VehicleParams(model="kinematic_bicycle"),
                        controller_vehicle=VehicleParams())
    d = sc.to_dict()
    assert d["vehicle"]["model"] == "kinematic_bicycle"
    assert d["controller_vehicle"]["model"] == "dynamic_car"
    assert Scenario.from_dict(d) == sc
    d["vehicle"]["model"] = "bicycle"
    with pytest.raises(ValueError, match="kinematic_bicycle"):
        Scenario.from_dict(d)
