"""Leader paths: exact derivatives, bounded acceleration, vectorised in t, dict round trip."""

from __future__ import annotations

import numpy as np
import pytest

from carformation_env.control.paths import PathSpec, path_eval

SPECS = [
    PathSpec("line", start=(1.0, 2.0), heading=0.3, speed=0.7),
    PathSpec("sinusoid", speed=0.5, amplitude=1.5, period=25.0),
    PathSpec("circle", center=(2.0, -1.0), radius=4.0, speed=-0.6),
    PathSpec("polyline", waypoints=((0, 0), (8, 0), (8, 6), (0, 9)), speed=0.5,
             corner_radius=2.0),
]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.kind)
def test_derivatives_match_finite_differences(spec):
    t = np.linspace(-5.0, 60.0, 13001)
    h = t[1] - t[0]
    p, v, a = path_eval(spec, t)
    assert p.shape == v.shape == a.shape == (t.size, 2)
    dv = (p[2:] - p[:-2]) / (2 * h)
    assert np.max(np.abs(dv - v[1:-1])) < 1e-3
    if spec.kind != "polyline":  # the fillet's acceleration jumps at its ends
        da = (v[2:] - v[:-2]) / (2 * h)
        assert np.max(np.abs(da - a[1:-1])) < 1e-3


def test_polyline_constant_speed_bounded_acceleration_continuous():
    spec = SPECS[3]
    t = np.linspace(0, 80, 8001)
    p, v, a = path_eval(spec, t)
    assert np.allclose(np.hypot(*v.T), 0.5)
    assert np.hypot(*a.T).max() <= 0.5**2 / 2.0 + 1e-12
    assert np.max(np.hypot(*np.diff(p, axis=0).T)) <= 0.5 * 0.01 + 1e-9
    assert np.allclose(p[0], (0, 0))


def test_scalar_and_array_time_agree():
    for spec in SPECS:
        t = np.array([[0.0, 3.3], [7.1, 12.0]])
        p, v, a = path_eval(spec, t)
        for idx in np.ndindex(2, 2):
            ps, vs, as_ = path_eval(spec, t[idx])
            assert np.array_equal(ps, p[idx]) and np.array_equal(vs, v[idx])


def test_round_trip_and_errors():
    for spec in SPECS:
        assert PathSpec.from_dict(spec.to_dict()) == spec
    with pytest.raises(ValueError, match="speeed"):
        PathSpec.from_dict({"kind": "line", "speeed": 1})
    with pytest.raises(ValueError, match="kind"):
        PathSpec("spiral")
    with pytest.raises(ValueError, match="waypoints"):
        PathSpec("polyline", waypoints=((0, 0),))
    with pytest.raises(ValueError, match="radius"):
        PathSpec("circle", radius=0.0)
