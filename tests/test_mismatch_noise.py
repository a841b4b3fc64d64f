"""Model mismatch (``controller_vehicle``) and sensor noise (``sensor_noise``) of the Scenario."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import carformation_env
from carformation_env import world
from carformation_env.params import VehicleParams
from carformation_env.scenario import PerturbationSpec, Scenario, SensorNoiseSpec, paper_scenario

BASE = paper_scenario(perturbation=PerturbationSpec(0.2, 0.1), duration=5.0)
HEAVY = VehicleParams(mass=7.8, inertia=0.0845)  # true M, I +30% of Table 1
NOISE = SensorNoiseSpec(position=0.02, velocity=0.02, heading=math.radians(1.0),
                        acceleration=0.05)


def _run(sc, seed, steps):
    rng = np.random.default_rng(seed)
    st = world.reset(sc, rng)
    out = []
    for _ in range(steps):
        cmd, ci = world.scripted_command(st, sc, rng=rng)
        st, _ = world.step(st, cmd, sc, ci)
        out.append(np.concatenate((st.robots.ravel(), cmd.ravel())))
    return np.array(out)


def test_mismatch_changes_the_run_and_zero_mismatch_is_the_default_bit_for_bit():
    ref = _run(BASE, 3, 80)
    same = _run(BASE.replace(controller_vehicle=VehicleParams()), 3, 80)
    assert np.array_equal(ref, same)
    # the plant heavier than the controller assumes
    heavy = _run(BASE.replace(vehicle=HEAVY, controller_vehicle=VehicleParams()), 3, 80)
    assert not np.array_equal(ref, heavy) and np.isfinite(heavy).all()
    assert np.abs(heavy - ref).max() > 1e-3
    # only the plant changed (controller_vehicle None: the controller knows the truth): also
    # a different run from the mismatched one
    known = _run(BASE.replace(vehicle=HEAVY), 3, 80)
    assert not np.array_equal(known, heavy)
    assert BASE.replace(vehicle=HEAVY).assumed_vehicle == HEAVY


def _accel_error(sc):
    """max |true centre acceleration under the scripted command - V| (eq 11), followers."""
    st = world.reset(sc, np.random.default_rng(0))
    for _ in range(30):  # steering and speed away from zero
        cmd, ci = world.scripted_command(st, sc)
        st, _ = world.step(st, cmd, sc, ci)
    cmd, ci = world.scripted_command(st, sc)
    assert np.all(np.abs(st.robots[:, 4]) > 0.1)  # no u_min regularisation
    true_acc = world.measured_acceleration(st.robots, cmd, sc.vehicle)
    th = st.robots[:, 2]
    e = np.stack((np.cos(th), np.sin(th)), axis=-1)  # each body's heading
    return np.abs(true_acc - ci.V).max(), ((true_acc - ci.V) * e).sum(-1), (ci.V * e).sum(-1)


def test_eq11_holds_without_mismatch_and_fails_with_it():
    err, _, _ = _accel_error(BASE.replace(controller_vehicle=VehicleParams()))
    assert err < 1e-10
    err, err_t, v_t = _accel_error(BASE.replace(vehicle=HEAVY, controller_vehicle=VehicleParams()))
    # M_true / M_assumed = 1.3: the torque the controller computes for the tangential part
    # V_t moves the heavier body by about V_t / 1.3, 23 % short (w_n and the inertia add to it)
    pushed = np.abs(v_t) > 1e-3
    assert err > 1e-3 and pushed.sum() >= 3
    assert np.all(np.abs(err_t[pushed]) > 0.15 * np.abs(v_t[pushed]))


def test_scripted_command_without_rng_on_a_noisy_scenario_raises_naming_rng():
    sc = BASE.replace(sensor_noise=NOISE)
    st = world.reset(sc, np.random.default_rng(0))
    with pytest.raises(ValueError, match="rng"):
        world.scripted_command(st, sc)
    from carformation_env import batched

    bs = batched.reset(sc, [np.random.default_rng(s) for s in range(2)])
    with pytest.raises(ValueError, match="rng"):
        world.scripted_command(bs, sc, rng=np.random.default_rng(0))  # one per env needed
    with pytest.raises(TypeError, match="rng"):
        world.scripted_command(st, sc, rng=0)
    # all-zero stds are no noise: no generator needed, the default run
    quiet = BASE.replace(sensor_noise=SensorNoiseSpec())
    assert np.array_equal(world.scripted_command(st, quiet)[0], world.scripted_command(st, BASE)[0])


def test_noise_has_the_configured_std_and_only_on_followers():
    sc = BASE.replace(sensor_noise=NOISE)
    rng = np.random.default_rng(11)
    st = world.reset(sc, rng)
    _, exact = world.scripted_command(st, BASE)
    samples = np.array([world.scripted_command(st, sc, rng=rng)[1].measured_predecessor
                        - exact.measured_predecessor for _ in range(400)])  # (400, 7, 7)
    assert np.all(samples[:, 0] == 0.0)  # the leader measures no predecessor
    f = samples[:, 1:].reshape(-1, 7)  # 2400 draws per column
    want = np.array([0.02, 0.02, math.radians(1.0), 0.02, 0.02, 0.05, 0.05])
    sd = f.std(axis=0)
    assert np.all(np.abs(sd / want - 1.0) < 0.1), sd / want  # std error ~1.4%
    assert np.all(np.abs(f.mean(axis=0)) < 0.1 * want)  # ~2 std errors of the mean is 0.04
    assert abs(np.corrcoef(f[:, 0], f[:, 3])[0, 1]) < 0.1  # independent columns


def _env_run(kw, seed, steps=40):
    env = carformation_env.parallel_env(max_episode_steps=steps, **kw)
    obs, _ = env.reset(seed=seed)
    out = [np.stack([obs[a] for a in env.possible_agents])]
    while env.agents:
        obs, _, _, _, _ = env.step({a: np.zeros(2) for a in env.agents})
        out.append(np.stack([obs[a] for a in env.possible_agents]))
    return np.array(out), env.world_state.robots.copy()


def test_noise_reproducible_per_seed_differs_across_seeds_and_leaves_global_rng_alone():
    kw = {"sensor_noise": NOISE.to_dict()}
    np.random.seed(5)  # noqa: NPY002 - the legacy global RNG is what we check
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a_obs, a = _env_run(kw, 0)
    b_obs, b = _env_run(kw, 0)
    c_obs, c = _env_run(kw, 1)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    assert np.array_equal(a, b) and np.array_equal(a_obs, b_obs)
    assert not np.array_equal(a, c)
    q_obs, q = _env_run({}, 0)  # the paper run is deterministic: noise is what moved it
    assert not np.array_equal(a, q) and np.abs(a - q).max() < 0.5
    # the observation's pred_* entries carry the measurement noise at reset; own speed not
    env = carformation_env.parallel_env()
    sl = env.env_spec.layout.slices()
    assert not np.array_equal(a_obs[0][:, sl["pred_position"]], q_obs[0][:, sl["pred_position"]])
    assert np.array_equal(a_obs[0][:, sl["speed"]], q_obs[0][:, sl["speed"]])


def test_new_fields_round_trip_and_unknown_keys_are_errors():
    sc = BASE.replace(vehicle=HEAVY, controller_vehicle=VehicleParams(mass=5.0),
                      sensor_noise=NOISE)
    d = json.loads(json.dumps(sc.to_dict()))
    assert d["controller_vehicle"]["mass"] == 5.0 and d["sensor_noise"]["heading"] == NOISE.heading
    assert Scenario.from_dict(d) == sc
    assert Scenario.from_dict(BASE.to_dict()) == BASE  # None round trips
    for key, bad in (("controller_vehicle", "mas"), ("sensor_noise", "positon")):
        dd = json.loads(json.dumps(d))
        dd[key][bad] = 1.0
        with pytest.raises(ValueError, match=bad) as exc:
            Scenario.from_dict(dd)
        assert key in str(exc.value) and "allowed" in str(exc.value)
    with pytest.raises(ValueError, match="sensor_noise"):
        BASE.replace(sensor_noise={"position": 0.1})  # a dict only through from_dict
    with pytest.raises(ValueError, match="controller_vehicle"):
        BASE.replace(controller_vehicle="table1")
    with pytest.raises(ValueError, match="SensorNoiseSpec.velocity"):
        SensorNoiseSpec(velocity=-0.1)
    # through the env config, as the evaluation suite passes them
    env = carformation_env.parallel_env(vehicle={"mass": 4.2}, controller_vehicle={},
                                        sensor_noise={"position": 0.01})
    assert env.scenario.vehicle.mass == 4.2 and env.scenario.assumed_vehicle.mass == 6.0
    assert env.scenario.noisy and env.scenario.sensor_noise.velocity == 0.0
    with pytest.raises(ValueError, match="sensor_noise"):
        carformation_env.parallel_env(sensor_noise={"heding": 0.01})
