"""Environment throughput, side by side in one process: ours against peers.

Usage::

    python -m benchmarks.bench_env [--seconds 2] [--batches 1,16,256] [--no-peers]

Prints a markdown table of steps per second (and robot-steps per second) for

* the bare numpy RK4 step of 7 cars (``integrators.step``, the dynamics alone);
* our PettingZoo ParallelEnv with 7 robots (zero residual; and random torques);
* our ParallelEnv with 100 and 1,000 robots (ms per step);
* MPE2 ``simple_spread`` with 7 agents (if ``mpe2`` is installed);
* VMAS with 7 kinematic-bicycle agents at each batch size (if ``vmas`` is installed);

and the ratios of ours to the peers. Timings drift on a shared machine: quote ratios from one run.
Timings never go into tests. The batched simulator (B environments in one call), the batch sweep
against VMAS up to B = 4,096 and the N = 7 ... 10,000 scaling table with peak memory are in
``python -m benchmarks.bench_batched`` (``docs/performance.md``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

CLOCK: Callable[[], float] = time.perf_counter
"""The clock of :func:`call_rate`: wall time (default); ``time.process_time`` counts this process's
CPU time only, which other jobs on a shared machine disturb less."""


WINDOW = 0.1
"""Seconds of :data:`CLOCK` per timing window of :func:`call_rate`."""


def call_rate(fn: Callable[[], object], seconds: float, warmup: int = 5) -> float:
    """Calls per second of ``fn``: the fastest of the windows of about :data:`WINDOW` seconds
    (at least 5) that together take about ``seconds`` of :data:`CLOCK` (after ``warmup`` calls).

    On a shared machine other jobs only ever slow a window down, so the fastest window is the
    least disturbed estimate (the advice of the ``timeit`` documentation); every case, ours and
    the peers', is measured the same way.
    """
    clock = CLOCK
    for _ in range(warmup):
        fn()
    windows = max(5, round(seconds / WINDOW))
    best = 0.0
    for _ in range(windows):
        n, t0 = 0, clock()
        while True:
            fn()
            n += 1
            dt = clock() - t0
            if dt >= seconds / windows:
                break
        best = max(best, n / dt)
    return best


def bench_bare_rk4(seconds: float) -> float:
    from carformation_env import integrators

    state = np.zeros((7, 5))
    state[:, 4] = 0.5
    control = np.full((7, 2), 0.1)
    return call_rate(lambda: integrators.step(state, control, 0.05), seconds)


def bench_ours(seconds: float, n_robots: int = 7, mode: str = "residual",
               random_actions: bool = False, backend: str = "compiled") -> float:
    """ParallelEnv steps per second (zero residual, or uniform random actions)."""
    import carformation_env

    env = carformation_env.parallel_env(n_robots=n_robots, action_mode=mode, backend=backend,
                                        max_episode_steps=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}

    def step():
        acts = ({a: rng.uniform(-1, 1, 2) for a in env.agents} if random_actions else zeros)
        env.step(acts)

    return call_rate(step, seconds)


def _subprocess_seconds(code: str, cache: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    return time.perf_counter() - t0


def startup_seconds() -> dict:
    """The first ``envs.pipeline.warm_up()`` with an empty numba cache (compiling every
    driver), a cached one, and ``import carformation_env`` alone [s] (subprocesses)."""
    code = "from carformation_env.envs import pipeline; pipeline.warm_up()"
    with tempfile.TemporaryDirectory() as cache:
        first = _subprocess_seconds(code, cache)
        again = _subprocess_seconds(code, cache)
        imp = _subprocess_seconds("import carformation_env", cache)
    return {"compile": first, "cached": again, "import": imp}


def bench_mpe2(seconds: float) -> float | None:
    try:  # mpe2 1.2 renamed the scenario simple_spread_v4; earlier releases have v3
        from mpe2 import simple_spread_v4 as simple_spread
    except ImportError:
        try:
            from mpe2 import simple_spread_v3 as simple_spread
        except ImportError:
            return None
    env = simple_spread.parallel_env(N=7, max_cycles=10**9, continuous_actions=True)
    env.reset(seed=0)
    acts = {a: env.action_space(a).sample() for a in env.agents}
    return call_rate(lambda: env.step(acts), seconds)


def _vmas_bicycle_env(batch: int):
    import torch
    import vmas
    from vmas.simulator.core import Agent, Box, World
    from vmas.simulator.dynamics.kinematic_bicycle import KinematicBicycle
    from vmas.simulator.scenario import BaseScenario

    class AllBicycles(BaseScenario):
        def make_world(self, batch_dim, device, **kwargs):
            world = World(batch_dim, device, substeps=1, dt=0.05)
            for i in range(7):
                world.add_agent(Agent(
                    name=f"bicycle_{i}", shape=Box(length=0.3, width=0.2), collide=True,
                    u_range=[1.0, 1.0], max_speed=1.0,
                    dynamics=KinematicBicycle(world, width=0.2, l_f=0.15, l_r=0.15,
                                              max_steering_angle=1.047, integration="rk4")))
            return world

        def reset_world_at(self, env_index=None):
            for i, agent in enumerate(self.world.agents):
                agent.set_pos(torch.tensor([0.0, 0.5 * i]).expand(self.world.batch_dim, 2)
                              if env_index is None else torch.tensor([0.0, 0.5 * i]),
                              batch_index=env_index)

        def observation(self, agent):
            return torch.cat([agent.state.pos, agent.state.vel], dim=-1)

        def reward(self, agent):
            return torch.zeros(self.world.batch_dim)

    torch.set_num_threads(1)
    env = vmas.make_env(AllBicycles(), num_envs=batch, device="cpu", continuous_actions=True,
                        seed=0)
    env.reset()
    acts = [torch.zeros(batch, 2) for _ in range(7)]
    return env, acts


def bench_vmas(seconds: float, batch: int) -> float | None:
    try:
        env, acts = _vmas_bicycle_env(batch)
    except ImportError:
        return None
    return call_rate(lambda: env.step(acts), seconds)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_env",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    parser.add_argument("--batches", default="1,16,256", help="VMAS batch sizes")
    parser.add_argument("--no-peers", action="store_true", help="skip MPE2 and VMAS")
    args = parser.parse_args(argv)
    s = args.seconds

    rows: list[tuple[str, int, float]] = []  # (name, robots per step, steps/s)
    rows.append(("bare numpy RK4 step, 7 cars (dynamics only)", 7, bench_bare_rk4(s)))
    ours7 = bench_ours(s)
    rows.append(("ours: ParallelEnv, 7 robots, zero residual", 7, ours7))
    rows.append(("ours: ParallelEnv, 7 robots, random torques", 7,
                 bench_ours(s, mode="torque", random_actions=True)))
    rows.append(("ours: ParallelEnv, 100 robots", 100, bench_ours(s, n_robots=100)))
    rows.append(("ours: ParallelEnv, 1000 robots", 1000, bench_ours(s, n_robots=1000)))
    peers: dict[str, float] = {}
    if not args.no_peers:
        mpe = bench_mpe2(s)
        if mpe is not None:
            rows.append(("MPE2 simple_spread, 7 agents", 7, mpe))
            peers["MPE2 simple_spread N=7"] = mpe
        for b in (int(x) for x in args.batches.split(",")):
            v = bench_vmas(s, b)
            if v is None:
                break
            rows.append((f"VMAS 7 kinematic bicycles, batch {b}", 7 * b, v))
            peers[f"VMAS batch {b}"] = v

    print("| what | steps/s | ms/step | robot-steps/s |")
    print("|---|---:|---:|---:|")
    for name, n, r in rows:
        print(f"| {name} | {r:,.0f} | {1e3 / r:.3f} | {n * r:,.0f} |")
    if peers:
        print()
        print("| ratio | value |")
        print("|---|---:|")
        for name, v in peers.items():
            if name.startswith("MPE2"):
                print(f"| ours N=7 / {name} (steps/s) | {ours7 / v:.2f} |")
            elif name == "VMAS batch 1":
                print(f"| ours N=7 / {name} (env-steps/s) | {ours7 / v:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
