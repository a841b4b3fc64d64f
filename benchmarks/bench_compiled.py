"""The compiled backend against the numpy one, side by side in one process.

Usage::

    python -m benchmarks.bench_compiled [--seconds 0.5] [--batches 1,256,1024,4096]
        [--sizes 1000,10000,100000] [--no-compile-time]
    python -m benchmarks.bench_compiled --robot-cost [--seconds 2]

Prints one markdown table of rates (each the fastest window of ``--seconds`` of wall clock,
``benchmarks.bench_env.call_rate``; read the ratios on a shared machine):

* the ParallelEnv with 7 robots (zero residual, full pipeline): env steps/s, and the world
  step alone (``world.step_and_command`` / ``compiled.step_and_command``) in us per call;
* ``BatchedCore`` with B environments x 7 robots (full pipeline) and the world step alone on
  the same ``(B, 7, ...)`` state: robot-steps/s, with numba's threads and the driver used;
* the compiled env step of that ParallelEnv: ``compiled.entry.env_step`` (packing, the one
  kernel call, the results as NamedTuples) and the kernel call alone, in us;
* one environment of N robots: the world step alone and the full pipeline (``BatchedCore(1)``,
  the ParallelEnv's arrays without the per-agent dicts): ms per step;

then the compile time (first call with an empty numba cache, in a subprocess) and the cached
start-up time (a fresh process loading the cached machine code), unless ``--no-compile-time``.

``--robot-cost`` prints instead the time per robot-step of ``BatchedCore(512)`` x 7 robots
(full pipeline, zero actions, one numba thread) for configurations that leave out parts of the
step (obstacles, the issue-15 terms of the default preset, the action mode), beside the bare
compiled RK4 of the same cars (``bench_batched.bench_bare_compiled``): where the batched rate's
distance from the bare RK4 comes from (docs/performance.md). Timings never go into tests.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.bench_batched import bench_core
from benchmarks.bench_env import bench_ours, call_rate, startup_seconds


def _world_call(backend: str, sc, W, seconds: float, once: bool = False) -> float:
    """Calls per second of the world step alone from the state ``W`` (``once``: of a single
    call, for the slowest cases)."""
    from carformation_env import compiled, world

    base, ctl = world.scripted_command(W, sc)
    if backend == "numpy":
        def call():
            return world.step_and_command(W, base, sc, ctl)
    else:
        prep = compiled.prepare(sc)

        def call():
            return compiled.step_and_command(W, base, prep, ctl)
    if once:
        t0 = time.perf_counter()
        call()
        return 1.0 / (time.perf_counter() - t0)
    return call_rate(call, seconds, warmup=1)


def _kernel_us(seconds: float) -> tuple[float, float]:
    """us per ``compiled.entry.env_step`` of the 7-robot ParallelEnv's state, and per call
    of the kernel alone (its serial driver on the same packed arrays)."""
    import carformation_env
    from carformation_env.compiled import core, entry, kernel
    from carformation_env.compiled import pipeline as cp

    env = carformation_env.parallel_env(backend="compiled", max_episode_steps=10**9)
    env.reset(seed=0)
    spec, st, rng = env.env_spec, env._state, env._rng
    a = np.zeros((spec.n_agents, 2))
    idx = entry.action_index(spec.n_robots, spec.agent_rows)
    whole = 1e6 / call_rate(lambda: entry.env_step(spec.pipeline, st, a, idx, rng), seconds)
    _, _, arrays = core.pack_step(st.world, st.base, spec.prep, st.ctl, rng)
    args = core.kernel_args(spec.prep, arrays)
    n, pl = spec.n_robots, spec.pipeline
    pin = np.zeros((1, n, cp.N_PIN))
    pf, pb = np.empty((1, n, cp.N_PF)), np.empty((1, n, cp.N_PB), dtype=np.bool_)
    obs = np.empty((1, n, int(pl.lay[cp.L_SIZE])), dtype=np.float32)
    nclip = np.empty((1, n), dtype=np.int64)
    full = (pl.q, pl.lay, pl.low, pl.high, idx, a[None], pin, entry._NO_HISTORY,
            entry._NO_HISTORY, pf, pb, obs, nclip, cp.selection_scratch(pl.lay, 1, n), *args)
    assert args[kernel.ROBOTS_ARG].shape[0] == 1
    alone = 1e6 / call_rate(lambda: cp.pipeline_serial(*full), seconds)
    return whole, alone


def _driver(B: int, n: int) -> str:
    from carformation_env import compiled

    return compiled.core.driver(B, n)


ROBOT_COST_CASES = {
    "paper scenario, default preset, residual actions": {},
    "no obstacles": {"obstacles": []},
    "preset paper-literal (no guards, leader wait, look-ahead, swirl)": {"preset": "paper-literal"},
    "torque actions (the scripted command still runs: leader, base, info)":
        {"action_mode": "torque"},
}
"""``--robot-cost``'s configurations: ``BatchedCore`` keyword arguments."""


