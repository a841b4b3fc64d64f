"""The evaluation harness: known answers, intervals, the suite as data, policies, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

import carformation_env
from baselines import evaluate as ev
from baselines.policies import (
    Policy,
    RandomPolicy,
    SB3Policy,
    ScriptedPolicy,
    ZeroResidual,
    make_policy,
)

IN_FORMATION = {"name": "in_formation", "env": {"n_robots": 3, "obstacles": []}}


class Constant(Policy):
    """A policy with a known constant action (and so a known control effort); the batched
    evaluation calls it through ``Policy.act_batch``'s per-environment default."""

    action_mode = "torque"
    name = "constant"

    def __init__(self, a):
        self.a = np.asarray(a, dtype=np.float32)

    def reset(self, env, seed=None):
        pass

    def act(self, observations):
        return {k: self.a for k in observations}


def test_in_formation_without_obstacles_zero_residual_is_perfect():
    m = ev.run_episode(ZeroResidual(), IN_FORMATION["env"], seed=0, max_steps=60)
    assert m["rms_formation_error"] < 1e-9
    assert m["collision_steps"] == 0 and m["collision_episode"] == 0 and m["overlap_steps"] == 0
    assert m["saturated_fraction"] == 0 and m["control_effort"] < 1e-20
    assert m["leader_tracking_error"] < 1e-9 and m["max_heading_deviation"] < 1e-9
    # the arrowhead's two wing slots: L = 1.6 m at +-135 deg, 2 L sin(45 deg) apart
    assert m["min_separation"] == pytest.approx(1.6, abs=1e-9)


def test_constant_torque_policy_has_its_known_effort():
    env = {"n_robots": 3, "obstacles": [], "actuator": {"lag_time_constant": 0.0}}
    m = ev.run_episode(Constant([0.5, 0.0]), env, seed=0, mode="torque", max_steps=40)
    assert m["control_effort"] == pytest.approx(0.25, abs=1e-12)
    assert m["saturated_fraction"] == 0
    m1 = ev.run_episode(Constant([0.0, 0.0]), env, seed=0, mode="torque", max_steps=40)
    assert m1["control_effort"] == 0.0 and m1["rms_formation_error"] > 0  # no control: drifts


def test_a_collision_is_counted():
    # robot_1 starts 0.15 m from an obstacle (< R_o): every step is a collision (it stays alive)
    env = {"n_robots": 3, "obstacles": [{"position": [-1.13, 1.58], "radius": 0.3}]}
    m = ev.run_episode(ZeroResidual(), env, seed=0, max_steps=3)
    assert m["collision_episode"] == 1 and m["collision_steps"] >= 1


def test_t_interval_known_values():
    r = ev.t_interval([1.0, 2.0, 3.0])
    assert r["mean"] == 2.0 and r["n"] == 3
    assert r["high"] - 2.0 == pytest.approx(4.3027 / np.sqrt(3), rel=1e-4)
    assert ev.t_interval([5.0, 5.0])["low"] == 5.0
    assert ev.t_interval([7.0])["high"] == 7.0
    assert ev._t975(60) == pytest.approx(2.0003, abs=1e-3)  # beyond the table


def test_parse_seeds():
    assert ev.parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    with pytest.raises(ValueError):
        ev.parse_seeds("5-2")


def test_suite_is_data_placements_seeded_and_held_out():
    names = [e["name"] for e in ev.SUITES["default"]]
    assert {"paper", "lag_0.2", "lag_0.3", "placement_flanked", "placement_single",
            "crossing_0.5"} <= set(names)
    lag = next(e for e in ev.SUITES["default"] if e["name"] == "lag_0.3")
    assert carformation_env.parallel_env(**lag["env"]).scenario.actuator.lag_time_constant == 0.3
    fl = next(e for e in ev.SUITES["default"] if e["name"] == "placement_flanked")
    single = next(e for e in ev.SUITES["default"] if e["name"] == "placement_single")
    a, b, c = (ev.scenario_kwargs(fl, s)["obstacles"] for s in (0, 0, 1))
    assert a == b and a != c and len(a) == 3
    assert ev.scenario_kwargs(single, 0)["obstacles"] == a[:1]  # same centre draw, no flanks
    cr = next(e for e in ev.SUITES["default"] if e["name"] == "crossing_0.5")
    ob = ev.scenario_kwargs(cr, 3)["obstacles"][0]
    assert abs(ob["velocity"][1]) == 0.5
    t_cross = -ob["position"][1] / ob["velocity"][1]
    assert 14.0 <= t_cross <= 22.0
    for entry in ev.SUITES["default"]:  # every entry builds an env
        carformation_env.parallel_env(**ev.scenario_kwargs(entry, 0))
    res = ev.evaluate(ZeroResidual(), [IN_FORMATION], seeds=[0, 1], max_steps=2)
    assert [e["seed"] for e in res["episodes"]] == [0, 1]
    assert res["eval_seed_base"] == ev.EVAL_SEED_BASE


