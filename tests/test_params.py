"""Tests of carformation_env.params: Table 1 defaults, validation, immutability."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carformation_env.params import ActuatorParams, VehicleParams, replace_checked


def test_vehicle_defaults_are_table1():
    p = VehicleParams()
    assert (p.mass, p.inertia, p.length, p.width) == (6.0, 0.065, 0.3, 0.2)
    # erratum 1: the wheelbase defaults to d = 0.3 m, and I = M (d^2 + w^2) / 12 for that plate
    assert p.wheelbase == 0.3
    assert math.isclose(p.mass * (p.length**2 + p.width**2) / 12.0, p.inertia, rel_tol=1e-12)
    assert math.isclose(p.c_n, 6.0 / 4 + 0.065 / 0.09, rel_tol=1e-15)
    assert VehicleParams(wheelbase=0.6).wheelbase == 0.6  # the literal eq (1) reading


def test_actuator_defaults_are_table1_and_spec():
    a = ActuatorParams()
    assert (a.tau1_max, a.tau2_max) == (1.0, 1.0) == a.limits
    assert math.isclose(math.degrees(a.phi_max), 60.0, rel_tol=1e-15)
    assert a.steering_damping == 0.5
    assert a.lag_time_constant == 0.1 and a.lag_mode == "exact"


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        VehicleParams().mass = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        ActuatorParams().phi_max = 1.0


@pytest.mark.parametrize("field", ["mass", "inertia", "wheelbase", "length", "width"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_impossible_vehicle_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf"VehicleParams\.{field} must be finite and > 0"):
        VehicleParams(**{field: value})


@pytest.mark.parametrize("field", ["mass", "wheelbase"])
@pytest.mark.parametrize("value", ["6", None, True])
def test_non_numbers_name_the_field(field, value):
    with pytest.raises(TypeError, match=rf"VehicleParams\.{field} must be a real number"):
        VehicleParams(**{field: value})


@pytest.mark.parametrize("field", ["tau1_max", "tau2_max", "phi_max", "steering_damping"])
@pytest.mark.parametrize("value", [0.0, -0.5, math.nan, math.inf])
def test_impossible_actuator_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf"ActuatorParams\.{field}"):
        ActuatorParams(**{field: value})


@pytest.mark.parametrize("phi_max", [math.pi / 2, math.radians(90.0), 2.0, 10.0])
def test_phi_max_at_or_beyond_90_degrees_is_rejected(phi_max):
    with pytest.raises(ValueError, match=r"ActuatorParams\.phi_max must be < pi/2"):
        ActuatorParams(phi_max=phi_max)


def test_phi_max_just_below_90_degrees_is_allowed():
    assert ActuatorParams(phi_max=math.nextafter(math.pi / 2, 0.0)).phi_max < math.pi / 2


@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf])
def test_negative_lag_time_constant_is_rejected(value):
    with pytest.raises(ValueError, match=r"ActuatorParams\.lag_time_constant"):
        ActuatorParams(lag_time_constant=value)
    assert ActuatorParams(lag_time_constant=0.0).lag_time_constant == 0.0  # 0 = no lag


@pytest.mark.parametrize("mode", ["Exact", "trapezoid", "", None])
def test_unknown_lag_mode_names_lag_mode(mode):
    with pytest.raises(ValueError, match=r"ActuatorParams\.lag_mode must be one of"):
        ActuatorParams(lag_mode=mode)


def test_replace_checked_rejects_unknown_fields_and_revalidates():
    p = VehicleParams()
    with pytest.raises(TypeError, match=r"unknown VehicleParams field\(s\) \['masss'\]"):
        replace_checked(p, masss=5.0)
    with pytest.raises(ValueError, match=r"VehicleParams\.mass"):
        replace_checked(p, mass=-1.0)
    q = replace_checked(p, wheelbase=0.6)
    assert q.wheelbase == 0.6 and q.mass == p.mass and p.wheelbase == 0.3
    with pytest.raises(TypeError, match="unknown ActuatorParams field"):
        replace_checked(ActuatorParams(), lag="exact")


def test_unknown_constructor_keyword_is_an_error():
    with pytest.raises(TypeError, match="wheel_base"):
        VehicleParams(wheel_base=0.3)


@settings(deadline=None, max_examples=100)
@given(mass=st.floats(1e-3, 1e3), inertia=st.floats(1e-4, 1e2), wheelbase=st.floats(1e-2, 10.0),
       tau1=st.floats(1e-3, 1e3), tau2=st.floats(1e-3, 1e3),
       phi_max=st.floats(1e-3, math.nextafter(math.pi / 2, 0.0)))
def test_any_valid_values_construct_and_round_trip(mass, inertia, wheelbase, tau1, tau2, phi_max):
    v = VehicleParams(mass=mass, inertia=inertia, wheelbase=wheelbase)
    a = ActuatorParams(tau1_max=tau1, tau2_max=tau2, phi_max=phi_max)
    assert math.isclose(v.c_n, mass / 4 + inertia / wheelbase**2, rel_tol=1e-15)
    assert a.limits == (tau1, tau2)
    assert VehicleParams(**dataclasses.asdict(v)) == v
    assert ActuatorParams(**dataclasses.asdict(a)) == a
