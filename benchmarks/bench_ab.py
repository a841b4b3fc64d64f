"""Before/after rates of one checkout against another, interleaved in one shell loop.

Usage::

    python benchmarks/bench_ab.py CASE [--seconds 1] [--clock cpu|wall]

prints one number: calls per second of CASE with the ``carformation_env`` found on
``sys.path`` (so ``PYTHONPATH=/tmp/old python benchmarks/bench_ab.py p7`` measures an old
checkout, e.g. a ``git worktree`` of an earlier commit). It is standalone (only numpy and the
package) so that it runs against any commit. CASE is

* ``p<N>``: ``parallel_env(n_robots=N)`` steps with zero residuals (ParallelEnv, full pipeline);
* ``b<B>``: ``BatchedCore(B)`` calls (7 robots each, zero residuals).

``docs/performance.md`` shows the loop that alternates old and new and the ratios it gave.
Timings never go into tests.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def call_rate(fn, seconds: float, clock) -> float:
    for _ in range(3):
        fn()
    n = 0
    t0 = clock()
    while clock() - t0 < seconds:
        fn()
        n += 1
    return n / (clock() - t0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/bench_ab.py",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("case", help="p<N> (ParallelEnv, N robots) or b<B> (BatchedCore, B envs)")
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    args = parser.parse_args(argv)
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    kind, size = args.case[0], int(args.case[1:])
    if kind == "p":
        import carformation_env

        env = carformation_env.parallel_env(n_robots=size, max_episode_steps=10**9)
        env.reset(seed=0)
        zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
        rate = call_rate(lambda: env.step(zeros), args.seconds, clock)
    elif kind == "b":
        from carformation_env.envs.vector import BatchedCore

        core = BatchedCore(size, n_robots=7, max_episode_steps=10**9)
        core.reset(list(range(size)))
        a = np.zeros((size, core.n_agents, 2))
        rate = call_rate(lambda: core.step(a), args.seconds, clock)
    else:
        parser.error(f"unknown case {args.case!r}")
    print(f"{rate:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
