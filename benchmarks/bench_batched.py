"""Issue 14's speed targets: both backends, our own physical limit and the peers, in one process.

Usage::

    python -m benchmarks.bench_batched [--seconds 1] [--rounds 1]
        [--batches 1,4,16,64,256,1024,4096] [--sizes 7,100,1000,10000,100000]
        [--no-peers] [--no-numpy] [--no-startup]
        [--clock wall|cpu] [--json out.json] [--plot out.png]
    python -m benchmarks.bench_batched --replot out.json --plot out.png

Measures, one after another in this process (each rate the fastest 0.1 s window of
``--seconds``, ``bench_env.call_rate``; with ``--rounds R`` the fastest of R rounds), and prints
as markdown tables:

1. **one environment, 7 robots**: our PettingZoo ``ParallelEnv`` (zero residual, the full
   pipeline: actions, actuators, RK4, switching, controller, field, observations, rewards, the
   per-agent dicts) on the compiled (default) and the numpy backend, ``BatchedCore`` with B = 1,
   MPE2 ``simple_spread`` with 7 agents and VMAS with 7 ``KinematicBicycle`` agents at batch 1;
2. **B environments x 7 robots**: ``BatchedCore`` (the arrays of the same pipeline, no dicts) on
   both backends, the bare RK4 step of the same robots (the dynamics alone: compiled,
   ``compiled.equations.rk4_step`` in a numba loop over B x 7 robots on one thread, and numpy,
   ``integrators.step``) and VMAS at the same batch size;
3. **one environment, N robots**: ms per step of ``BatchedCore(1)`` (the array pipeline; a
   ParallelEnv adds N entries to each of its per-agent dicts) on both backends, and peak
   ``tracemalloc`` memory of making, resetting and stepping it three times;
4. the start-up: the first ``envs.pipeline.warm_up()`` with an empty numba cache (compiling
   every driver), a cached start-up and ``import carformation_env`` alone (subprocesses);
5. issue 14's targets (item 6) against these numbers, met or not.

Threads: numba's (``numba.get_num_threads()``, printed; the compiled drivers choose threads from
``compiled.PARALLEL_FROM`` robots per call), torch's set to 1 for VMAS (as VMAS's CPU benchmarks
are usually run; a second thread did not speed it up on this machine). ``--json`` writes the
numbers, ``--plot`` draws cost against B and N. Timings never go into tests.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
import tracemalloc

import numpy as np

from benchmarks.bench_env import bench_mpe2, bench_ours, bench_vmas, call_rate, startup_seconds

BACKENDS = ("compiled", "numpy")


def _core(batch: int, backend: str, n_robots: int = 7):
    from carformation_env.envs.vector import BatchedCore

    if n_robots == 7:
        core = BatchedCore(batch, backend=backend, max_episode_steps=10**9)
    else:  # one large formation: arrowhead chain, perturbed followers, no obstacles
        core = BatchedCore(batch, backend=backend, n_robots=n_robots, formations=("arrowhead",),
                           perturbation={"position": 0.3, "heading": 0.1}, obstacles=[],
                           max_episode_steps=10**9)
    core.reset(list(range(batch)))
    return core, np.zeros((batch, core.n_agents, 2))


def bench_core(seconds: float, batch: int, backend: str, n_robots: int = 7) -> float:
    """``BatchedCore.step`` calls per second with zero residuals (one call if a call after the
    first takes over a quarter of ``seconds``: the numpy backend's largest formations; the
    first call may load cached kernels and is never timed)."""
    core, a = _core(batch, backend, n_robots)
    core.step(a)
    t0 = time.perf_counter()
    core.step(a)
    second = time.perf_counter() - t0
    if second > seconds / 4:
        return 1.0 / second
    return call_rate(lambda: core.step(a), seconds, warmup=2)


def bench_bare_numpy(seconds: float, batch: int) -> float:
    """Calls per second of the numpy RK4 step of (B, 7) cars (``integrators.step``)."""
    from carformation_env import integrators

    state = np.zeros((batch, 7, 5))
    state[..., 4] = 0.5
    control = np.full((batch, 7, 2), 0.1)
    return call_rate(lambda: integrators.step(state, control, 0.05), seconds)


@functools.cache
def _bare_kernel():
    """A numba loop of ``equations.rk4_step`` over every robot (the dynamics alone, one
    thread): our own physical limit for the full pipeline (compiled on first use)."""
    from numba import njit

    from carformation_env.compiled.equations import VEHICLE_KINDS, rk4_step

    kind = VEHICLE_KINDS["dynamic_car"]

    @njit(cache=False)
    def bare(state, control, out, h, mass, il2, wheelbase):
        for b in range(state.shape[0]):
            for i in range(state.shape[1]):
                r = rk4_step(kind, state[b, i, 0], state[b, i, 1], state[b, i, 2],
                             state[b, i, 3], state[b, i, 4], control[b, i, 0],
                             control[b, i, 1], h, mass, il2, wheelbase)
                for c in range(5):
                    out[b, i, c] = r[c]

    return bare


def bench_bare_compiled(seconds: float, batch: int) -> float:
    """Calls per second of the compiled RK4 step of (B, 7) cars (the vehicle of the paper)."""
    from carformation_env.params import VehicleParams

    v = VehicleParams()
    fn = _bare_kernel()
    state = np.zeros((batch, 7, 5))
    state[..., 4] = 0.5
    control = np.full((batch, 7, 2), 0.1)
    out = np.empty_like(state)
    args = (state, control, out, 0.05, v.mass, v.inertia / v.wheelbase ** 2, v.wheelbase)
    return call_rate(lambda: fn(*args), seconds)


def peak_memory_mb(n_robots: int, backend: str) -> float:
    """Peak traced memory [MB] of making, resetting and stepping ``BatchedCore(1)`` 3 times."""
    tracemalloc.start()
    core, a = _core(1, backend, n_robots)
    for _ in range(3):
        core.step(a)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def measure(args: argparse.Namespace) -> dict:
    """One round of every rate measurement (calls per second of the chosen clock)."""
    s = args.seconds
    backends = ("compiled",) if args.no_numpy else BACKENDS
    single: dict = {}
    for be in backends:
        single[f"ours: ParallelEnv, 7 robots, {be}"] = bench_ours(s, backend=be)
    single["ours: BatchedCore B=1 x 7, compiled"] = bench_core(s, 1, "compiled")
    if not args.no_peers:
        mpe = bench_mpe2(s)
        if mpe is not None:
            single["MPE2 simple_spread, 7 agents"] = mpe
        v = bench_vmas(s, 1)
        if v is not None:
            single["VMAS 7 kinematic bicycles, batch 1"] = v
    batched = []
    for b in (int(x) for x in args.batches.split(",")):
        row = {"B": b, "bare_compiled": bench_bare_compiled(s, b),
               "bare_numpy": bench_bare_numpy(s, b),
               "vmas": None if args.no_peers else bench_vmas(s, b)}
        for be in backends:
            row[be] = bench_core(s, b, be)
        batched.append(row)
    sizes = []
    for n in (int(x) for x in args.sizes.split(",")):
        row = {"N": n, "peak_mb": peak_memory_mb(n, "compiled")}
        for be in backends:
            row[be] = bench_core(max(s, 0.5), 1, be, n_robots=n)
        sizes.append(row)
    return {"single": single, "batched": batched, "sizes": sizes}


def best_of(rounds: list[dict]) -> dict:
    """Every rate as the fastest of the rounds (other jobs only slow a round down); memory as
    the largest peak."""
    res = rounds[0]
    res["rounds"] = len(rounds)
    for other in rounds[1:]:
        for name, r in other["single"].items():
            res["single"][name] = max(res["single"].get(name, 0.0), r)
        for table in ("batched", "sizes"):
            for row, o in zip(res[table], other[table], strict=True):
                for key, val in o.items():
                    if key in ("B", "N") or val is None:
                        continue
                    row[key] = max(row[key], val)
    return res


def _fmt(x, spec: str = ",.0f") -> str:
    return "-" if x is None else format(x, spec)


def targets(res: dict) -> list[tuple[str, str, bool | None]]:
    """Issue 14 item 6's targets: ``(target, measured, met)`` (None: not measured)."""
    single, out = res["single"], []
    ours = single["ours: ParallelEnv, 7 robots, compiled"]
    mpe = single.get("MPE2 simple_spread, 7 agents")
    out.append(("ParallelEnv, 7 robots: >= 5,000 steps/s", f"{ours:,.0f} steps/s",
                ours >= 5000))
    out.append(("ParallelEnv, 7 robots: >= 10x MPE2 simple_spread (7 agents)",
                "-" if mpe is None else f"{ours / mpe:.1f}x", None if mpe is None
                else ours / mpe >= 10))
    big = [r for r in res["batched"] if r["B"] >= 256]
    if big:
        rates = ", ".join(f"{7 * r['B'] * r['compiled']:,.0f}" for r in big)
        Bs = " / ".join(str(r["B"]) for r in big)
        out.append((f"batched: >= 1,000,000 robot-steps/s at B >= 256 (B = {Bs})", rates,
                    all(7 * r["B"] * r["compiled"] >= 1e6 for r in big)))
    rows = res["batched"]
    if rows and all(r["vmas"] for r in rows):
        worst = min(rows, key=lambda r: r["compiled"] / r["vmas"])
        out.append(("batched: >= VMAS at every B",
                    f"smallest ours / VMAS {worst['compiled'] / worst['vmas']:.2f} "
                    f"(B = {worst['B']})", worst["compiled"] / worst["vmas"] >= 1.0))
    if big:  # (at small B the bare loop's call is a few us: any env step is far behind)
        worst = max(big, key=lambda r: r["bare_compiled"] / r["compiled"])
        out.append(("batched: within 5x of the compiled bare RK4 (B >= 256)",
                    f"largest bare / ours {worst['bare_compiled'] / worst['compiled']:.1f}x "
                    f"(B = {worst['B']})", worst["bare_compiled"] / worst["compiled"] <= 5.0))
    ms = {r["N"]: 1e3 / r["compiled"] for r in res["sizes"]}
    for n, limit in ((1000, 2.0), (10000, 20.0)):
        if n in ms:
            out.append((f"one environment of {n:,} robots: <= {limit:g} ms per step",
                        f"{ms[n]:.2f} ms", ms[n] <= limit))
    if 10000 in ms and 100000 in ms:
        g = ms[100000] / ms[10000]
        out.append(("one environment of 100,000 robots: linear (cost x10 for N x10; "
                    "met if <= x12.5)", f"x{g:.1f}", g <= 12.5))
    return out


