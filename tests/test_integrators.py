"""Tests of carformation_env.integrators: energy, order, hold semantics, batches, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carformation_env import dynamics as dyn
from carformation_env import integrators as integ
from carformation_env.params import VehicleParams
from tests.tolerance import assert_close

DT = 0.05
T_END = 40.0


def inputs(t):
    """A varying input: sinusoidal drive with a bias, sinusoidal steering (|phi| < 52 deg)."""
    return np.array([0.2 + 0.8 * np.sin(0.3 * t), 0.45 * np.cos(0.5 * t)])


def augmented(z, control, params):
    """[s, W] with W_dot = tau1 u: the work of the driving force, integrated alongside s."""
    d = np.empty_like(z)
    d[..., :5] = dyn.reduced_derivative(z[..., :5], control, params)
    d[..., 5] = control[..., 0] * z[..., 4]
    return d


def run_work_balance(method, params):
    """Integrate 40 s at dt = 0.05 with held controls; return max work-balance error etc.

    The work integral W = int tau1 u dt is integrated as an augmented state with the same scheme
    and the same held input, so its quadrature is the scheme's own (for RK4 4th order, the
    same as the state's); its error is part of what the balance measures, not a separate,
    larger quadrature error.
    """
    z = np.array([0.0, 0.0, 0.3, 0.0, 0.4, 0.0])
    s = z[:5].copy()
    T0 = dyn.kinetic_energy(z[:5], params)
    n = round(T_END / DT)
    err = np.empty(n)
    residual = np.empty(n)
    phi = np.empty(n)
    for k in range(n):
        c = inputs(k * DT)
        z = integ.integrate(augmented, z, c, DT, params, method=method)
        s = integ.step(s, c, DT, params, method=method)
        assert np.array_equal(z[:5], s)  # the balance is checked on the production step
        err[k] = dyn.kinetic_energy(s, params) - T0 - z[5]
        residual[k] = np.abs(dyn.constraint_residual(dyn.reduced_to_full(s, params),
                                                     params)).max()
        phi[k] = s[3]
    return err, residual, phi, s, z[5]


@pytest.mark.parametrize("params", [VehicleParams(), VehicleParams(wheelbase=0.6)],
                         ids=["l0.3", "l0.6"])
def test_work_balance_rk4_closes_and_euler_does_not(params):
    err, residual, phi, s, work = run_work_balance("rk4", params)
    # the run is not trivial: the car speeds up, steers hard and turns
    assert np.degrees(np.abs(phi).max()) > 45.0 and np.degrees(np.abs(phi).max()) < 60.0
    assert abs(work) > 1.0
    assert dyn.kinetic_energy(s, params) > 5.0
    assert np.abs(err).max() <= 1e-6
    assert residual.max() <= 1e-6
    # the paper's scheme (Euler) on the same run: orders of magnitude worse
    err_e, residual_e, _, s_e, _ = run_work_balance("euler", params)
    assert np.abs(err_e).max() > 1e4 * np.abs(err).max()
    assert np.abs(err_e).max() > 0.01 * dyn.kinetic_energy(s_e, params)
    assert residual_e.max() <= 1e-6  # the reduced form keeps the constraints with any scheme


def test_work_balance_error_is_integrator_error():
    """Halving dt (two substeps) shrinks the RK4 balance error by about 2^4."""
    p = VehicleParams()
    z0 = np.array([0.0, 0.0, 0.3, 0.0, 0.4, 0.0])
    errs = []
    for sub in (1, 2):
        z = z0.copy()
        for k in range(200):
            z = integ.integrate(augmented, z, inputs(k * DT), DT, p, substeps=sub)
        errs.append(abs(dyn.kinetic_energy(z[:5], p) - dyn.kinetic_energy(z0[:5], p) - z[5]))
    assert 8.0 < errs[0] / errs[1] < 32.0


# --------------------------------------------------------------------------- order
CONV_S0 = np.array([[0.1, -0.2, 0.4, 0.3, 0.8], [0.0, 0.5, -2.0, -0.7, 1.5]])
CONV_C = np.array([[0.7, -0.3], [-0.4, 0.6]])


@pytest.fixture(scope="module")
def convergence_reference():
    """RK4 with h = 2 s / 2048: its error is ~(160/2048)^4 = 4e-5 of the finest tested one."""
    return integ.step(CONV_S0, CONV_C, 2.0, VehicleParams(), substeps=2048)


@pytest.mark.parametrize("method, order", [("rk4", 4), ("euler", 1)])
def test_convergence_order_when_dt_halves(method, order, convergence_reference):
    p = VehicleParams()
    s0, c, horizon, ref = CONV_S0, CONV_C, 2.0, convergence_reference
    errs = [np.abs(integ.step(s0, c, horizon, p, method=method, substeps=n) - ref).max()
            for n in (20, 40, 80, 160)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    expected = 2.0**order
    assert np.all(np.abs(ratios / expected - 1.0) < 0.1), ratios


def test_rk4_and_euler_on_linear_ode_are_the_taylor_polynomials():
    """For y' = a y one RK4 step multiplies by 1 + z + z^2/2 + z^3/6 + z^4/24, z = a h."""
    a = np.array([-1.3, 0.4, 2.0])

    def lin(y, c, params):
        return a * y

    y0 = np.array([1.0, -2.0, 0.5])
    for h in (0.01, 0.1, 0.5):
        z = a * h
        taylor = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
        np.testing.assert_allclose(integ.rk4(lin, y0, None, h, None), y0 * taylor, rtol=1e-14)
        np.testing.assert_allclose(integ.euler(lin, y0, None, h, None), y0 * (1 + z),
                                   rtol=1e-15)


