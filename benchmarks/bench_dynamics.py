"""Cost of one RK4 step (``integrators.step``) for 1, 7, 1000 and 64 x 7 robots.

Run from the repository root::

    python -m benchmarks.bench_dynamics [--repeat 5] [--dt 0.05]

and it prints a markdown table. Three ways of doing the same arithmetic are timed side by side in
one run, with ``timeit`` (best of ``--repeat`` repeats, each of as many calls as ``autorange``
picks):

* **batched**: one ``integrators.step`` call on the whole ``(..., 5)`` array (what the
  environments use);
* **scalar loop**: a plain Python loop over robots doing the same RK4 on Python floats with
  ``math`` (the derivative of spec section 2, written out per robot);
* **step per robot**: a Python loop calling ``integrators.step`` on one ``(5,)`` robot at a time.

``--accuracy`` prints instead the work balance and constraint residual of the reduced and
7-state forms under RK4 and Euler over 40 s (the run of the work-balance test), the numbers
quoted in ``docs/model.md``.

Before timing, the scalar loop is checked against the batched step (they must agree to 1e-12),
so the comparison is of the same arithmetic. Timings depend on the machine and its load; they
never go in the tests.
"""

from __future__ import annotations

import argparse
import math
import platform
import timeit

import numpy as np

from carformation_env import integrators
from carformation_env.params import VehicleParams

SIZES: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("1", (1,)),
    ("7", (7,)),
    ("1000", (1000,)),
    ("64 x 7", (64, 7)),
)


def _deriv_scalar(x, y, th, ph, u, tau1, tau2, M, il2, inv_l):
    """Reduced derivative (spec section 2) of one robot on Python floats."""
    cp, sp = math.cos(ph), math.sin(ph)
    ct, st = math.cos(th), math.sin(th)
    hsp = 0.5 * sp
    s2 = sp * sp
    m_eff = M * (1.0 - 0.75 * s2) + il2 * s2
    dm_eff = 2.0 * sp * cp * (il2 - 0.75 * M)
    return (u * (cp * ct - hsp * st), u * (cp * st + hsp * ct), u * sp * inv_l, tau2,
            (tau1 - 0.5 * dm_eff * u * tau2) / m_eff)


def rk4_scalar_loop(states: list[list[float]], controls: list[list[float]], dt: float,
                    params: VehicleParams) -> list[tuple[float, ...]]:
    """One RK4 step per robot, a Python loop over robots on floats."""
    M = params.mass
    il2 = params.inertia / params.wheelbase**2
    inv_l = 1.0 / params.wheelbase
    h = 0.5 * dt
    out = []
    for (x, y, th, ph, u), (t1, t2) in zip(states, controls, strict=True):
        k1 = _deriv_scalar(x, y, th, ph, u, t1, t2, M, il2, inv_l)
        k2 = _deriv_scalar(x + h * k1[0], y + h * k1[1], th + h * k1[2], ph + h * k1[3],
                           u + h * k1[4], t1, t2, M, il2, inv_l)
        k3 = _deriv_scalar(x + h * k2[0], y + h * k2[1], th + h * k2[2], ph + h * k2[3],
                           u + h * k2[4], t1, t2, M, il2, inv_l)
        k4 = _deriv_scalar(x + dt * k3[0], y + dt * k3[1], th + dt * k3[2], ph + dt * k3[3],
                           u + dt * k3[4], t1, t2, M, il2, inv_l)
        c = dt / 6.0
        out.append(tuple(s + c * (a + 2.0 * (b + d) + e)
                         for s, a, b, d, e in zip((x, y, th, ph, u), k1, k2, k3, k4,
                                                  strict=True)))
    return out


def _best(fn, repeat: int) -> float:
    """Best time of one call [s]: timeit autorange for the call count, best of ``repeat``."""
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    return min(timer.repeat(repeat=repeat, number=number)) / number


def run(repeat: int = 5, dt: float = 0.05, seed: int = 0) -> list[dict[str, float | str]]:
    """Time the three variants for every size; returns one row per size."""
    params = VehicleParams()
    rng = np.random.default_rng(seed)
    rows = []
    for label, shape in SIZES:
        n = math.prod(shape)
        flat = np.column_stack([rng.normal(size=n), rng.normal(size=n),
                                rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.0, 1.0, n),
                                rng.uniform(0.0, 1.0, n)])
        ctrl = rng.uniform(-1.0, 1.0, (n, 2))
        state, control = flat.reshape(shape + (5,)), ctrl.reshape(shape + (2,))
        s_list, c_list = flat.tolist(), ctrl.tolist()
        # same arithmetic: the scalar loop reproduces the batched step
        ref = integrators.step(state, control, dt, params).reshape(n, 5)
        np.testing.assert_allclose(np.array(rk4_scalar_loop(s_list, c_list, dt, params)), ref,
                                   rtol=1e-12, atol=1e-12)
        t_batch = _best(lambda s=state, c=control: integrators.step(s, c, dt, params), repeat)
        t_scalar = _best(lambda s=s_list, c=c_list: rk4_scalar_loop(s, c, dt, params), repeat)
        t_single = _best(lambda s=flat, c=ctrl: [integrators.step(s[i], c[i], dt, params)
                                                 for i in range(len(s))], repeat)
        rows.append({"robots": label, "n": n, "batched": t_batch, "scalar": t_scalar,
                     "single": t_single})
    return rows


