"""Batched throughput and large-formation scaling, side by side in one process with peers.

Usage::

    python -m benchmarks.bench_batched [--seconds 1] [--rounds 1] [--batches 1,16,256,1024,4096]
        [--sizes 7,100,1000,3000,10000] [--no-peers] [--clock wall|cpu] [--json out.json]
        [--plot out.png]
    python -m benchmarks.bench_batched --replot out.json --plot out.png

Prints three markdown tables (wall-clock rates, measured in this process one after another, so
read the ratios rather than the absolute numbers on a shared machine; each rate is the fastest
0.1 s window of its measurement, and with ``--rounds R`` the fastest of R rounds):

1. **one environment, 7 robots**: the bare numpy RK4 step of 7 cars (``integrators.step``, the
   dynamics alone), our PettingZoo ParallelEnv (zero residual, full pipeline), MPE2
   ``simple_spread`` (N = 7) and VMAS with 7 ``KinematicBicycle`` agents at batch 1;
2. **B environments x 7 robots**: our batched core (:class:`carformation_env.envs.vector.
   BatchedCore`: dynamics, actuators, controller, field, switching, observations, rewards, infos)
   against the bare RK4 step on ``(B, 7, 5)`` and VMAS at the same batch size;
3. **one environment, N robots**: ms per ParallelEnv step and peak memory of a reset plus three
   steps (``tracemalloc``; numpy reports its buffers to it).

``--json`` writes the numbers; ``--plot`` draws cost against B and N (matplotlib, Agg).
Timings never go into tests.
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc

import numpy as np

from benchmarks.bench_env import bench_bare_rk4, bench_mpe2, bench_ours, bench_vmas, call_rate


def bench_core(seconds: float, batch: int, n_robots: int = 7) -> float:
    """Batched env-steps (calls) per second of :class:`BatchedCore` with zero residuals."""
    from carformation_env.envs.vector import BatchedCore

    core = BatchedCore(batch, n_robots=n_robots, max_episode_steps=10**9)
    core.reset(list(range(batch)))
    a = np.zeros((batch, core.n_agents, 2))
    return call_rate(lambda: core.step(a), seconds, warmup=2)


def bench_bare_rk4_batch(seconds: float, batch: int) -> float:
    from carformation_env import integrators

    state = np.zeros((batch, 7, 5))
    state[..., 4] = 0.5
    control = np.full((batch, 7, 2), 0.1)
    return call_rate(lambda: integrators.step(state, control, 0.05), seconds)


def peak_memory_mb(n_robots: int) -> float:
    """Peak traced memory [MB] of making, resetting and stepping a ParallelEnv 3 times."""
    import carformation_env

    tracemalloc.start()
    env = carformation_env.parallel_env(n_robots=n_robots, max_episode_steps=10**9)
    env.reset(seed=0)
    zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    for _ in range(3):
        env.step(zeros)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def measure(args: argparse.Namespace) -> dict:
    """One round of every measurement (rates in calls per second of the chosen clock)."""
    s = args.seconds
    res: dict = {"seconds": s, "clock": args.clock, "single": {}, "batched": [], "sizes": []}
    single = res["single"]
    single["bare RK4 step, 7 cars (dynamics only)"] = bench_bare_rk4(s)
    single["ours: ParallelEnv, 7 robots (full pipeline)"] = bench_ours(s)
    single["ours: BatchedCore B=1, 7 robots"] = bench_core(s, 1)
    if not args.no_peers:
        mpe = bench_mpe2(s)
        if mpe is not None:
            single["MPE2 simple_spread, 7 agents"] = mpe
        v = bench_vmas(s, 1)
        if v is not None:
            single["VMAS 7 kinematic bicycles, batch 1"] = v
    for b in (int(x) for x in args.batches.split(",")):
        res["batched"].append({"B": b, "ours_calls": bench_core(s, b),
                               "bare_calls": bench_bare_rk4_batch(s, b),
                               "vmas_calls": None if args.no_peers else bench_vmas(s, b)})
    for n in (int(x) for x in args.sizes.split(",")):
        res["sizes"].append({"N": n, "calls": bench_ours(max(s, 0.5), n_robots=n),
                             "peak_mb": peak_memory_mb(n)})
    return res


def best_of(rounds: list[dict]) -> dict:
    """Every rate as the fastest of the rounds (other jobs only slow a round down); memory as
    the largest peak."""
    res = rounds[0]
    res["rounds"] = len(rounds)
    for other in rounds[1:]:
        for name, r in other["single"].items():
            res["single"][name] = max(res["single"].get(name, 0.0), r)
        for row, o in zip(res["batched"], other["batched"], strict=True):
            for key in ("ours_calls", "bare_calls", "vmas_calls"):
                if o[key] is not None:
                    row[key] = max(row[key], o[key])
        for row, o in zip(res["sizes"], other["sizes"], strict=True):
            row["calls"] = max(row["calls"], o["calls"])
            row["peak_mb"] = max(row["peak_mb"], o["peak_mb"])
    return res


def print_tables(res: dict) -> None:
    print(f"clock: {res['clock']}, best of {res.get('rounds', 1)} round(s)\n")
    single = res["single"]
    print("## One environment, 7 robots\n")
    print("| what | steps/s | ms/step |")
    print("|---|---:|---:|")
    for name, r in single.items():
        print(f"| {name} | {r:,.0f} | {1e3 / r:.3f} |")
    ours7 = single["ours: ParallelEnv, 7 robots (full pipeline)"]
    print()
    for name in ("MPE2 simple_spread, 7 agents", "VMAS 7 kinematic bicycles, batch 1",
                 "bare RK4 step, 7 cars (dynamics only)"):
        if name in single:
            print(f"* ours ParallelEnv N=7 / {name}: {ours7 / single[name]:.2f}")

    print("\n## B environments x 7 robots (env-steps/s = B x batched calls/s)\n")
    print("| B | ours: calls/s | ours: env-steps/s | ours: robot-steps/s | bare RK4 "
          "env-steps/s | VMAS env-steps/s | ours / VMAS |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for row in res["batched"]:
        b, ours, bare, vm = row["B"], row["ours_calls"], row["bare_calls"], row["vmas_calls"]
        vm_s = "-" if vm is None else f"{vm * b:,.0f}"
        ratio = "-" if vm is None else f"{ours / vm:.2f}"
        print(f"| {b} | {ours:,.1f} | {ours * b:,.0f} | {ours * b * 7:,.0f} | {bare * b:,.0f} "
              f"| {vm_s} | {ratio} |")

    print("\n## One environment, N robots (ParallelEnv, full pipeline)\n")
    print("| N | ms/step | robot-steps/s | peak memory [MB] |")
    print("|---:|---:|---:|---:|")
    for row in res["sizes"]:
        n, r = row["N"], row["calls"]
        print(f"| {n:,} | {1e3 / r:.2f} | {n * r:,.0f} | {row['peak_mb']:.1f} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_batched",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    parser.add_argument("--rounds", type=int, default=1,
                        help="repeat every measurement this many times and keep the fastest "
                             "(spreads each case over minutes on a shared machine)")
    parser.add_argument("--batches", default="1,4,16,64,256,1024,4096")
    parser.add_argument("--sizes", default="7,100,1000,3000,10000")
    parser.add_argument("--no-peers", action="store_true", help="skip MPE2 and VMAS")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall time, or this process's CPU time (less disturbed by other "
                             "jobs on a shared machine; torch runs with one thread)")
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
    import benchmarks.bench_env as bench_env

    bench_env.CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    res = best_of([measure(args) for _ in range(args.rounds)])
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
    ax1.loglog(B, [1e3 / r["ours_calls"] for r in rows], "o-", label="ours (full env)")
    ax1.loglog(B, [1e3 / r["bare_calls"] for r in rows], "s--", label="bare RK4 (dynamics)")
    if all(r["vmas_calls"] for r in rows):
        ax1.loglog(B, [1e3 / r["vmas_calls"] for r in rows], "^-", label="VMAS bicycles")
    ax1.set_xlabel("B environments (7 robots each)")
    ax1.set_ylabel("ms per batched step")
    ax1.set_title("cost against batch size")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend()
    sz = res["sizes"]
    N = np.array([r["N"] for r in sz])
    ms = np.array([1e3 / r["calls"] for r in sz])
    ax2.loglog(N, ms, "o-", label="ours: ms per step")
    ax2.loglog(N, ms[-1] * N / N[-1], ":", color="grey", label="linear in N (through the last)")
    ax2b = ax2.twinx()
    ax2b.loglog(N, [r["peak_mb"] for r in sz], "s--", color="C3", label="peak memory [MB]")
    ax2b.set_ylabel("peak memory [MB]")
    ax2.set_xlabel("N robots in one environment")
    ax2.set_ylabel("ms per step")
    ax2.set_title("cost against formation size")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(loc="upper left")
    ax2b.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
