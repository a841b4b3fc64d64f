"""Tests of carformation_env.dynamics against references built independently in the tests.

The reference for the equations of motion is a numerical Lagrange-multiplier solve of eq (2)
with the nonholonomic constraints of eq (1) (d = l/2, erratum 1): generalized coordinates
q = (x, y, theta), mass matrix diag(M, M, I), the driving force F1 = tau1 along beta applied at
the front wheel, and the 5 x 5 system

    [[Mq, -A^T], [A, 0]] [q_ddot; lambda] = [Q; -A_dot q_dot].

Constraint-consistent velocities are built from the null space of A (a cross product), not from
the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carformation_env import dynamics as dyn
from carformation_env.params import VehicleParams
from tests.tolerance import assert_close

PARAM_SETS = [
    pytest.param(VehicleParams(), id="table1-l0.3"),
    pytest.param(VehicleParams(wheelbase=0.6), id="literal-eq1-l0.6"),
    pytest.param(VehicleParams(mass=2.5, inertia=0.4, wheelbase=0.45), id="heavy-yaw"),
]

N_STATES = 2000


# --------------------------------------------------------------------------- references
def constraint_rows(theta, phi, l):
    """A(q) of eq (1) with d = l/2, shape (n, 2, 3)."""
    beta = theta + phi
    h = 0.5 * l
    A = np.empty(theta.shape + (2, 3))
    A[..., 0, :] = np.stack([np.sin(beta), -np.cos(beta), -h * np.cos(phi)], axis=-1)
    A[..., 1, :] = np.stack([np.sin(theta), -np.cos(theta), np.full_like(theta, h)], axis=-1)
    return A


def consistent_states(rng, n, l, phi_lim=1.5, speed=3.0):
    """Random constraint-consistent 7-states: q_dot spans the null space of A(q)."""
    theta = rng.uniform(-np.pi, np.pi, n)
    phi = rng.uniform(-phi_lim, phi_lim, n)
    A = constraint_rows(theta, phi, l)
    null = np.cross(A[..., 0, :], A[..., 1, :])
    null /= np.linalg.norm(null, axis=-1, keepdims=True)
    qd = null * rng.uniform(-speed, speed, n)[:, None]
    X7 = np.stack([rng.normal(size=n), qd[:, 0], rng.normal(size=n), qd[:, 1],
                   theta, qd[:, 2], phi], axis=-1)
    return X7


def lagrange_solve(X7, tau, params):
    """Solve eq (2) with the constraints of eq (1) for (q_ddot, lambda); batched."""
    M, I, l = params.mass, params.inertia, params.wheelbase
    h = 0.5 * l
    theta, phi = X7[:, 4], X7[:, 6]
    qd = X7[:, [1, 3, 5]]
    tau1, tau2 = tau[:, 0], tau[:, 1]
    beta = theta + phi
    n = len(X7)
    A = constraint_rows(theta, phi, l)
    beta_dot = qd[:, 2] + tau2
    Adot = np.zeros((n, 2, 3))
    Adot[:, 0] = np.stack([np.cos(beta) * beta_dot, np.sin(beta) * beta_dot,
                           h * np.sin(phi) * tau2], axis=-1)
    Adot[:, 1] = np.stack([np.cos(theta) * qd[:, 2], np.sin(theta) * qd[:, 2],
                           np.zeros(n)], axis=-1)
    K = np.zeros((n, 5, 5))
    K[:, 0, 0] = K[:, 1, 1] = M
    K[:, 2, 2] = I
    K[:, :3, 3:] = -np.swapaxes(A, 1, 2)
    K[:, 3:, :3] = A
    rhs = np.zeros((n, 5))
    rhs[:, :3] = tau1[:, None] * np.stack([np.cos(beta), np.sin(beta), h * np.sin(phi)], -1)
    rhs[:, 3:] = -np.einsum("nij,nj->ni", Adot, qd)
    sol = np.linalg.solve(K, rhs[..., None])[..., 0]
    return sol[:, :3], sol[:, 3:]


def rel_err(got, ref):
    """Per-row max-norm error relative to the row's max-norm."""
    return np.abs(got - ref).max(axis=-1) / np.abs(ref).max(axis=-1)


