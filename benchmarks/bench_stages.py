"""Where a batched step's time goes, stage by stage, against the budgets of issue 6's targets.

Usage::

    python -m benchmarks.bench_stages [--seconds 1] [--batches 1,256,1024,4096] [--clock wall|cpu]
        [--no-peers]

For each batch size B (7 robots per environment, the paper scenario, zero residuals) it times,
one after another in this process, each stage of :meth:`BatchedCore.step
<carformation_env.envs.vector.BatchedCore.step>` called on its own with the inputs of a real
step:

* the bare RK4 step of the dynamics alone (``integrators.step`` on ``(B, 7, 5)``),
* ``world.step``: actuators (eq 13, eq 15, steering limit), RK4, obstacles, switching, the
  collision and distance reports,
* ``world.scripted_command`` at the new state: the controller (slots, blend, tracking law,
  potential field),
* ``world.step_and_command``: both, one after the other (what the core calls),
* ``observe_world``: the observations,
* the whole ``core.step`` (the rest is actions, rewards and infos),

and prints them in ms per call next to the time per call that each target allows: 5,000
steps/s at B = 1 (0.2 ms), 1,000,000 robot-steps/s (``B * 7 / 1e6`` s), and VMAS's time per
call at that B (all-``KinematicBicycle``, 7 agents; when VMAS is installed and not
``--no-peers``). It also counts the Python-level function calls of one step (``cProfile``: numpy
functions and methods included), the per-call overhead that bounds small B.
Timings never go into tests.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np

from benchmarks import bench_env
from benchmarks.bench_env import call_rate


def calls_per_step(fn, n: int = 20) -> float:
    """Python-level function calls (cProfile's count, builtins included) per call of ``fn``."""
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(n):
        fn()
    pr.disable()
    return pstats.Stats(pr).total_calls / n


def stages(seconds: float, batch: int, vmas: bool) -> dict[str, float]:
    """ms per call of each stage at ``batch`` environments (see the module docstring)."""
    from carformation_env import integrators, world
    from carformation_env.envs.actions import actions_to_command
    from carformation_env.envs.pipeline import observe_world
    from carformation_env.envs.vector import BatchedCore

    core = BatchedCore(batch, n_robots=7, max_episode_steps=10**9, backend="numpy")
    spec = core.env_spec
    core.reset(list(range(batch)))
    a = np.zeros((batch, core.n_agents, 2))
    for _ in range(10):  # a few steps into the run, so that the states are not the reset ones
        core.step(a)
    sc, cfg = core.scenario, core.config
    const = world.prepare(sc)  # the scenario's constant tables, as the envs pass them
    W, ctl = core.world, core.ctl
    command = actions_to_command(core.base, core.base_used, W.robots, core.rows, a, cfg,
                                 spec.limits, spec.residual_scale, sc.assumed_vehicle,
                                 spec.u_min)
    W1, sinfo = world.step(W, command, sc, ctl)
    _, ctl1 = world.scripted_command(W1, sc, sinfo.neighbors, rng=core.rngs)
    pairs = None if cfg.robot_sensing_range > world.pair_radius(sc) else sinfo.neighbors

    def obs():
        return observe_world(spec, W1, ctl1, core.base_used, pairs, history=core.history)

    state = np.array(W.robots)
    u = np.full(state.shape[:-1] + (2,), 0.1)
    ms = {
        "bare RK4 (dynamics only)": 1e3 / call_rate(lambda: integrators.step(state, u, sc.dt),
                                                seconds),
        "world.step (actuators, RK4, switching, reports)":
            1e3 / call_rate(lambda: world.step(W, command, sc, ctl, constants=const), seconds),
        "world.scripted_command (controller, field)":
            1e3 / call_rate(lambda: world.scripted_command(W1, sc, sinfo.neighbors, rng=core.rngs,
                                                       constants=const), seconds),
        "world.step_and_command (both)":
            1e3 / call_rate(lambda: world.step_and_command(W, command, sc, ctl, rng=core.rngs,
                                                       constants=const), seconds),
        "observe_world (observations)": 1e3 / call_rate(obs, seconds),
        "core.step (everything)": 1e3 / call_rate(lambda: core.step(a), seconds),
    }
    ms["calls per core.step"] = calls_per_step(lambda: core.step(a))
    if vmas:
        rate = bench_env.bench_vmas(seconds, batch)
        if rate is not None:
            ms["VMAS step (7 kinematic bicycles)"] = 1e3 / rate
    return ms


def table(batch: int, ms: dict[str, float]) -> str:
    total = ms["core.step (everything)"]
    budget = {}
    if batch == 1:
        budget["5,000 steps/s"] = 0.2
    if batch >= 256:
        budget["1M robot-steps/s"] = batch * 7 / 1e6 * 1e3
    if "VMAS step (7 kinematic bicycles)" in ms:
        budget["VMAS"] = ms["VMAS step (7 kinematic bicycles)"]
    lines = [f"### B = {batch:,} ({ms['calls per core.step']:.0f} function calls per step)", "",
             "| stage | ms per call | share of core.step |", "|---|---:|---:|"]
    for name, v in ms.items():
        if name in ("calls per core.step", "VMAS step (7 kinematic bicycles)"):
            continue
        lines.append(f"| {name} | {v:.3f} | {v / total:.0%} |")
    lines += ["", "| target | allowed ms per call | core.step / allowed | bare RK4 / allowed |",
              "|---|---:|---:|---:|"]
    rk4 = ms["bare RK4 (dynamics only)"]
    for name, v in budget.items():
        lines.append(f"| {name} | {v:.3f} | {total / v:.2f} | {rk4 / v:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_stages",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    parser.add_argument("--batches", default="1,256,1024,4096")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    parser.add_argument("--no-peers", action="store_true", help="skip VMAS")
    args = parser.parse_args(argv)
    if args.clock == "cpu":
        bench_env.CLOCK = time.process_time
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    for b in (int(x) for x in args.batches.split(",")):
        print(table(b, stages(args.seconds, b, not args.no_peers)), "\n", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
