"""The vehicle models on the compiled backend: numpy-vs-compiled equivalence for the kinematic
bicycle (and a bicycle controller on the car; the env's, step by step, is
``tests/envs/test_backend.py``, parametrized by the model), the Gymnasium checker, and a clear
error for a model the kernel does not run."""

from __future__ import annotations

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import carformation_env
from carformation_env import compiled, vehicles
from carformation_env.control.paths import PathSpec
from carformation_env.params import VehicleParams
from carformation_env.scenario import paper_scenario
from tests.compiled.test_equivalence import run_lockstep

BIKE = VehicleParams(model="kinematic_bicycle")
_LATE = PathSpec("line", start=(5.0, 0.0), speed=0.5)  # obstacles within 200 steps


def test_bicycle_compiled_equals_numpy_step_by_step():
    _, seen = run_lockstep(paper_scenario(vehicle=BIKE, leader_path=_LATE), 200)
    assert seen["switched"] >= 1 and seen["saturated"] > 0 and seen["limited"] > 0


def test_bicycle_controller_on_the_car_compiled_equals_numpy():
    """A mismatch in kind: the plant is the dynamic car, the controller assumes the bicycle."""
    sc = paper_scenario(controller_vehicle=BIKE, leader_path=_LATE)
    assert (sc.vehicle.model, sc.assumed_vehicle.model) == ("dynamic_car", "kinematic_bicycle")
    _, seen = run_lockstep(sc, 120, seeds=(0, 1))
    assert seen["saturated"] > 0


@pytest.mark.parametrize("mode", ["residual", "torque", "acceleration"])
def test_gymnasium_check_env_with_the_bicycle(mode):
    env = gym.make("CarFormation-v0", action_mode=mode, vehicle={"model": "kinematic_bicycle"})
    assert env.unwrapped.config.scenario.vehicle.model == "kinematic_bicycle"
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_a_model_the_kernel_does_not_run_says_pass_backend_numpy(monkeypatch):
    monkeypatch.setitem(vehicles.MODELS, "frozen",
                        vehicles.get_model("dynamic_car")._replace(name="frozen"))
    sc = paper_scenario(vehicle=VehicleParams(model="frozen"))
    with pytest.raises(ValueError, match=r"scenario\.vehicle\.model 'frozen'.*backend='numpy'"):
        compiled.prepare(sc)
    with pytest.raises(ValueError, match=r"assumed_vehicle\.model 'frozen'.*backend='numpy'"):
        compiled.prepare(paper_scenario(controller_vehicle=VehicleParams(model="frozen")))
    env = carformation_env.parallel_env(vehicle={"model": "frozen"}, backend="numpy")
    assert env.scenario.vehicle.model == "frozen"
    with pytest.raises(ValueError, match="backend='numpy'"):
        carformation_env.parallel_env(vehicle={"model": "frozen"}, backend="compiled")