def random_reduced(rng, n, phi_lim=1.4):
    return np.column_stack([
        rng.normal(size=n), rng.normal(size=n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-phi_lim, phi_lim, n), rng.uniform(-3, 3, n),
    ])


def geometric_center_velocity(s, l):
    """v_c = v_front - omega x r_front, from the front wheel's velocity u (cos beta, sin beta)."""
    th, ph, u = s[..., 2], s[..., 3], s[..., 4]
    beta = th + ph
    thd = u * np.sin(ph) / l
    vx = u * np.cos(beta) + 0.5 * l * thd * np.sin(th)
    vy = u * np.sin(beta) - 0.5 * l * thd * np.cos(th)
    return vx, vy, thd


# --------------------------------------------------------------------------- Lagrange solve
@pytest.mark.parametrize("params", PARAM_SETS)
def test_full_derivative_equals_lagrange_multiplier_solve(params):
    rng = np.random.default_rng(11)
    X7 = consistent_states(rng, N_STATES, params.wheelbase)
    tau = rng.uniform(-4.0, 4.0, (N_STATES, 2))
    qdd, _ = lagrange_solve(X7, tau, params)
    ref = np.column_stack([X7[:, 1], qdd[:, 0], X7[:, 3], qdd[:, 1], X7[:, 5], qdd[:, 2],
                           tau[:, 1]])
    got = dyn.full_derivative(X7, tau, params)
    assert got.shape == (N_STATES, 7)
    assert rel_err(got, ref).max() <= 1e-10


@pytest.mark.parametrize("params", PARAM_SETS)
def test_constraint_forces_are_the_lagrange_multipliers(params):
    rng = np.random.default_rng(12)
    X7 = consistent_states(rng, N_STATES, params.wheelbase)
    tau = rng.uniform(-4.0, 4.0, (N_STATES, 2))
    _, lam = lagrange_solve(X7, tau, params)
    s = dyn.full_to_reduced(X7, params)
    got = dyn.constraint_forces(s, tau, params)
    assert got.shape == (N_STATES, 2)
    assert rel_err(got, lam).max() <= 1e-10


@pytest.mark.parametrize("params", PARAM_SETS)
def test_reduced_derivative_equals_lagrange_solve(params):
    """The reduced form, mapped through the geometry, gives the same accelerations."""
    rng = np.random.default_rng(13)
    X7 = consistent_states(rng, N_STATES, params.wheelbase)
    tau = rng.uniform(-4.0, 4.0, (N_STATES, 2))
    qdd, _ = lagrange_solve(X7, tau, params)
    s = dyn.full_to_reduced(X7, params)
    sd = dyn.reduced_derivative(s, tau, params)
    l = params.wheelbase
    th, ph, u = s[:, 2], s[:, 3], s[:, 4]
    # theta_ddot = d/dt (u sin phi / l) by the chain rule
    thdd = (sd[:, 4] * np.sin(ph) + u * np.cos(ph) * sd[:, 3]) / l
    scale = np.abs(qdd).max(axis=-1) + np.abs(X7[:, [1, 3, 5]]).max(axis=-1) ** 2
    assert (np.abs(thdd - qdd[:, 2]) / scale).max() <= 1e-10
    # the wheel speed derivative seen from the 7-state: u_dot = d/dt (q_dot . (cos b, sin b, ..))
    beta = th + ph
    bd = X7[:, 5] + tau[:, 1]
    ud = (qdd[:, 0] * np.cos(beta) + qdd[:, 1] * np.sin(beta)
          + X7[:, 1] * -np.sin(beta) * bd + X7[:, 3] * np.cos(beta) * bd
          + 0.5 * l * (qdd[:, 2] * np.sin(ph) + X7[:, 5] * np.cos(ph) * tau[:, 1]))
    assert (np.abs(sd[:, 4] - ud) / scale).max() <= 1e-10


