"""Property test: every plan the controller returns satisfies the polygon constraints."""

from functools import lru_cache

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.control.mpc import MpcConfig, MpcController


@lru_cache(maxsize=64)
def _controller(horizon, vmax_mps, accel_mps2, max_iter):
    return MpcController(
        MpcConfig(horizon=horizon, vmax_mps=vmax_mps, accel_max_mps2=accel_mps2, max_iter=max_iter)
    )


@settings(max_examples=80, deadline=None)
@given(
    horizon=st.sampled_from([1, 3, 8, 20]),
    vmax_mps=st.sampled_from([1.0, 5.0, 30.0]),
    accel_mps2=st.sampled_from([0.5, 2.0, 5.0]),
    max_iter=st.sampled_from([3, 400]),
    angle=st.floats(0.0, 2 * np.pi),
    speed_fraction=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
    scale_m=st.sampled_from([0.1, 10.0, 1000.0]),
    with_drift=st.booleans(),
)
def test_returned_plans_respect_speed_and_dv_polygons(
    horizon, vmax_mps, accel_mps2, max_iter, angle, speed_fraction, seed, scale_m, with_drift
):
    c = _controller(horizon, vmax_mps, accel_mps2, max_iter)
    cons = c.constraints
    # v_prev anywhere in the disc inscribed in the imposed speed polygon (a reachable state)
    v_prev = speed_fraction * cons.vmax_imposed_mps * np.array([np.cos(angle), np.sin(angle)])
    rng = np.random.default_rng(seed)
    x_hat = np.concatenate([rng.normal(size=2) * scale_m, v_prev])
    ref = rng.normal(size=(horizon + 1, 4)) * np.array([scale_m, scale_m, 10.0, 10.0])
    d = rng.normal(size=2) * 3.0 if with_drift else None
    sol = c.solve(x_hat, ref, d)
    assert sol.dv_plan_mps.shape == (horizon, 2)
    # exact check, recomputing the commands from the plan
    v = v_prev + np.cumsum(sol.dv_plan_mps, axis=0)
    for normals, values, sides, radius in (
        (cons.speed_normals, v, c.config.speed_polygon_sides, vmax_mps),
        (cons.accel_normals, sol.dv_plan_mps, c.config.accel_polygon_sides, c.config.dv_max_mps),
    ):
        facet = radius * np.cos(np.pi / sides)
        assert np.abs(values @ normals.T).max() <= facet + 1e-12
        assert np.linalg.norm(values, axis=1).max() <= radius + 1e-12
    np.testing.assert_allclose(sol.v_cmd_mps, v[0], atol=1e-12)
    np.testing.assert_allclose(sol.predicted[1:, 2:], v, atol=1e-9)
