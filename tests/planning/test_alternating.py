import numpy as np

from groundstation.planning.alternating import alternating
from groundstation.planning.baselines import straight_line_m
from groundstation.planning.evaluate import objective_bps_hz, violations
from groundstation.planning.starts import hover_path_m
from tests.planning.conftest import paper_problem


def test_ao_history_non_decreasing_and_feasible():
    pr = paper_problem(30.0, 5.0)
    seen = []
    for q0 in (straight_line_m(pr), hover_path_m(pr, (250.0, 0.0))):
        r = alternating(pr, q0, max_iter=15, progress=lambda it, f: seen.append(f))
        assert len(r.history) >= 2
        assert np.all(np.diff(r.history) >= 0)
        assert r.history[-1] > r.history[0]
        assert r.history[-1] == objective_bps_hz(pr, r.position_m, r.power_w)
        assert max(violations(pr, r.position_m, r.power_w).values()) <= 1e-9
    assert seen


def test_ao_with_binding_budget_and_peak():
    pr = paper_problem(30.0, 0.05, peak_power_w=0.08)
    r = alternating(pr, hover_path_m(pr, (250.0, 0.0)), max_iter=10)
    assert np.all(np.diff(r.history) >= 0)
    assert np.max(r.power_w) <= 0.08
    assert np.sum(r.power_w) <= pr.budget_w * (1 + 1e-12)
    assert np.sum(r.power_w) >= pr.budget_w * (1 - 1e-6)  # the budget binds here
    assert max(violations(pr, r.position_m, r.power_w).values()) <= 1e-9