def test_scripted_and_zero_agree_in_residual_mode_and_random_differs():
    kw = {"n_robots": 4}
    z = ev.run_episode(ZeroResidual(), kw, seed=0, max_steps=30)
    s = ev.run_episode(ScriptedPolicy(), kw, seed=0, max_steps=30)
    r = ev.run_episode(RandomPolicy(0), kw, seed=0, max_steps=30)
    assert z == s and r != z
    # torque mode: the scripted command normalised, the same run where nothing saturates
    t = ev.run_episode(ScriptedPolicy(), IN_FORMATION["env"], seed=0, mode="torque",
                       max_steps=30)
    assert t["rms_formation_error"] < 1e-9


def test_sb3_policy_of_zero_initialised_model_is_the_zero_residual(tmp_path):
    pytest.importorskip("stable_baselines3")
    from training import train

    cfg = {**train.load_config(None), "n_envs": 1,
           "env": {"n_robots": 3, "max_episode_steps": 20},
           "ppo": {"n_steps": 16, "batch_size": 16, "policy_kwargs": {"net_arch": [8]}}}
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(train.make_env(cfg, seed=0))
    model = train.build_model(cfg, venv)
    model.save(tmp_path / "model.zip")
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    pol = make_policy(str(tmp_path / "model.zip"))
    assert isinstance(pol, SB3Policy) and pol.stats_path is not None
    kw = {"n_robots": 3}
    assert ev.run_episode(pol, kw, 0, max_steps=25) == ev.run_episode(ZeroResidual(), kw, 0,
                                                                      max_steps=25)