def format_table(rows) -> str:
    lines = [
        "| robots | batched `step` [µs] | per robot [µs] | scalar loop [µs] | scalar / batched "
        "| `step` per robot [µs] | per-robot `step` / batched |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        b, s, o = r["batched"] * 1e6, r["scalar"] * 1e6, r["single"] * 1e6
        lines.append(f"| {r['robots']} | {b:.1f} | {b / r['n']:.3f} | {s:.1f} | {s / b:.2f}x "
                     f"| {o:.1f} | {o / b:.2f}x |")
    return "\n".join(lines)


def _accuracy_inputs(t: float) -> np.ndarray:
    """The varying input of tests/test_integrators.py's work-balance test."""
    return np.array([0.2 + 0.8 * np.sin(0.3 * t), 0.45 * np.cos(0.5 * t)])


def accuracy(dt: float = 0.05, t_end: float = 40.0) -> list[dict[str, float | str]]:
    """Work balance and constraint residual over ``t_end`` s, as in the work-balance test.

    For the reduced form (RK4, Euler) the work W = int tau1 u dt is integrated as an augmented
    state with the same scheme; for the 7-state form (``full_derivative`` integrated directly)
    the balance is T(X) - T(0) - W and the residual is ``constraint_residual(X)``.
    """
    from carformation_env import dynamics as dyn

    rows = []
    for wheelbase in (0.3, 0.6):
        p = VehicleParams(wheelbase=wheelbase)
        for form in ("reduced", "7-state"):
            for method in ("rk4", "euler"):
                s0 = np.array([0.0, 0.0, 0.3, 0.0, 0.4])
                if form == "reduced":
                    def deriv(z, c, params):
                        d = np.empty_like(z)
                        d[:5] = dyn.reduced_derivative(z[:5], c, params)
                        d[5] = c[0] * z[4]
                        return d

                    def energy(z, params):
                        return dyn.kinetic_energy(z[:5], params)

                    def residual(z, params):
                        return dyn.constraint_residual(dyn.reduced_to_full(z[:5], params),
                                                       params)

                    z = np.append(s0, 0.0)
                else:
                    def deriv(z, c, params):
                        d = np.empty_like(z)
                        d[:7] = dyn.full_derivative(z[:7], c, params)
                        d[7] = c[0] * dyn.wheel_speed(z[:7], params)
                        return d

                    def energy(z, params):
                        return dyn.kinetic_energy_full(z[:7], params)

                    def residual(z, params):
                        return dyn.constraint_residual(z[:7], params)

                    z = np.append(dyn.reduced_to_full(s0, p), 0.0)
                e0 = energy(z, p)
                err = res = 0.0
                diverged = ""
                n = round(t_end / dt)
                with np.errstate(all="ignore"):
                    for k in range(n):
                        z = integrators.integrate(deriv, z, _accuracy_inputs(k * dt), dt, p,
                                                  method=method)
                        if not np.isfinite(z).all():
                            diverged = f"diverged (non-finite) at t = {(k + 1) * dt:.2f} s"
                            break
                        err = max(err, abs(energy(z, p) - e0 - z[-1]))
                        res = max(res, float(np.abs(residual(z, p)).max()))
                rows.append({"wheelbase": wheelbase, "form": form, "method": method,
                             "energy_error": err, "residual": res, "note": diverged,
                             "final_energy": energy(z, p) if not diverged else float("nan")})
    return rows


def format_accuracy(rows) -> str:
    lines = [
        "| wheelbase [m] | form | method | max abs(T - T0 - W) [J] | final T [J] "
        "| max constraint residual [m/s] | note |",
        "|---:|---|---|---:|---:|---:|---|",
    ]
    for r in rows:
        if r["note"]:
            nums = "— | — | —"
        else:
            nums = f"{r['energy_error']:.2g} | {r['final_energy']:.3g} | {r['residual']:.2g}"
        lines.append(f"| {r['wheelbase']} | {r['form']} | {r['method']} | {nums} | "
                     f"{r['note']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_dynamics",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timeit repeats (best is kept)")
    ap.add_argument("--dt", type=float, default=0.05, help="step length [s]")
    ap.add_argument("--accuracy", action="store_true",
                    help="print the work-balance/residual table (40 s, varying input) instead")
    args = ap.parse_args(argv)
    if args.accuracy:
        print(f"Work balance over 40 s at dt = {args.dt} s, controls held over each step "
              "(the input of the work-balance test; W integrated with the same scheme).\n")
        print(format_accuracy(accuracy(dt=args.dt)))
        return
    rows = run(repeat=args.repeat, dt=args.dt)
    print(f"One RK4 step (`integrators.step`, dt = {args.dt} s), best of {args.repeat}; "
          f"Python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}.\n")
    print(format_table(rows))


if __name__ == "__main__":
    main()
