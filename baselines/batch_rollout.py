"""Many scripted runs as one batch: the logs :func:`baselines.paper_run.compute_metrics` reads.

``rollout_batch(scenarios, backend)`` groups the scenarios that differ only in their static or
constant-velocity obstacles (same count), resets each (seed 0), stacks the states and steps every
group as one batch with the scripted command (``carformation_env.compiled.step_world``: the
numpy core or the compiled kernel). Each run's log has the keys of
:func:`baselines.scripted.rollout` that the claims need (``t``, ``robots``, ``mode``,
``formation_error``, ``switch_signal``, ``saturated``, ``steering_limited``, ``body_overlap``,
``nearest_robot_distance``, ``nearest_obstacle_clearance``) with the same row convention (row k:
the state at t_k; the collision-type rows: the step t_k -> t_k+1), so a run gives the same
metrics as ``rollout`` on the same backend (to the backends' tolerance).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from carformation_env import batched, compiled, world
from carformation_env.scenario import Scenario

__all__ = ["rollout_batch", "BACKENDS"]

BACKENDS = compiled.BACKENDS
"""The world-step backends a batch can run on."""


def _group_key(sc: Scenario):
    """Scenarios with equal keys run in one batch (they differ only in static obstacles)."""
    if any(ob.path is not None for ob in sc.obstacles) or sc.noisy:
        return ("single", id(sc))
    return (sc.replace(obstacles=(), name="batch"), len(sc.obstacles))


def _run_group(scs: Sequence[Scenario], backend: str) -> list[dict[str, Any]]:
    sc0 = scs[0]
    const = world.prepare(sc0)
    prep = compiled.prepare_backend(backend, sc0)
    st = batched.stack([world.reset(sc, np.random.default_rng(0)) for sc in scs])
    base, ctl = world.scripted_command(st, sc0, constants=const)
    B, n = st.robots.shape[:2]
    T = sc0.n_steps
    log = {"t": np.zeros((B, T)), "robots": np.zeros((B, T, n, 5)),
           "mode": np.zeros((B, T), np.int64), "formation_error": np.zeros((B, T, n)),
           "switch_signal": np.zeros((B, T))}
    flags = ("saturated", "steering_limited", "body_overlap")
    dists = ("nearest_robot_distance", "nearest_obstacle_clearance")
    for k in flags:
        log[k] = np.zeros((B, T, n), bool)
    for k in dists:
        log[k] = np.zeros((B, T, n))
    for i in range(T):
        log["t"][:, i] = st.t
        log["robots"][:, i] = st.robots
        log["mode"][:, i] = st.mode
        log["formation_error"][:, i] = np.hypot(*np.moveaxis(st.robots[..., :2] - ctl.slot,
                                                             -1, 0))
        log["switch_signal"][:, i] = ctl.switch_signal
        st, si, base, ctl = compiled.step_world(st, base, sc0, prep, ctl, constants=const)
        for k in flags + dists:
            log[k][:, i] = getattr(si, k)
    names = np.array(sc0.formations)
    return [{**{k: v[b] for k, v in log.items()}, "mode_names": names} for b in range(B)]


def rollout_batch(scenarios: Sequence[Scenario], backend: str = compiled.DEFAULT_BACKEND
                  ) -> list[dict[str, Any]]:
    """One log per scenario (in order), the runs batched where they share all but obstacles."""
    compiled.check_backend(backend)
    groups: dict[Any, list[int]] = {}
    for j, sc in enumerate(scenarios):
        if not isinstance(sc, Scenario):
            raise TypeError(f"scenarios[{j}] must be a Scenario, got {type(sc).__name__}")
        groups.setdefault(_group_key(sc), []).append(j)
    out: list[dict[str, Any] | None] = [None] * len(scenarios)
    for idx in groups.values():
        for j, lg in zip(idx, _run_group([scenarios[j] for j in idx], backend), strict=True):
            out[j] = lg
    return out  # type: ignore[return-value]
