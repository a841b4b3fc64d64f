"""Does the reward rank policies as the evaluation metric does? And how large is each term?

Usage::

    python -m baselines.reward_ranking --seeds 0-7 [--scenarios lag_0.2,lag_0.3] [--out DIR]

Runs a set of fixed residual policies (:data:`POLICIES`) on the evaluation suite's scenarios
(``baselines.evaluate.SUITES["default"]``, evaluation seeds) with the batched core, all policies
and seeds of a scenario in one :class:`~carformation_env.envs.vector.BatchedCore` (one per seed
for the placement families), and prints per scenario each policy's mean RMS formation error and
mean episode return (per agent) under the env's default reward, the pairs of policies the two
order differently among those whose RMS errors differ by more than ``--margin`` (10 %) and by
more than two standard errors of the per-seed paired difference, and the
per-agent-step magnitudes of every reward term under the scripted controller (mean, and the
99th percentile of the step's total). ``--out DIR`` writes the same as ``ranking.json`` and
``ranking.md``. ``tests/envs/test_reward_ranking.py`` runs a part of it.

The policies act from the observation, on the saturated base with ``residual_scale`` equal to the
actuator limits, so that one config serves them all: ``lagcomp:K`` is ``clip(K (base_command -
last_command), -1, 1)`` (the env's ``residual_base="lagcomp"`` to float32 rounding of the
observation), ``lowpass:A`` is ``-A (base_command - last_command)`` (the command pulled towards
the input already applied: what the session-2 PPO policy learned).
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate import SUITES, parse_seeds, scenario_kwargs, t_interval
from baselines.protocol import EVAL_SEED_BASE
from carformation_env.envs.rewards import REWARD_TERMS
from carformation_env.envs.vector import BatchedCore

__all__ = ["POLICIES", "policy_actions", "run_scenario", "discordant_pairs", "main"]

POLICIES: tuple[str, ...] = ("scripted", "lagcomp:1", "lagcomp:1.5", "lagcomp:3", "lagcomp:5",
                             "lowpass:0.5")
"""The fixed policies of the ranking (``scripted`` is the zero residual)."""


def policy_actions(name: str, obs: np.ndarray, slices: dict[str, slice]) -> np.ndarray:
    """Actions ``(..., 2)`` of the fixed policy ``name`` from observations ``(..., D)``."""
    if name == "scripted":
        return np.zeros(obs.shape[:-1] + (2,))
    kind, value = name.split(":")
    d = obs[..., slices["base_command"]].astype(np.float64) - obs[..., slices["last_command"]]
    gain = {"lagcomp": float(value), "lowpass": -float(value)}[kind]
    return np.clip(gain * d, -1.0, 1.0)


def _rollout(kw: dict[str, Any], seeds: Sequence[int], policies: Sequence[str]):
    """Per policy and seed: RMS error, return per agent, and each term's sum per agent."""
    P, S = len(policies), len(seeds)
    core = BatchedCore(P * S, **kw)
    limits = list(core.scenario.actuator.limits)
    assert list(core.config.residual_scale) == limits
    obs, _ = core.reset([EVAL_SEED_BASE + int(s) for _ in policies for s in seeds])
    sl = dict(core.observation_layout)
    err2 = np.zeros((P * S,))
    ret = np.zeros((P * S,))
    terms = np.zeros((len(REWARD_TERMS), P * S))
    step_totals = []
    n = 0
    while True:
        a = np.concatenate([policy_actions(p, obs[k * S:(k + 1) * S], sl)
                            for k, p in enumerate(policies)])
        obs, rew, _, trunc, info = core.step(a)
        err2 += (info["formation_error"] ** 2).mean(axis=1)
        ret += rew.mean(axis=1)
        for t, name in enumerate(REWARD_TERMS):
            terms[t] += info[f"reward_{name}"].mean(axis=1)
        step_totals.append(rew[:S].ravel())  # the scripted policy's agent-steps
        n += 1
        if trunc.all():
            break
    rms = np.sqrt(err2 / n)
    out = {p: {"rms": rms[k * S:(k + 1) * S].tolist(), "return": ret[k * S:(k + 1) * S].tolist(),
               "terms": {name: terms[t, k * S:(k + 1) * S].tolist()
                         for t, name in enumerate(REWARD_TERMS)}}
           for k, p in enumerate(policies)}
    return out, np.concatenate(step_totals), n