def test_generic_integrate_works_on_the_seven_state_form():
    """The 7-state form integrated with RK4 tracks the reduced form to integrator accuracy."""
    p = VehicleParams()
    s = np.array([0.1, 0.2, 0.3, 0.2, 0.6])
    X = dyn.reduced_to_full(s, p)
    c = np.array([0.5, -0.2])
    for _ in range(20):
        s = integ.step(s, c, DT, p)
        X = integ.integrate(dyn.full_derivative, X, c, DT, p)
    np.testing.assert_allclose(X, dyn.reduced_to_full(s, p), atol=1e-8)


# --------------------------------------------------------------------------- hold semantics
def test_substeps_are_equal_steps_with_the_control_held():
    p = VehicleParams()
    s0 = np.array([0.1, -0.2, 0.4, 0.3, 0.8])
    c = np.array([0.7, -0.3])
    for method in ("rk4", "euler"):
        one = integ.step(s0, c, 0.06, p, method=method, substeps=3)
        s = s0
        for _ in range(3):
            s = integ.step(s, c, 0.02, p, method=method)
        assert np.array_equal(one, s)


def test_phi_integrates_tau2_exactly_and_inputs_are_not_mutated():
    p = VehicleParams()
    s0 = np.array([[0.1, -0.2, 0.4, 0.3, 0.8]])
    c = np.array([[0.7, -0.3]])
    s_copy, c_copy = s0.copy(), c.copy()
    out = integ.step(s0, c, DT, p, substeps=4)
    assert np.isclose(out[0, 3], 0.3 - 0.3 * DT, rtol=0, atol=1e-15)
    assert np.array_equal(s0, s_copy) and np.array_equal(c, c_copy)


@settings(deadline=None, max_examples=60)
@given(tau1=st.floats(-2, 2), tau2=st.floats(-1, 1), u=st.floats(-2, 2),
       phi=st.floats(-1.0, 1.0), dt=st.floats(1e-3, 0.2))
