"""baselines.chaos: a zero constant residual is the scripted run; a tiny one is not, later."""

from __future__ import annotations

import numpy as np

from baselines import evaluate as ev
from baselines.chaos import ConstantResidual
from baselines.policies import ZeroResidual

ENTRY = {"name": "lag", "env": {"n_robots": 4, "actuator": {"lag_time_constant": 0.2},
                                "perturbation": {"position": 0.1}}}


def test_zero_constant_is_the_zero_residual_and_a_tiny_one_moves_the_run():
    zero = ZeroResidual()
    zero.env_overrides = ConstantResidual.env_overrides
    a = ev.evaluate(zero, [ENTRY], [0, 1], max_steps=300)
    b = ev.evaluate(ConstantResidual(0.0), [ENTRY], [0, 1], max_steps=300)
    c = ev.evaluate(ConstantResidual(1e-6), [ENTRY], [0, 1], max_steps=300)
    assert [e["metrics"] for e in a["episodes"]] == [e["metrics"] for e in b["episodes"]]
    ra = np.array([e["metrics"]["rms_formation_error"] for e in a["episodes"]])
    rc = np.array([e["metrics"]["rms_formation_error"] for e in c["episodes"]])
    assert not np.array_equal(ra, rc)