def test_cli_writes_table_json_and_plot(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "ev"
    assert ev.main(["--policy", "zero", "--seeds", "0-1", "--scenarios", "paper,crossing_0.5",
                    "--max-steps", "4", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert set(res["summary"]) == {"paper", "crossing_0.5", "all"}
    assert res["summary"]["all"]["rms_formation_error"]["n"] == 4
    md = (out / "results.md").read_text()
    assert "| paper | 2 |" in md and "RMS form. err" in md
    assert (out / "metrics.png").stat().st_size > 1000


def test_sb3_policy_is_evaluated_with_its_training_interface(tmp_path):
    pytest.importorskip("stable_baselines3")
    import yaml

    from training import train

    cfg = {**train.load_config(None), "n_envs": 1, "vec_normalize": None,
           "env": {"n_robots": 3, "n_obstacles_observed": 2, "residual_scale": [1.0, 0.25]},
           "ppo": {"n_steps": 16, "batch_size": 16, "policy_kwargs": {"net_arch": [8]}}}
    model = train.build_model(cfg, train.make_env(cfg, seed=0))
    model.save(tmp_path / "model.zip")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    pol = make_policy(str(tmp_path / "model.zip"))
    assert pol.action_mode == "residual" and pol.stats_path is None
    assert pol.env_overrides == {"n_obstacles_observed": 2, "residual_scale": [1.0, 0.25]}
    # the suite's env has the default 4 observed obstacles; the overrides make the shapes agree
    res = ev.evaluate(pol, [{"name": "paper", "env": {"n_robots": 3}}], seeds=[0], max_steps=3)
    assert res["summary"]["paper"]["collision_steps"]["n"] == 1
    with pytest.raises(ValueError, match="expects observations"):
        ev.run_episode(pol, {"n_robots": 3}, 0, max_steps=2)


def test_compare_pairs_episodes_and_reports_the_change(tmp_path):
    suite = [{"name": "drift", "env": {"n_robots": 3, "obstacles": [],
                                       "perturbation": {"position": 0.3}}}]
    a = ev.evaluate(ZeroResidual(), suite, seeds=[0, 1, 2], max_steps=10)
    b = ev.evaluate(RandomPolicy(1), suite, seeds=[1, 2, 3], max_steps=10)
    table = ev.compare(a, a)
    assert "| drift | 3 |" in table and "(+0%; [+0, +0])" in table
    assert "| drift | 2 |" in ev.compare(a, b)  # only seeds 1 and 2 are shared
    for name, res in (("a", a), ("b", b)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps(res))
    assert ev.main(["--compare", str(tmp_path / "a"), str(tmp_path / "b"),
                    "--out", str(tmp_path / "c")]) == 0
    assert "random" in (tmp_path / "c" / "compare.md").read_text()


def test_suite_mismatch_and_noise_entries():
    entries = {e["name"]: e for e in ev.SUITES["default"]}
    for name, factor in (("mismatch_+30", 1.3), ("mismatch_-30", 0.7)):
        sc = carformation_env.parallel_env(**ev.scenario_kwargs(entries[name], 0)).scenario
        assumed = sc.assumed_vehicle
        assert (assumed.mass, assumed.inertia) == (6.0, 0.065)  # Table 1
        assert sc.vehicle.mass == pytest.approx(factor * 6.0)
        assert sc.vehicle.inertia == pytest.approx(factor * 0.065)
    sc = carformation_env.parallel_env(**ev.scenario_kwargs(entries["sensor_noise"], 0)).scenario
    sn = sc.sensor_noise
    assert sc.noisy and (sn.position, sn.velocity) == (0.02, 0.02)
    assert sn.heading == pytest.approx(np.radians(1.0))


@pytest.mark.parametrize("mode", ["torque", "acceleration"])
def test_scripted_policy_reproduces_the_scripted_run_in_every_mode(mode):
    kw = dict(obstacles=[], perturbation={"position": 0.02, "heading": 0.01},
              max_episode_steps=200)
    ref = carformation_env.parallel_env(action_mode="residual", **kw)
    env = carformation_env.parallel_env(action_mode=mode, **kw)
    ref.reset(seed=4)
    obs, _ = env.reset(seed=4)
    pol = ScriptedPolicy()
    pol.reset(env, seed=4)
    moved = 0.0
    while env.agents:
        ref.step({a: np.zeros(2) for a in ref.agents})
        obs, *_ = env.step(pol.act(obs))
        moved = max(moved, float(np.abs(env.base_command).max()))
    assert moved > 1e-3  # the controller did act
    np.testing.assert_allclose(env.world_state.robots, ref.world_state.robots, atol=1e-6)


def test_lag_compensation_reaches_the_scripted_command_in_one_step():
    import math

    from baselines.policies import LagCompensation
    from carformation_env.actuators import saturate

    tau_f, dt = 0.2, 0.05
    a = math.exp(-dt / tau_f)
    pol = make_policy(f"lagcomp:{a / (1 - a)!r}")
    assert isinstance(pol, LagCompensation)
    kw = dict(n_robots=4, obstacles=[], actuator={"lag_time_constant": tau_f},
              perturbation={"position": 0.05, "heading": 0.02}, max_episode_steps=60,
              **pol.env_overrides)
    env = carformation_env.parallel_env(**kw)
    obs, _ = env.reset(seed=4)
    pol.reset(env, 4)
    hits = 0
    for _ in range(60):
        lim = np.asarray(env.scenario.actuator.limits)
        target = saturate(env.base_command, lim)[0]
        act = pol.act(obs)
        obs, _, _, _, info = env.step(act)
        for ag, i in info.items():
            r = env.agent_name_mapping[ag]
            if not i["saturated"] and np.abs(act[ag]).max() < 1.0:  # nothing clipped the lead
                # up to the float32 rounding of the action
                np.testing.assert_allclose(i["applied_command"], target[r], rtol=0, atol=1e-7)
                hits += 1
    assert hits > 30
    # k = 0 is the zero residual, i.e. the scripted run
    zero = ev.run_episode(make_policy("lagcomp:0"), kw, 4)
    ref = ev.run_episode(ZeroResidual(), kw, 4)
    assert zero == ref
    with pytest.raises(ValueError, match="lagcomp"):
        make_policy("lagcomp:x")


def test_select_entries_picks_by_name_in_suite_order_and_names_the_allowed():
    assert ev.select_entries("default", None) == ev.SUITES["default"]
    picked = ev.select_entries("default", " sensor_noise, paper ")
    assert [e["name"] for e in picked] == ["paper", "sensor_noise"]
    with pytest.raises(SystemExit, match="lag_0.7.*lag_0.2"):
        ev.select_entries("default", "paper,lag_0.7")


def test_validation_and_test_splits_draw_other_seeds_and_placements():
    entry = {"name": "placement_single", "env": {"n_robots": 3}, "family": "paper_offsets",
             "family_kwargs": {"flanking": False}}
    assert ev.scenario_kwargs(entry, 0) != ev.scenario_kwargs(entry, 0, ev.VALIDATION_SEED_BASE)
    a = ev.evaluate(ZeroResidual(), [entry], seeds=[0, 1], max_steps=5)
    b = ev.evaluate(ZeroResidual(), [entry], seeds=[0, 1], max_steps=5, split="validation")
    assert a["eval_seed_base"] == ev.EVAL_SEED_BASE and b["split"] == "validation"
    assert b["eval_seed_base"] == ev.VALIDATION_SEED_BASE
    with pytest.raises(ValueError, match="split"):
        ev.evaluate(ZeroResidual(), [entry], seeds=[0], split="train")


def test_a_batch_of_seeds_gives_each_episode_its_own_run():
    kw = {"n_robots": 3, "perturbation": {"position": 0.3, "heading": 0.1}}
    together = ev.run_batch(RandomPolicy(0), kw, [5, 6], max_steps=20)
    alone = ev.run_batch(ZeroResidual(), kw, [6], max_steps=20)
    zero_pair = ev.run_batch(ZeroResidual(), kw, [5, 6], max_steps=20)
    assert together[0] != together[1]
    # with a zero residual the batch's environment 1 is the single run of seed 6
    for k, v in alone[0].items():
        assert zero_pair[1][k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


def test_seeds_to_resolve_grows_with_the_spread_of_the_paired_differences():
    a = [1.0, 1.0, 1.0, 1.0]
    assert ev.seeds_to_resolve(a, [0.9, 0.9, 0.9, 0.9]) == 2  # no spread: the minimum
    narrow = ev.seeds_to_resolve(a, [0.8, 1.0, 0.9, 1.1])
    wide = ev.seeds_to_resolve(a, [0.2, 1.8, 0.5, 1.5])
    assert narrow < wide
    sd = np.std(np.array([0.2, 1.8, 0.5, 1.5]) - 1.0, ddof=1)
    assert wide == int(np.ceil((1.96 * sd / 0.1) ** 2))
    assert ev.seeds_to_resolve([1.0], [2.0]) is None


def test_a_family_runs_as_one_batch_with_each_seeds_obstacles():
    entry = next(e for e in ev.SUITES["default"] if e["name"] == "placement_flanked")
    entry = {**entry, "env": {"n_robots": 4}}
    res = ev.evaluate(ZeroResidual(), [entry], seeds=[0, 1, 2], max_steps=400)
    for e in res["episodes"]:
        kw = ev.scenario_kwargs(entry, e["seed"])
        alone = ev.run_batch(ZeroResidual(), kw, [ev.EVAL_SEED_BASE + e["seed"]],
                             max_steps=400)[0]
        for k, v in alone.items():  # batch and single agree (to rounding, not bit for bit)
            assert e["metrics"][k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    assert len({e["metrics"]["rms_formation_error"] for e in res["episodes"]}) == 3


def test_layouts_are_checked():
    from carformation_env.envs.vector import BatchedCore

    core = BatchedCore(2, n_robots=3)
    with pytest.raises(ValueError, match="layouts"):
        core.reset([0, 1], layouts=[[]])
    with pytest.raises(ValueError, match="3 obstacles"):
        core.reset([0, 1], layouts=[[], []])


def test_the_backend_can_be_chosen_and_the_two_agree_over_a_short_run():
    kw = {"n_robots": 3, "perturbation": {"position": 0.3}}
    a = ev.run_batch(ZeroResidual(), kw, [3], max_steps=40, backend="numpy")[0]
    b = ev.run_batch(ZeroResidual(), kw, [3], max_steps=40, backend="compiled")[0]
    for k, v in a.items():
        assert b[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    with pytest.raises(ValueError, match="backend"):
        ev.run_batch(ZeroResidual(), kw, [3], max_steps=2, backend="jax")
