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


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timeit repeats (best is kept)")
    ap.add_argument("--dt", type=float, default=0.05, help="step length [s]")
    args = ap.parse_args(argv)
    rows = run(repeat=args.repeat, dt=args.dt)
    print(f"One RK4 step (`integrators.step`, dt = {args.dt} s), best of {args.repeat}; "
          f"Python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}.\n")
    print(format_table(rows))


if __name__ == "__main__":
    main()