def test_one_rk4_step_agrees_with_a_fine_reference(tau1, tau2, u, phi, dt):
    """Local error of one RK4 step is O(dt^5): tiny against a 64-substep reference."""
    p = VehicleParams()
    s = np.array([0.0, 0.0, 0.7, phi, u])
    c = np.array([tau1, tau2])
    coarse = integ.step(s, c, dt, p)
    fine = integ.step(s, c, dt, p, substeps=64)
    scale = 1.0 + abs(u) + abs(tau1) + abs(tau2)
    assert np.abs(coarse - fine).max() <= 2.0 * scale**5 * dt**5 + 1e-14


# --------------------------------------------------------------------------- batches
def test_batch_of_64_equals_single_calls():
    p = VehicleParams()
    rng = np.random.default_rng(5)
    S = np.column_stack([rng.normal(size=64), rng.normal(size=64), rng.uniform(-3, 3, 64),
                         rng.uniform(-1, 1, 64), rng.uniform(-1, 2, 64)])
    C = rng.uniform(-1, 1, (64, 2))
    for method, sub in (("rk4", 1), ("rk4", 3), ("euler", 2)):
        batch = integ.step(S, C, DT, p, method=method, substeps=sub)
        single = np.stack([integ.step(S[i], C[i], DT, p, method=method, substeps=sub)
                           for i in range(64)])
        assert_close(batch, single, name=f"{method} {sub}")  # batch and single: to 1e-9
    # (B, N, 5) batch axes
    S3, C3 = S[:56].reshape(8, 7, 5), C[:56].reshape(8, 7, 2)
    out = integ.step(S3, C3, DT, p)
    assert out.shape == (8, 7, 5)
    assert_close(out, integ.step(S[:56], C[:56], DT, p).reshape(8, 7, 5))
    # one control broadcast to every robot
    assert np.array_equal(integ.step(S3, C3[0, 0], DT, p),
                          integ.step(S3, np.broadcast_to(C3[0, 0], (8, 7, 2)), DT, p))


# --------------------------------------------------------------------------- errors
GOOD_S = np.array([0.0, 0.0, 0.0, 0.1, 0.5])
GOOD_C = np.array([0.1, 0.1])


@pytest.mark.parametrize("dt", [0.0, -0.05, np.nan, np.inf])
def test_bad_dt_names_dt(dt):
    with pytest.raises(ValueError, match="dt"):
        integ.step(GOOD_S, GOOD_C, dt)


def test_non_number_dt_names_dt():
    with pytest.raises(TypeError, match="dt"):
        integ.step(GOOD_S, GOOD_C, "0.05")


@pytest.mark.parametrize("substeps", [0, -1, 1.5, True, "2"])
def test_bad_substeps_names_substeps(substeps):
    with pytest.raises(ValueError, match="substeps"):
        integ.step(GOOD_S, GOOD_C, DT, substeps=substeps)


@pytest.mark.parametrize("method", ["rk5", "RK4", "", None])
def test_unknown_method_names_method(method):
    with pytest.raises(ValueError, match="method"):
        integ.step(GOOD_S, GOOD_C, DT, method=method)


def test_bad_shapes_and_values_name_the_argument():
    with pytest.raises(ValueError, match=r"state must have shape \(\.\.\., 5\)"):
        integ.step(np.zeros(7), GOOD_C, DT)
    with pytest.raises(ValueError, match=r"control must have shape \(\.\.\., 2\)"):
        integ.step(GOOD_S, np.zeros(3), DT)
    with pytest.raises(ValueError, match="state must be finite"):
        integ.step(np.array([0, 0, 0, np.nan, 0.5]), GOOD_C, DT)
    with pytest.raises(ValueError, match="control must be finite"):
        integ.step(GOOD_S, [np.inf, 0.0], DT)
    with pytest.raises(ValueError, match=r"state batch shape \(3,\).*control batch shape \(2,\)"):
        integ.step(np.zeros((3, 5)), np.zeros((2, 2)), DT)