def run_scenario(entry: dict[str, Any], seeds: Sequence[int],
                 policies: Sequence[str] = POLICIES) -> dict[str, Any]:
    """Every policy on one suite entry over ``seeds``: per-episode RMS errors and returns, the
    scripted controller's per-step term magnitudes."""
    limits = [1.0, 1.0]  # Table 1's; residual_scale must equal the limits (checked)
    extra = {"residual_base": "saturated", "residual_scale": limits}
    groups = [[s] for s in seeds] if entry.get("family") else [list(seeds)]
    per: dict[str, dict[str, list]] = {p: {"rms": [], "return": [], "terms": {}} for p in policies}
    totals, steps = [], 0
    for g in groups:
        kw = {**scenario_kwargs(entry, g[0]), **extra}
        res, tot, steps = _rollout(kw, g, policies)
        totals.append(tot)
        for p in policies:
            per[p]["rms"] += res[p]["rms"]
            per[p]["return"] += res[p]["return"]
            for name, v in res[p]["terms"].items():
                per[p]["terms"].setdefault(name, []).extend(v)
    scripted = per[policies[0]]["terms"]
    tot = np.concatenate(totals)
    return {
        "name": entry["name"], "seeds": [int(s) for s in seeds], "steps": steps,
        "policies": per,
        "scripted_per_step": {name: float(np.mean(v)) / steps for name, v in scripted.items()},
        "scripted_step_p1": float(np.percentile(tot, 1)),
    }


def discordant_pairs(result: dict[str, Any], margin: float = 0.10, z: float = 2.0
                     ) -> tuple[list, int]:
    """Pairs of policies whose mean returns order them against their mean RMS errors, among
    the *resolvable* pairs: mean RMS errors more than ``margin`` (relative) apart, the mean
    of the per-seed (paired) differences more than ``z`` standard errors from 0 (the closed
    loop is chaotic: under lag 0.3 s one policy's RMS error ranges 1.7-2.8 m over six seeds),
    and the policy with the lower error colliding no more (its mean collision and overlap
    cost at most the other's: else the pair is a trade-off of error against collisions, which
    the reward weighs and the RMS error does not see); and the number of resolvable pairs."""
    per = result["policies"]
    rms = {p: float(np.mean(v["rms"])) for p, v in per.items()}
    ret = {p: float(np.mean(v["return"])) for p, v in per.items()}
    cost = {p: -sum(float(np.mean(v["terms"].get(t, 0.0))) for t in ("collision", "overlap"))
            for p, v in per.items()}  # the terms are penalties (<= 0)
    bad, total = [], 0
    for a, b in itertools.combinations(per, 2):
        lo, hi = sorted((rms[a], rms[b]))
        d = np.asarray(per[a]["rms"], dtype=np.float64) - np.asarray(per[b]["rms"])
        se = float(np.std(d, ddof=1) / np.sqrt(d.size)) if d.size > 1 else 0.0
        better, worse = (a, b) if rms[a] < rms[b] else (b, a)
        if hi > (1.0 + margin) * lo and abs(float(d.mean())) > z * se \
                and cost[better] <= cost[worse]:
            total += 1
            if ret[better] < ret[worse]:
                bad.append((a, b))
    return bad, total


def markdown(results: list[dict[str, Any]], margin: float) -> str:
    lines = ["Mean RMS formation error [m] / mean return per agent-episode, evaluation seeds "
             f"{results[0]['seeds']}; discordant: pairs more than {100 * margin:.0f} % apart in "
             "RMS (and more than 2 standard errors of the paired per-seed difference), the better "
             "one colliding no more, that the return orders the other way.", "",
             "| scenario | " + " | ".join(POLICIES) + " | discordant |",
             "|---|" + "---|" * (len(POLICIES) + 1)]
    for r in results:
        bad, total = discordant_pairs(r, margin)
        per = r["policies"]
        cells = [f"{np.mean(per[p]['rms']):.3f} / {np.mean(per[p]['return']):.0f}"
                 for p in POLICIES]
        lines.append(f"| {r['name']} | " + " | ".join(cells) + f" | {len(bad)}/{total} |")
    lines += ["", "Scripted controller, mean per agent-step of each term, and the 1st percentile "
              "of the step's reward:", "",
              "| scenario | " + " | ".join(REWARD_TERMS) + " | 1 % worst step |",
              "|---|" + "---|" * (len(REWARD_TERMS) + 1)]
    for r in results:
        cells = [f"{r['scripted_per_step'][t]:.3g}" for t in REWARD_TERMS]
        lines.append(f"| {r['name']} | " + " | ".join(cells) + f" | {r['scripted_step_p1']:.3g} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.reward_ranking",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-7", type=parse_seeds,
                    help="evaluation seeds (seed s runs as 10^9 + s), e.g. 0-7")
    ap.add_argument("--scenarios", help="comma-separated names of the default suite's entries")
    ap.add_argument("--margin", type=float, default=0.10)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    entries = SUITES["default"]
    if args.scenarios:
        names = args.scenarios.split(",")
        entries = [e for e in entries if e["name"] in names]
    results = []
    for e in entries:
        results.append(run_scenario(e, args.seeds))
        print(f"{e['name']}: done", flush=True)
    table = markdown(results, args.margin)
    print(table)
    bad = sum(len(discordant_pairs(r, args.margin)[0]) for r in results)
    total = sum(discordant_pairs(r, args.margin)[1] for r in results)
    print(f"discordant pairs over all scenarios: {bad}/{total}")
    summary = {r["name"]: {p: t_interval(v["rms"]) for p, v in r["policies"].items()}
               for r in results}
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "ranking.json").write_text(json.dumps(
            {"results": results, "rms_intervals": summary}, indent=1))
        (args.out / "ranking.md").write_text(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