# --------------------------------------------------------------------------- reduced vs 7-state
@pytest.mark.parametrize("params", PARAM_SETS)
def test_reduced_to_full_matches_geometry(params):
    rng = np.random.default_rng(21)
    s = random_reduced(rng, 1000)
    X7 = dyn.reduced_to_full(s, params)
    vx, vy, thd = geometric_center_velocity(s, params.wheelbase)
    ref = np.column_stack([s[:, 0], vx, s[:, 1], vy, s[:, 2], thd, s[:, 3]])
    np.testing.assert_allclose(X7, ref, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(dyn.center_velocity(s), np.column_stack([vx, vy]),
                               rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("params", PARAM_SETS)
def test_full_derivative_is_chain_rule_of_reduced_derivative(params):
    """d/dt reduced_to_full(s(t)) with s_dot = reduced_derivative equals full_derivative."""
    rng = np.random.default_rng(22)
    s = random_reduced(rng, 1000)
    tau = rng.uniform(-3, 3, (1000, 2))
    l = params.wheelbase
    sd = dyn.reduced_derivative(s, tau, params)
    th, ph, u = s[:, 2], s[:, 3], s[:, 4]
    thd_, phd, ud = sd[:, 2], sd[:, 3], sd[:, 4]
    beta = th + ph
    thd = u * np.sin(ph) / l
    np.testing.assert_allclose(thd_, thd, rtol=1e-14, atol=1e-15)
    thdd = (ud * np.sin(ph) + u * np.cos(ph) * phd) / l
    bd = thd + phd
    # v_c = u e_beta - (l/2) thd e_perp(theta); differentiate term by term
    ax = (ud * np.cos(beta) - u * bd * np.sin(beta)
          + 0.5 * l * (thdd * np.sin(th) + thd * thd * np.cos(th)))
    ay = (ud * np.sin(beta) + u * bd * np.cos(beta)
          - 0.5 * l * (thdd * np.cos(th) - thd * thd * np.sin(th)))
    X7 = dyn.reduced_to_full(s, params)
    ref = np.column_stack([X7[:, 1], ax, X7[:, 3], ay, thd, thdd, phd])
    got = dyn.full_derivative(X7, tau, params)
    assert rel_err(got, ref).max() <= 1e-12
    # and the reduced derivative's position rows are the centre velocity
    np.testing.assert_allclose(sd[:, :2], X7[:, [1, 3]], rtol=1e-13, atol=1e-14)
    assert np.array_equal(phd, tau[:, 1])


@pytest.mark.parametrize("params", PARAM_SETS)
def test_round_trips(params):
    rng = np.random.default_rng(23)
    s = random_reduced(rng, 1000)
    back = dyn.full_to_reduced(dyn.reduced_to_full(s, params), params)
    np.testing.assert_allclose(back, s, rtol=1e-13, atol=1e-13)
    X7 = consistent_states(rng, 1000, params.wheelbase)
    again = dyn.reduced_to_full(dyn.full_to_reduced(X7, params), params)
    np.testing.assert_allclose(again, X7, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("params", PARAM_SETS)
def test_constraint_residual_zero_on_mapped_and_exact_on_perturbed(params):
    rng = np.random.default_rng(24)
    s = random_reduced(rng, 1000)
    X7 = dyn.reduced_to_full(s, params)
    res = dyn.constraint_residual(X7, params)
    assert res.shape == (1000, 2)
    assert np.abs(res).max() <= 1e-14 * max(1.0, np.abs(s[:, 4]).max())
    th, ph = s[:, 2], s[:, 3]
    beta = th + ph
    delta = rng.uniform(0.01, 0.1, 1000) * rng.choice([-1, 1], 1000)
    # x_dot off by delta: the residual is delta * (sin beta, sin theta), eq (1)
    Xp = X7.copy()
    Xp[:, 1] += delta
    res = dyn.constraint_residual(Xp, params)
    np.testing.assert_allclose(res, delta[:, None] * np.column_stack([np.sin(beta),
                                                                       np.sin(th)]),
                               atol=1e-13)
    # theta_dot off by delta: (-(l/2) cos phi, l/2) delta
    Xp = X7.copy()
    Xp[:, 5] += delta
    h = 0.5 * params.wheelbase
    res = dyn.constraint_residual(Xp, params)
    np.testing.assert_allclose(res, delta[:, None] * np.column_stack([-h * np.cos(ph),
                                                                       np.full(1000, h)]),
                               atol=1e-13)
    assert (np.abs(res).max(axis=-1) > 1e-3 * h).all()


@pytest.mark.parametrize("params", PARAM_SETS)
def test_kinetic_energy_both_forms(params):
    rng = np.random.default_rng(25)
    s = random_reduced(rng, 1000)
    vx, vy, thd = geometric_center_velocity(s, params.wheelbase)
    ref = 0.5 * params.mass * (vx**2 + vy**2) + 0.5 * params.inertia * thd**2
    np.testing.assert_allclose(dyn.kinetic_energy(s, params), ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(dyn.kinetic_energy_full(dyn.reduced_to_full(s, params), params),
                               ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(dyn.effective_mass(s[:, 3], params) * s[:, 4] ** 2, 2 * ref,
                               rtol=1e-13, atol=1e-15)


def test_effective_mass_derivative_is_the_derivative():
    p = VehicleParams()
    phi = np.linspace(-1.5, 1.5, 301)
    h = 1e-6
    fd = (dyn.effective_mass(phi + h, p) - dyn.effective_mass(phi - h, p)) / (2 * h)
    np.testing.assert_allclose(dyn.effective_mass_derivative(phi, p), fd, rtol=1e-7, atol=1e-8)


@settings(deadline=None, max_examples=200)
@given(
    theta=st.floats(-10, 10), phi=st.floats(-1.55, 1.55), u=st.floats(-5, 5),
    tau1=st.floats(-10, 10), tau2=st.floats(-10, 10),
    wheelbase=st.floats(0.05, 2.0), mass=st.floats(0.1, 50.0), inertia=st.floats(1e-3, 5.0),
)
def test_power_balance_dT_dt_equals_tau1_u(theta, phi, u, tau1, tau2, wheelbase, mass, inertia):
    """Steering and the constraint forces do no work: M v.a + I w w_dot = tau1 u (7-state)."""
    p = VehicleParams(mass=mass, inertia=inertia, wheelbase=wheelbase)
    s = np.array([0.3, -0.2, theta, phi, u])
    X7 = dyn.reduced_to_full(s, p)
    Xd = dyn.full_derivative(X7, [tau1, tau2], p)
    power = mass * (X7[1] * Xd[1] + X7[3] * Xd[3]) + inertia * X7[5] * Xd[5]
    vx, vy, thd = X7[1], X7[3], X7[5]
    scale = (abs(tau1 * u) + mass * (vx * vx + vy * vy) * (abs(thd) + abs(tau2) + 1)
             + inertia * thd * thd * (abs(tau2) + 1) + 1e-12)
    assert abs(power - tau1 * u) <= 1e-12 * scale
    # the reduced form: d/dt (1/2 m_eff u^2) = tau1 u
    sd = dyn.reduced_derivative(s, [tau1, tau2], p)
    dT = (0.5 * dyn.effective_mass_derivative(phi, p) * sd[3] * u * u
          + dyn.effective_mass(phi, p) * u * sd[4])
    assert abs(dT - tau1 * u) <= 1e-12 * scale


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("params", PARAM_SETS)
def test_straight_wheel_acceleration_is_tau1_over_M(params):
    rng = np.random.default_rng(31)
    n = 500
    s = random_reduced(rng, n)
    s[:, 3] = 0.0
    tau = rng.uniform(-3, 3, (n, 2))
    M, l = params.mass, params.wheelbase
    sd = dyn.reduced_derivative(s, tau, params)
    np.testing.assert_allclose(sd[:, 4], tau[:, 0] / M, rtol=1e-14, atol=0)
    # 7-state: along the body axis tau1/M; across it u tau2 / 2; yaw u tau2 / l
    Xd = dyn.full_derivative(dyn.reduced_to_full(s, params), tau, params)
    th, u = s[:, 2], s[:, 4]
    a_along = Xd[:, 1] * np.cos(th) + Xd[:, 3] * np.sin(th)
    a_across = -Xd[:, 1] * np.sin(th) + Xd[:, 3] * np.cos(th)
    np.testing.assert_allclose(a_along, tau[:, 0] / M, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a_across, 0.5 * u * tau[:, 1], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Xd[:, 5], u * tau[:, 1] / l, rtol=1e-12, atol=1e-14)
    a_t, a_n, thdd = dyn.body_accelerations(s, tau, params)
    np.testing.assert_allclose(a_t, tau[:, 0] / M, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a_n, 0.5 * u * tau[:, 1], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(thdd, u * tau[:, 1] / l, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("params", PARAM_SETS)
def test_body_accelerations_rotate_into_full_derivative(params):
    rng = np.random.default_rng(32)
    s = random_reduced(rng, 500)
    tau = rng.uniform(-3, 3, (500, 2))
    a_t, a_n, thdd = dyn.body_accelerations(s, tau, params)
    Xd = dyn.full_derivative(dyn.reduced_to_full(s, params), tau, params)
    th = s[:, 2]
    ref = np.column_stack([np.cos(th) * a_t - np.sin(th) * a_n,
                           np.sin(th) * a_t + np.cos(th) * a_n, thdd])
    assert rel_err(Xd[:, [1, 3, 5]], ref).max() <= 1e-12


def circle_radius_and_center(s, l):
    """Rear axle turns on radius l / tan(phi); c is l/2 ahead of it: R_c^2 = R_r^2 + (l/2)^2.

    Returns (R_c, icr) for reduced states ``(n, 5)``: the centre's radius and the instantaneous
    centre of rotation (on the rear axle's line, R_r to the side of the rear contact).
    """
    x, y, th, ph = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
    r_rear = l / np.tan(ph)
    rear = np.column_stack([x, y]) - 0.5 * l * np.column_stack([np.cos(th), np.sin(th)])
    icr = rear + r_rear[:, None] * np.column_stack([-np.sin(th), np.cos(th)])
    return np.hypot(r_rear, 0.5 * l), icr


@pytest.mark.parametrize("params", PARAM_SETS)
def test_constant_steering_drives_the_geometric_circle(params):
    """tau2 = 0: phi is constant and c stays on the circle of radius R_c about the ICR.

    Four robots in one batch (phi = 0.15, -0.4, 0.9, -1.3 rad), each at least one full lap, under
    a varying tau1 (the speed changes, the path must not). Substeps keep the RK4 truncation error
    (~1e-6 R_c at dt = 0.05 for the tightest case) below the 1e-8 R_c tolerance; a wrong radius,
    e.g. the rear axle's l / tan(phi), would be off by 3e-3 R_c or more.
    """
    from carformation_env import integrators

    l = params.wheelbase
    phis = np.array([0.15, -0.4, 0.9, -1.3])
    s = np.column_stack([np.full(4, 0.2), np.full(4, -0.1), np.full(4, 0.3), phis,
                         np.full(4, 0.8)])
    R_c, icr = circle_radius_and_center(s, l)
    np.testing.assert_allclose(np.linalg.norm(s[:, :2] - icr, axis=-1), R_c, rtol=1e-14)
    dt = 0.05
    max_dev = np.zeros(4)
    theta0 = s[:, 2].copy()
    for k in range(2000):
        if (np.abs(s[:, 2] - theta0) > 2 * np.pi).all():
            break
        tau1 = 0.6 * np.sin(0.3 * k * dt)
        s = integrators.step(s, np.column_stack([np.full(4, tau1), np.zeros(4)]), dt, params,
                             substeps=8)
        dev = np.abs(np.linalg.norm(s[:, :2] - icr, axis=-1) - R_c) / R_c
        max_dev = np.maximum(max_dev, dev)
    assert (np.abs(s[:, 2] - theta0) > 2 * np.pi).all()  # full laps: circles, not arcs
    assert np.array_equal(s[:, 3], phis)
    assert max_dev.max() <= 1e-8
    # curvature of the centre's path: |theta_dot| / |v_c| = 1 / R_c
    X7 = dyn.reduced_to_full(s, params)
    np.testing.assert_allclose(np.abs(X7[:, 5]) / np.hypot(X7[:, 1], X7[:, 3]), 1.0 / R_c,
                               rtol=1e-12)


# --------------------------------------------------------------------------- batches
def _batch_inputs(n=64, seed=41):
    rng = np.random.default_rng(seed)
    return random_reduced(rng, n), rng.uniform(-2, 2, (n, 2))


def test_batch_of_64_equals_single_calls():
    p = VehicleParams()
    S, C = _batch_inputs()
    X7 = dyn.reduced_to_full(S, p)
    cases = {
        "reduced_derivative": (lambda a, b: dyn.reduced_derivative(a, b, p), S, C),
        "constraint_forces": (lambda a, b: dyn.constraint_forces(a, b, p), S, C),
        "full_derivative": (lambda a, b: dyn.full_derivative(a, b, p), X7, C),
        "control_affine.f": (lambda a, b: dyn.control_affine(a, p)[0], X7, C),
        "control_affine.G": (lambda a, b: dyn.control_affine(a, p)[1], X7, C),
        "reduced_to_full": (lambda a, b: dyn.reduced_to_full(a, p), S, C),
        "full_to_reduced": (lambda a, b: dyn.full_to_reduced(a, p), X7, C),
        "kinetic_energy": (lambda a, b: dyn.kinetic_energy(a, p), S, C),
        "constraint_residual": (lambda a, b: dyn.constraint_residual(a, p), X7, C),
    }
    for name, (fn, a, b) in cases.items():
        batch = fn(a, b)
        single = np.stack([fn(a[i], b[i]) for i in range(len(a))])
        assert_close(batch, single, name=name)  # batch and single calls: to 1e-9


def test_batch_axes_B_N_and_broadcast_control():
    p = VehicleParams()
    S, C = _batch_inputs(56)
    S3, C3 = S.reshape(8, 7, 5), C.reshape(8, 7, 2)
    assert np.array_equal(dyn.reduced_derivative(S3, C3, p),
                          dyn.reduced_derivative(S, C, p).reshape(8, 7, 5))
    f3, G3 = dyn.control_affine(dyn.reduced_to_full(S3, p), p)
    f, G = dyn.control_affine(dyn.reduced_to_full(S, p), p)
    assert f3.shape == (8, 7, 7) and G3.shape == (8, 7, 7, 2)
    assert np.array_equal(G3, G.reshape(8, 7, 7, 2))
    assert np.array_equal(dyn.constraint_forces(S3, C3, p),
                          dyn.constraint_forces(S, C, p).reshape(8, 7, 2))
    # one control for every robot broadcasts like the tiled control
    c = np.array([0.3, -0.7])
    assert np.array_equal(dyn.reduced_derivative(S3, c, p),
                          dyn.reduced_derivative(S3, np.broadcast_to(c, (8, 7, 2)), p))


# --------------------------------------------------------------------------- errors
STATE_FUNCS = {
    "reduced_derivative": lambda s: dyn.reduced_derivative(s, [0.1, 0.2]),
    "constraint_forces": lambda s: dyn.constraint_forces(s, [0.1, 0.2]),
    "body_accelerations": lambda s: dyn.body_accelerations(s, [0.1, 0.2]),
    "reduced_to_full": dyn.reduced_to_full,
    "kinetic_energy": dyn.kinetic_energy,
    "center_velocity": dyn.center_velocity,
}
FULL_FUNCS = {
    "full_derivative": lambda X: dyn.full_derivative(X, [0.1, 0.2]),
    "control_affine": dyn.control_affine,
    "full_to_reduced": dyn.full_to_reduced,
    "kinetic_energy_full": dyn.kinetic_energy_full,
    "constraint_residual": dyn.constraint_residual,
    "wheel_speed": dyn.wheel_speed,
}
GOOD5 = [0.0, 0.0, 0.1, 0.2, 0.5]
GOOD7 = [0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("name", sorted(STATE_FUNCS))
@pytest.mark.parametrize("bad", [np.zeros(4), np.zeros((3, 7)), np.float64(1.0)],
                         ids=["len4", "3x7", "scalar"])
def test_wrong_state_shape_names_state(name, bad):
    with pytest.raises(ValueError, match=r"state must have shape \(\.\.\., 5\)"):
        STATE_FUNCS[name](bad)


@pytest.mark.parametrize("name", sorted(FULL_FUNCS))
def test_wrong_full_state_shape_names_full_state(name):
    with pytest.raises(ValueError, match=r"full_state must have shape \(\.\.\., 7\)"):
        FULL_FUNCS[name](np.zeros((2, 5)))


@pytest.mark.parametrize("name", sorted(STATE_FUNCS))
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_state_names_state(name, value):
    s = np.array([GOOD5] * 3)
    s[1, 3] = value
    with pytest.raises(ValueError, match=r"state must be finite.*index \(1, 3\)"):
        STATE_FUNCS[name](s)


@pytest.mark.parametrize("name", sorted(FULL_FUNCS))
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_full_state_names_full_state(name, value):
    X = np.array(GOOD7)
    X[6] = value
    with pytest.raises(ValueError, match="full_state must be finite"):
        FULL_FUNCS[name](X)


CONTROL_FUNCS = {
    "reduced_derivative": lambda c: dyn.reduced_derivative(GOOD5, c),
    "constraint_forces": lambda c: dyn.constraint_forces(GOOD5, c),
    "body_accelerations": lambda c: dyn.body_accelerations(GOOD5, c),
    "full_derivative": lambda c: dyn.full_derivative(GOOD7, c),
}


@pytest.mark.parametrize("name", sorted(CONTROL_FUNCS))
def test_bad_control_names_control(name):
    fn = CONTROL_FUNCS[name]
    with pytest.raises(ValueError, match=r"control must have shape \(\.\.\., 2\)"):
        fn([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="control must be finite"):
        fn([np.nan, 0.0])
    with pytest.raises(ValueError, match="control must be finite"):
        fn([0.0, np.inf])


@pytest.mark.parametrize("name", ["reduced_derivative", "constraint_forces",
                                  "body_accelerations", "full_derivative"])
def test_mismatched_batches_name_both_arguments(name):
    fn = getattr(dyn, name)
    state = np.zeros((3, 7)) if name == "full_derivative" else np.zeros((3, 5))
    with pytest.raises(ValueError, match=r"state batch shape \(3,\).*control batch shape \(4,\)"):
        fn(state, np.zeros((4, 2)))


# --------------------------------------------------------------------------- the paper's forms
@pytest.mark.parametrize("params", PARAM_SETS)
def test_appendix_W_f_and_corrected_g_reproduce_control_affine(params):
    """Errata 3-10: the Appendix's W (as printed), f2, f4, f6 (as printed) and the corrected
    g_ij, all times W with d = the wheelbase, equal f and G of control_affine on the manifold."""
    rng = np.random.default_rng(51)
    n = 1000
    s = random_reduced(rng, n)
    X = dyn.reduced_to_full(s, params)
    m, I, d = params.mass, params.inertia, params.wheelbase
    xd, yd, th, thd, ph, u = X[:, 1], X[:, 3], X[:, 4], X[:, 5], X[:, 6], s[:, 4]
    b = th + ph
    sb, cb, st_, ct, sp, cp = np.sin(b), np.cos(b), np.sin(th), np.cos(th), np.sin(ph), np.cos(ph)
    md2 = m * d**2
    W_printed = 1.0 / (-4 * I * cb**2 + 8 * I * cb**2 * ct**2 + 8 * I * cb * sb * ct * st_
                       - md2 * cp**2 - 2 * md2 * cp * st_ * sb - 4 * I * ct**2 - md2
                       - 2 * md2 * ct * cp * cb)
    W = -1.0 / (md2 * (1 + 3 * cp**2) + 4 * I * sp**2)  # erratum 3
    np.testing.assert_allclose(W_printed, W, rtol=1e-13)
    f2 = (md2 * xd * thd * (sb * cb + cp * sb * ct + cp**2 * st_ * ct + st_ * cp * cb)
          + 4 * I * yd * thd * (-2 * ct**2 * cb**2 - 2 * cb * sb * ct * st_ + ct**2 + cb**2)
          + md2 * yd * thd * (2 * cp * sb * st_ - ct**2 * cp**2 + cp**2 + sb**2))
    f4 = (-xd * thd * (md2 * (cp**2 * ct**2 + 2 * ct * cp * cb + cb**2)
                       + 4 * I * (ct**2 - 2 * cb**2 * ct**2 - 2 * sb * st_ * cb * ct + cb**2))
          - md2 * yd * thd * (ct * cp * sb + cp**2 * ct * st_ + cp * cb * st_ + cb * sb))
    f6 = (2 * m * d * xd * thd * (-sb * st_ * cb + ct - cb**2 * ct + cb * ct**2 * cp - cb * cp
                                  + sb * st_ * cp * ct)
          + 2 * m * d * yd * thd * (st_ * cb**2 - ct * cb * sb - sb * cp * ct**2
                                    + cb * ct * cp * st_))
    f, G = dyn.control_affine(X, params)
    scale = np.abs(thd * np.hypot(xd, yd)).max()
    for got, ref in ((f[:, 1], W * f2), (f[:, 3], W * f4), (f[:, 5], W * f6)):  # erratum 4
        assert np.abs(got - ref).max() <= 1e-13 * scale
    corrected = {
        (1, 0): -d**2 * (4 * cp * ct - 2 * sp * st_),                       # erratum 5
        (3, 0): -d**2 * (4 * cp * st_ + 2 * sp * ct),                       # erratum 6
        (5, 0): -4 * d * sp,                                                # erratum 7
        (1, 1): u * (4 * I * sp * ct + md2 * (sp * ct + 2 * cp * st_)),     # erratum 8
        (3, 1): u * ((4 * I + md2) * sp * st_ - 2 * md2 * cp * ct),         # erratum 9
        (5, 1): -4 * m * d * u * cp,                                        # erratum 10
    }
    for (i, j), g in corrected.items():
        ref = W * g
        assert np.abs(G[:, i, j] - ref).max() <= 1e-13 * np.abs(ref).max(), (i, j)
    assert np.array_equal(G[:, 6], np.tile([0.0, 1.0], (n, 1)))
    assert np.array_equal(f[:, [0, 2, 4, 6]], np.column_stack([xd, yd, thd, np.zeros(n)]))


@pytest.mark.parametrize("params", PARAM_SETS)
def test_eq17_holds_with_v_half_the_wheel_speed(params):
    """Erratum 11: eq (17) as printed (d = l/2 of eq 1) is the kinematics with v = u / 2."""
    rng = np.random.default_rng(52)
    s = random_reduced(rng, 500)
    sd = dyn.reduced_derivative(s, np.zeros(2), params)
    th, ph, v, d = s[:, 2], s[:, 3], 0.5 * s[:, 4], 0.5 * params.wheelbase
    eq17 = np.column_stack([v * (2 * np.cos(ph) * np.cos(th) - np.sin(ph) * np.sin(th)),
                            v * (2 * np.sin(th) * np.cos(ph) + np.cos(th) * np.sin(ph)),
                            v * np.sin(ph) / d])
    np.testing.assert_allclose(sd[:, :3], eq17, rtol=1e-13, atol=1e-15)
