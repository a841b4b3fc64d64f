"""The action-mode table (envs/actions.py): one list of names, each mode's command and its
inverse (round trips), the scripted command as each mode's action, the residual bases."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import carformation_env
from carformation_env import world
from carformation_env.envs.actions import (
    ACTION_MODES,
    ACTIONS,
    ActionScales,
    actions_to_command,
    get_action_mode,
    residual_base,
)
from carformation_env.envs.config import EnvConfig
from carformation_env.vehicles import VEHICLE_MODELS


def test_one_list_of_mode_names_used_by_the_config_trainer_and_evaluator(tmp_path, capsys):
    import baselines.evaluate as ev
    from training import train

    assert ACTION_MODES == tuple(ACTIONS) == ("torque", "residual", "acceleration")
    assert [m.code for m in ACTIONS.values()] == list(range(len(ACTIONS)))
    assert all(name == m.name for name, m in ACTIONS.items())
    assert train.MODES is ACTION_MODES
    with pytest.raises(SystemExit):
        ev.main(["--mode", "velocity", "--out", str(tmp_path)])
    assert "choose from " + ", ".join(map(repr, ACTION_MODES)) in capsys.readouterr().err
    with pytest.raises(ValueError, match="action_mode must be one of.*torque.*residual"):
        EnvConfig.from_kwargs(action_mode="velocity")
    with pytest.raises(ValueError, match="action_mode must be one of.*acceleration.*'speed'"):
        get_action_mode("speed")


def _scales(sc, acceleration_scale=0.7):
    return ActionScales(np.asarray(sc.actuator.limits, dtype=np.float64), np.array([0.5, 0.25]),
                        acceleration_scale, sc.assumed_vehicle, 0.1)


@pytest.mark.parametrize("vehicle", VEHICLE_MODELS)
@pytest.mark.parametrize("name", ACTION_MODES)
def test_every_mode_round_trips_between_action_and_command(name, vehicle):
    mode = ACTIONS[name]
    sc = carformation_env.envs.config.EnvConfig().scenario
    s = _scales(sc)._replace(vehicle=dataclasses.replace(sc.assumed_vehicle, model=vehicle))
    rng = np.random.default_rng(4)
    shape = (3, 6)
    robots = np.concatenate([rng.normal(0.0, 3.0, shape + (2,)),
                             rng.uniform(-4.0, 4.0, shape + (1,)),
                             rng.uniform(-0.6, 0.6, shape + (1,)),
                             rng.uniform(-1.0, 2.0, shape + (1,))], axis=-1)  # |u| < u_min too
    assert (np.abs(robots[..., 4]) < s.u_min).any()
    base_used = rng.normal(0.0, 2.0, shape + (2,))
    a = rng.uniform(-1.0, 1.0, shape + (2,))
    command = mode.command(a, base_used, robots, s)
    assert command.shape == shape + (2,) and np.isfinite(command).all()
    np.testing.assert_allclose(mode.action(command, base_used, robots, s), a, rtol=1e-9,
                               atol=1e-12)
    c = rng.normal(0.0, 3.0, shape + (2,))
    np.testing.assert_allclose(mode.command(mode.action(c, base_used, robots, s), base_used,
                                            robots, s), c, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("vehicle", ["dynamic_car", "kinematic_bicycle"])
def test_the_scripted_command_as_each_modes_action(vehicle):
    cfg = EnvConfig.from_kwargs(vehicle={"model": vehicle})
    assert cfg.scenario.assumed_vehicle.model == vehicle
    sc = cfg.scenario
    st = world.reset(sc, np.random.default_rng(2))
    for _ in range(30):  # moving, with some lag state
        cmd, ci = world.scripted_command(st, sc)
        st, _ = world.step(st, cmd, sc, ci)
    base, ci = world.scripted_command(st, sc)
    s = ActionScales.from_config(cfg)
    used = residual_base(base, st.applied, cfg, s.limits)[0]
    acts = {n: m.action(base, used, st.robots, s) for n, m in ACTIONS.items()}
    assert np.array_equal(acts["residual"], np.zeros_like(base))  # raw base: exactly zero
    np.testing.assert_array_equal(acts["torque"], base / s.limits)
    # the inverse of eq (10) at the scripted command is the controller's V of eq (8)
    np.testing.assert_allclose(acts["acceleration"] * s.acceleration_scale, ci.V, rtol=1e-9,
                               atol=1e-12)
    for n, m in ACTIONS.items():
        np.testing.assert_allclose(m.command(acts[n], used, st.robots, s), base, rtol=1e-9,
                                   atol=1e-12)


@pytest.mark.parametrize("name", ACTION_MODES)
def test_base_observed_decides_the_base_command_entry(name):
    env = carformation_env.parallel_env(action_mode=name, max_episode_steps=5)
    assert ("base_command" in env.observation_layout) == ACTIONS[name].base_observed


def test_residual_on_the_saturated_base_keeps_its_authority():
    from carformation_env.actuators import saturate

    lim = np.array([1.0, 1.0])
    base = np.array([[0.0, 0.0], [60.0, -40.0], [0.3, 0.2]])  # robot 1: 60x the limit
    applied = np.array([[0.0, 0.0], [0.5, 0.5], [0.1, 0.4]])
    rows = np.array([1, 2])
    a = np.array([[-1.0, 1.0], [0.5, -0.5]])
    scale = np.array([0.5, 0.25])
    out = {}
    for b in ("raw", "saturated", "lagcomp"):
        cfg = carformation_env.envs.config.EnvConfig.from_kwargs(residual_base=b,
                                                                 lagcomp_gain=2.0)
        used, pre_sat = residual_base(base, applied, cfg, lim)
        out[b] = actions_to_command(base, used, None, rows, a, cfg, lim, scale, None, 0.05)
        if b != "raw":  # eq (13) acted on robot 1's scripted command before the sum
            np.testing.assert_array_equal(pre_sat, [False, True, False])
        else:
            assert pre_sat is None
        np.testing.assert_array_equal(out[b][0], base[0])  # the leader keeps its command
    sat = saturate(base, lim)[0]
    np.testing.assert_array_equal(out["raw"][rows], base[rows] + a * scale)
    np.testing.assert_array_equal(out["saturated"][rows], sat[rows] + a * scale)
    comp = np.clip(2.0 * (sat - applied), -lim, lim)  # the lead compensation, clipped
    np.testing.assert_array_equal(out["lagcomp"][rows], sat[rows] + comp[rows] + a * scale)
    assert np.abs(comp[rows]).max() == 1.0  # robot 1's compensation hit the clip
    # after eq (13) of the actuator chain: on the raw base the residual is lost in 60 N
    raw_sat = saturate(out["raw"], lim)[0][1]
    sat_sat = saturate(out["saturated"], lim)[0][1]
    base_sat = saturate(base, lim)[0][1]
    assert np.abs(raw_sat - base_sat).max() < 0.02
    assert np.abs(sat_sat - base_sat).max() > 0.2