def robot_cost_table(seconds: float, batch: int = 512) -> list[tuple[str, float]]:
    """``(case, us per robot-step)`` of :data:`ROBOT_COST_CASES` and the bare RK4, on one
    numba thread (restored after)."""
    import numba

    from benchmarks.bench_batched import bench_bare_compiled
    from carformation_env.envs.vector import BatchedCore

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        rows = []
        for name, kw in ROBOT_COST_CASES.items():
            core = BatchedCore(batch, max_episode_steps=10**9, **kw)
            core.reset(list(range(batch)))
            a = np.zeros((batch, core.n_agents, 2))
            rate = call_rate(lambda core=core, a=a: core.step(a), seconds)
            rows.append((name, 1e6 / (rate * batch * 7)))
        rows.append(("bare compiled RK4 of the same cars",
                     1e6 / (bench_bare_compiled(seconds, batch) * batch * 7)))
    finally:
        numba.set_num_threads(threads)
    return rows


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=0.5)
    p.add_argument("--batches", default="1,256,1024,4096")
    p.add_argument("--sizes", default="1000,10000,100000")
    p.add_argument("--no-compile-time", action="store_true")
    p.add_argument("--robot-cost", action="store_true",
                   help="only the time per robot-step by configuration, one thread")
    args = p.parse_args(argv)
    if args.robot_cost:
        print("BatchedCore(512) x 7 robots, one numba thread, fastest windows of "
              f"{args.seconds} s\n\n| case | us per robot-step |\n|---|---:|")
        for name, us in robot_cost_table(args.seconds):
            print(f"| {name} | {us:.2f} |")
        return
    import numba

    from carformation_env import batched, compiled, world
    from carformation_env.envs import pipeline
    from carformation_env.scenario import PerturbationSpec, Scenario, paper_scenario

    pipeline.warm_up()
    threads = numba.get_num_threads()
    s = args.seconds
    rows = []
    num, com = bench_ours(s, backend="numpy"), bench_ours(s, backend="compiled")
    rows.append(("ParallelEnv, 7 robots, full pipeline", "env steps/s", num, com))
    sc = paper_scenario()
    W = world.reset(sc, np.random.default_rng(0))
    num, com = 1e6 / _world_call("numpy", sc, W, s), 1e6 / _world_call("compiled", sc, W, s)
    rows.append(("world step of that env (serial)", "us per call", num, com))
    whole, alone = _kernel_us(s)
    rows.append(("compiled.entry.env_step of that env (pack + kernel)", "us per call",
                 float("nan"), whole))
    rows.append(("its kernel call alone (pipeline_serial)", "us per call", float("nan"),
                 alone))
    for b in (int(x) for x in args.batches.split(",")):
        num, com = 7 * b * bench_core(s, b, "numpy"), 7 * b * bench_core(s, b, "compiled")
        drv = _driver(b, 7)
        rows.append((f"BatchedCore B={b} x 7, full pipeline ({drv})", "robot-steps/s", num,
                     com))
        Wb = batched.reset(sc, [np.random.default_rng(i) for i in range(b)])
        num = 7 * b * _world_call("numpy", sc, Wb, s)
        com = 7 * b * _world_call("compiled", sc, Wb, s)
        rows.append((f"world step B={b} x 7 ({drv})", "robot-steps/s", num, com))
    for n in (int(x) for x in args.sizes.split(",")):
        big = Scenario(n_robots=n, formations=("arrowhead",),
                       perturbation=PerturbationSpec(0.3, 0.1))
        Wn = world.reset(big, np.random.default_rng(0))
        num = 1e3 / _world_call("numpy", big, Wn, s, once=n > 10**4)
        com = 1e3 / _world_call("compiled", big, Wn, s)
        rows.append((f"world step, one env of N={n} ({_driver(1, n)})", "ms per step", num, com))
        num, com = (1e3 / bench_core(s, 1, be, n_robots=n) for be in ("numpy", "compiled"))
        rows.append((f"full pipeline, one env of N={n} ({_driver(1, n)})", "ms per step", num,
                     com))
    print(f"numba {numba.__version__}, {threads} threads (the threaded drivers from "
          f"B x N >= {compiled.BATCH_PARALLEL_FROM}, one env from N >= "
          f"{compiled.PARALLEL_FROM}); fastest windows of {s} s\n")
    print("| case | unit | numpy | compiled | compiled / numpy speed |")
    print("|---|---|---:|---:|---:|")
    for name, unit, num, com in rows:
        speed = com / num if "/s" in unit else num / com
        print(f"| {name} | {unit} | {num:,.1f} | {com:,.1f} | {speed:.2f}x |")
    if not args.no_compile_time:
        st = startup_seconds()
        print(f"\nfirst call, empty cache (compile every driver, incl. imports): "
              f"{st['compile']:.1f} s; cached start-up: {st['cached']:.1f} s (import alone: "
              f"{st['import']:.1f} s)")

if __name__ == "__main__":
    main()
