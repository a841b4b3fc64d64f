"""The compiled entry's inputs: clear errors naming the argument; the prepared tables."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env import compiled, world
from carformation_env.control.formations import frame_lags
from carformation_env.scenario import Scenario, SensorNoiseSpec, paper_scenario


@pytest.fixture(scope="module")
def paper():
    sc = paper_scenario()
    return sc, compiled.prepare(sc), world.reset(sc, np.random.default_rng(0))


def test_prepare_needs_a_scenario():
    with pytest.raises(TypeError, match="scenario must be a Scenario"):
        compiled.prepare({"n_robots": 7})


def test_prepare_packs_the_formations_and_paths(paper):
    sc, prep, _ = paper
    pred, offs = prep.tables[0], prep.tables[1]
    assert pred.shape == (3, 7) and offs.shape == (3, 7, 3)  # mu, and the frame lag
    assert (pred[:, 0] == -1).all() and (offs[:, 0] == 0).all()
    np.testing.assert_array_equal(offs[..., 2], frame_lags(world.prepare(sc).tables))
    assert prep.tables[5].shape == (1, 12)  # the leader's path only
    assert prep.noise_std is None and not prep.sparse


@pytest.mark.parametrize("cmd,match", [
    (np.zeros((6, 2)), r"command must have shape \(7, 2\)"),
    (np.full((7, 2), np.nan), "command must be finite"),
    (np.zeros((7, 3)), r"command must have shape \(\.\.\., 2\)"),
])
def test_bad_command_names_it(paper, cmd, match):
    _, prep, W = paper
    with pytest.raises(ValueError, match=match):
        compiled.step_and_command(W, cmd, prep)


def test_state_of_another_scenario_is_rejected(paper):
    _, prep, _ = paper
    other = Scenario(n_robots=5)
    with pytest.raises(ValueError, match="state.robots must have shape"):
        compiled.step_and_command(world.reset(other, np.random.default_rng(0)),
                                  np.zeros((5, 2)), prep)
    with pytest.raises(TypeError, match="prep must be a CompiledScenario"):
        compiled.step_and_command(world.reset(other, np.random.default_rng(0)),
                                  np.zeros((5, 2)), other)


def test_noise_needs_the_generator(paper):
    sc = paper[0].replace(sensor_noise=SensorNoiseSpec(position=0.1))
    prep = compiled.prepare(sc)
    W = world.reset(sc, np.random.default_rng(0))
    with pytest.raises(ValueError, match="pass rng="):
        compiled.step_and_command(W, np.zeros((7, 2)), prep)


def test_without_control_info_the_signal_is_computed(paper):
    sc, prep, W = paper
    base, ctl = world.scripted_command(W, sc)
    a = compiled.step_and_command(W, base, prep)
    b = compiled.step_and_command(W, base, prep, ctl)
    assert a[0].switch_signal == pytest.approx(b[0].switch_signal, rel=1e-12)
    np.testing.assert_array_equal(a[2], b[2])


def _types(fn) -> set:
    return {tuple(str(t) for t in sig) for sig in fn.signatures}


def test_one_machine_code_per_driver_however_the_env_was_made():
    """numba compiles a driver once per argument type (about a minute each, cold): an env made
    fresh, a pickled copy, a batch and the world API with a read-only state must all reach
    the same specialization (the formations' cached tables are read-only; a pickled copy's
    are not)."""
    import pickle

    import carformation_env
    from carformation_env.compiled import kernel, pipeline
    from carformation_env.envs.vector import BatchedCore

    env = carformation_env.parallel_env(max_episode_steps=50)
    env.reset(seed=0)
    zeros = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    env.step(zeros)
    copy = pickle.loads(pickle.dumps(env))
    copy.step(zeros)
    core = BatchedCore(2, max_episode_steps=50)
    core.reset([0, 1])
    core.step(np.zeros((2, core.n_agents, 2)))
    before = _types(pipeline.pipeline_serial)
    fresh = carformation_env.parallel_env(max_episode_steps=50)
    fresh.reset(seed=1)
    fresh.step(zeros)
    assert _types(pipeline.pipeline_serial) == before

    sc = paper_scenario()
    W = world.reset(sc, np.random.default_rng(0))
    base, ctl = world.scripted_command(W, sc)
    compiled.step_and_command(W, base, compiled.prepare(sc), ctl)
    seen = _types(kernel.step_serial)
    W = W._replace(robots=W.robots.copy())
    W.robots.setflags(write=False)
    compiled.step_and_command(W, base, pickle.loads(pickle.dumps(compiled.prepare(sc))), ctl)
    assert _types(kernel.step_serial) == seen


@pytest.mark.parametrize("module", ["kernel", "pipeline"])
def test_compiled_callees_get_no_literal_integer(module):
    """numba types a literal argument (``f(..., 0, n)``) as a type of its own and compiles the
    callee, with everything it inlines, again for it: a driver that called the phases with
    a literal robot or environment index compiled the whole step a second time (about two
    minutes cold). Every call of a called (not inlined) kernel function passes variables."""
    import ast
    import inspect

    from numba.core.registry import CPUDispatcher

    from carformation_env.compiled import kernel, pipeline

    mod = {"kernel": kernel, "pipeline": pipeline}[module]
    called = {name for name, f in vars(mod).items() if isinstance(f, CPUDispatcher)
              and f.targetoptions.get("inline", "never") != "always"}
    assert {"env_step", "after_step", "command_robots"} & called  # the phases are found
    calls = [node for node in ast.walk(ast.parse(inspect.getsource(mod)))
             if isinstance(node, ast.Call) and getattr(node.func, "id", None) in called
             or isinstance(node, ast.Call) and getattr(node.func, "attr", None) in called]
    assert len(calls) >= 4
    literal = [(ast.unparse(c.func), c.lineno) for c in calls
               if any(isinstance(a, ast.Constant) and isinstance(a.value, int) for a in c.args)]
    assert literal == []
