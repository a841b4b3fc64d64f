"""Property test: random actions, seeds and scenarios never leave the observation Box."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import carformation_env

STEPS_PER_EXAMPLE = 120
EXAMPLES = 20  # 20 x 120 = 2,400 environment steps


@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n_robots=st.integers(2, 9),
    mode=st.sampled_from(["residual", "torque", "acceleration"]),
    n_random=st.integers(0, 6),
    speed=st.floats(0.0, 0.6),
    action_scale=st.sampled_from([1.0, 3.0]),
    leader=st.booleans(),
)
def test_observations_finite_and_inside_their_box(seed, n_robots, mode, n_random, speed,
                                                  action_scale, leader):
    kw = {}
    if n_random:
        kw["random_obstacles"] = {"count": n_random, "region": [1.0, 12.0, -3.0, 3.0],
                                  "speed_range": [0.0, speed]}
    env = carformation_env.parallel_env(
        n_robots=n_robots, action_mode=mode, leader_is_agent=leader,
        max_episode_steps=STEPS_PER_EXAMPLE, **kw)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    steps = 0
    while env.agents and steps < STEPS_PER_EXAMPLE:
        for a, o in obs.items():
            space = env.observation_space(a)
            assert o.dtype == np.float32 and np.isfinite(o).all()
            assert space.contains(o), (a, o[(o < space.low) | (o > space.high)])
        actions = {a: action_scale * rng.uniform(-1, 1, 2) for a in env.agents}
        obs, rew, term, trunc, info = env.step(actions)
        assert all(np.isfinite(r) for r in rew.values())
        steps += 1
    assert steps == STEPS_PER_EXAMPLE