def print_tables(res: dict) -> None:
    import numba

    print(f"clock: {res.get('clock', 'wall')}, best of {res.get('rounds', 1)} round(s) of "
          f"{res.get('seconds', '?')} s per case; numba {numba.__version__} with "
          f"{res.get('threads', '?')} threads (a batch on threads from B x N >= "
          f"{res.get('batch_parallel_from', '?')} robots, one environment from N >= "
          f"{res.get('parallel_from', '?')}); VMAS with 1 torch thread\n")
    single = res["single"]
    print("## One environment, 7 robots\n")
    print("| what | steps/s | us/step |")
    print("|---|---:|---:|")
    for name, r in single.items():
        print(f"| {name} | {r:,.0f} | {1e6 / r:,.1f} |")
    ours7 = single["ours: ParallelEnv, 7 robots, compiled"]
    print()
    for name, r in single.items():
        if name != "ours: ParallelEnv, 7 robots, compiled":
            print(f"* ours (ParallelEnv, compiled) / {name}: {ours7 / r:.2f}")

    print("\n## B environments x 7 robots (robot-steps/s = 7 B x calls/s)\n")
    print("| B | compiled: robot-steps/s | numpy: robot-steps/s | bare RK4 compiled "
          "| bare RK4 numpy | VMAS | compiled / VMAS | bare compiled / compiled |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in res["batched"]:
        k = 7 * r["B"]
        vm = r["vmas"]
        num = r.get("numpy")
        print(f"| {r['B']:,} | {k * r['compiled']:,.0f} | "
              f"{_fmt(None if num is None else k * num)} | {k * r['bare_compiled']:,.0f} | "
              f"{k * r['bare_numpy']:,.0f} | {_fmt(None if vm is None else k * vm)} | "
              f"{_fmt(None if vm is None else r['compiled'] / vm, '.2f')} | "
              f"{r['bare_compiled'] / r['compiled']:.1f} |")

    print("\n## One environment, N robots (BatchedCore(1): the array pipeline)\n")
    print("| N | compiled: ms/step | numpy: ms/step | compiled: robot-steps/s "
          "| numpy / compiled | peak memory [MB] |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in res["sizes"]:
        n, c, num = r["N"], r["compiled"], r.get("numpy")
        print(f"| {n:,} | {1e3 / c:.2f} | {_fmt(None if num is None else 1e3 / num, '.2f')} "
              f"| {n * c:,.0f} | {_fmt(None if num is None else c / num, '.1f')} "
              f"| {r['peak_mb']:.1f} |")
    if res.get("startup"):
        st = res["startup"]
        print(f"\nstart-up: first warm-up with an empty numba cache (compiling every driver, "
              f"imports included) {st['compile']:.1f} s; cached start-up {st['cached']:.1f} s; "
              f"`import carformation_env` alone {st['import']:.1f} s")
    print("\n## Issue 14's targets (item 6)\n")
    print("| target | measured | met? |")
    print("|---|---|---|")
    for name, val, met in targets(res):
        print(f"| {name} | {val} | {'-' if met is None else ('yes' if met else '**no**')} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_batched",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    parser.add_argument("--rounds", type=int, default=1,
                        help="repeat every measurement this many times and keep the fastest "
                             "(spreads each case over minutes on a shared machine)")
    parser.add_argument("--batches", default="1,4,16,64,256,1024,4096")
    parser.add_argument("--sizes", default="7,100,1000,10000,100000")
    parser.add_argument("--no-peers", action="store_true", help="skip MPE2 and VMAS")
    parser.add_argument("--no-numpy", action="store_true", help="skip the numpy backend")
    parser.add_argument("--no-startup", action="store_true",
                        help="skip the compile and start-up times (about two minutes)")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall time, or this process's CPU time (less disturbed by other "
                             "jobs on a shared machine, but blind to numba's other threads)")
    parser.add_argument("--json", default=None, help="write the results to this file")
    parser.add_argument("--plot", default=None, help="draw cost against B and N (PNG)")
    parser.add_argument("--replot", default=None, metavar="JSON",
                        help="only draw --plot from the results of an earlier --json run")
    args = parser.parse_args(argv)
    if args.replot:
        with open(args.replot) as f:
            plot(json.load(f), args.plot or "performance.png")
        return 0
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, got {args.rounds}")
    import numba

    import benchmarks.bench_env as bench_env
    from carformation_env import compiled
    from carformation_env.envs import pipeline

    bench_env.CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    pipeline.warm_up()
    res = best_of([measure(args) for _ in range(args.rounds)])
    res.update(seconds=args.seconds, clock=args.clock, threads=numba.get_num_threads(),
               parallel_from=compiled.core.PARALLEL_FROM,
               batch_parallel_from=compiled.core.BATCH_PARALLEL_FROM)
    if not args.no_startup:
        res["startup"] = startup_seconds()
    print_tables(res)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    if args.plot:
        plot(res, args.plot)
    return 0


def plot(res: dict, path: str) -> None:
    """Cost per step against B (7 robots each) and against N (one environment)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    rows = res["batched"]
    B = np.array([r["B"] for r in rows])

    def line(ax, x, rows, key, style, label):
        if all(r.get(key) for r in rows):
            ax.loglog(x, [1e3 / r[key] for r in rows], style, label=label)

    line(ax1, B, rows, "compiled", "o-", "ours, compiled (full env)")
    line(ax1, B, rows, "numpy", "o:", "ours, numpy (full env)")
    line(ax1, B, rows, "bare_compiled", "s--", "bare RK4, compiled (dynamics)")
    line(ax1, B, rows, "vmas", "^-", "VMAS bicycles")
    ax1.loglog(B, 7e3 * B / 1e6, "-", color="grey", lw=0.8, label="1M robot-steps/s")
    ax1.set_xlabel("B environments (7 robots each)")
    ax1.set_ylabel("ms per batched step")
    ax1.set_title("cost against batch size")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    sz = res["sizes"]
    N = np.array([r["N"] for r in sz])
    line(ax2, N, sz, "compiled", "o-", "ours, compiled: ms per step")
    line(ax2, N, sz, "numpy", "o:", "ours, numpy: ms per step")
    ms = np.array([1e3 / r["compiled"] for r in sz])
    ax2.loglog(N, ms[-1] * N / N[-1], ":", color="grey", label="linear in N (through the last)")
    ax2.set_xlabel("N robots in one environment")
    ax2.set_ylabel("ms per step")
    ax2.set_title("cost against formation size")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
