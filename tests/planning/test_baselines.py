import numpy as np
import pytest

from groundstation.planning.baselines import (
    hover_upper_bound,
    hover_value_map,
    straight_equal_power,
    straight_line_m,
    straight_optimal_power,
)
from groundstation.planning.evaluate import violations


def test_straight_line_constant_speed(paper60):
    q = straight_line_m(paper60)
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    np.testing.assert_allclose(steps, np.hypot(400, 400) / 119)
    np.testing.assert_allclose(q[0], paper60.start_m)
    np.testing.assert_allclose(q[-1], paper60.end_m)


def test_straight_equal_power_capped_and_feasible(paper60):
    b = straight_equal_power(paper60)
    _, _, cap = paper60.channel(b.position_m)
    np.testing.assert_allclose(b.power_w, np.minimum(5.0, cap))
    assert max(violations(paper60, b.position_m, b.power_w).values()) <= 1e-9
    o = straight_optimal_power(paper60)
    assert o.avg_secrecy_bps_hz >= b.avg_secrecy_bps_hz - 1e-12


def test_hover_bound_is_dual_and_at_least_grid(paper60):
    hb = hover_upper_bound(paper60)
    # every point of a fine grid around the optimum is below the bound (lam = 0 here)
    x, y = np.meshgrid(np.linspace(100, 300, 81), np.linspace(-120, 80, 81))
    grid = np.column_stack([x.ravel(), y.ravel()])
    v, _ = hover_value_map(paper60, hb.lam, grid)
    assert np.max(v) + hb.lam * paper60.avg_power_w <= hb.bound_bps_hz + 1e-9
    # and the bound is attained at the reported point
    v0, p0 = hover_value_map(paper60, hb.lam, np.array([hb.point_m]))
    assert v0[0] + hb.lam * paper60.avg_power_w == pytest.approx(hb.bound_bps_hz, abs=1e-9)
    assert p0[0] == pytest.approx(hb.power_w)
