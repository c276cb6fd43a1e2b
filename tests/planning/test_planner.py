"""Plans of the paper's scenario against an independent reference: the grid-DP global path
polished by the joint solve, and random multi-starts; every exact constraint to 1e-6."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.planning import FEASIBILITY_TOL, PlanProblem, plan
from groundstation.planning.alternating import optimal_power_w
from groundstation.planning.evaluate import avg_secrecy, violations
from groundstation.planning.grid_dp import grid_dp_path_m
from groundstation.planning.joint import joint_solve
from groundstation.planning.starts import hover_path_m
from tests.planning.conftest import paper_problem


def _reference(pr: PlanProblem, seed: int) -> tuple[float, float]:
    """Best value found by starts the planner does not use, and the grid-DP value."""
    rng = np.random.default_rng(seed)
    q_dp, v_dp = grid_dp_path_m(pr, spacing_m=5.0)
    starts = [q_dp]
    while len(starts) < 3:
        q = hover_path_m(pr, (rng.uniform(50, 350), rng.uniform(-150, 150)))
        if q is not None:
            starts.append(q + rng.normal(0, 5.0, q.shape))
    best = -np.inf
    for q0 in starts:
        q, _, _ = joint_solve(pr, q0, optimal_power_w(pr, q0))
        p = optimal_power_w(pr, q)
        if max(violations(pr, q, p).values()) <= FEASIBILITY_TOL:
            best = max(best, avg_secrecy(pr, q, p))
    return best, v_dp


@pytest.mark.slow
@pytest.mark.parametrize("duration_s", [60.0, 70.0, 80.0, 90.0, 100.0])
def test_paper_cases_reach_reference_and_are_feasible(duration_s):
    ref, v_dp = _reference(paper_problem(duration_s, 5.0), seed=int(duration_s))
    for power in (5.0, 10.0):
        pr = paper_problem(duration_s, power)
        r = plan(pr)
        v = violations(pr, r.position_m, r.power_w)
        assert max(v.values()) <= FEASIBILITY_TOL, v
        assert r.avg_secrecy_bps_hz == pytest.approx(
            avg_secrecy(pr, r.position_m, r.power_w), abs=1e-12
        )
        assert r.avg_secrecy_bps_hz >= 0.995 * ref
        assert r.avg_secrecy_bps_hz >= v_dp  # the continuous optimum beats the grid's
        assert r.avg_secrecy_bps_hz <= r.baselines["hover_upper_bound"] + 1e-9
        assert r.avg_secrecy_bps_hz >= 10 * r.baselines["straight_equal_power"]
        assert np.all(np.diff(r.objective_history) >= 0)
        assert r.status == "converged"
        np.testing.assert_allclose(r.time_s, np.arange(pr.n_slots) * 0.5)


def test_longer_missions_do_not_lose():
    vals = [plan(paper_problem(t, 5.0)).avg_secrecy_bps_hz for t in (60.0, 80.0, 100.0)]
    assert vals[0] < vals[1] < vals[2]


def test_ao_method_is_feasible_and_joint_beats_it():
    pr = paper_problem(60.0, 5.0)
    ao = plan(pr, method="ao", starts=("hover",), n_hover_starts=1)
    joint = plan(pr)
    assert ao.method == "ao"
    assert max(violations(pr, ao.position_m, ao.power_w).values()) <= FEASIBILITY_TOL
    assert np.all(np.diff(ao.objective_history) >= 0)
    assert joint.avg_secrecy_bps_hz >= ao.avg_secrecy_bps_hz


def test_peak_limit_and_binding_budget():
    pr = paper_problem(60.0, 0.05, peak_power_w=0.1)
    r = plan(pr)
    assert np.max(r.power_w) <= 0.1 + 1e-12
    assert np.sum(r.power_w) <= pr.budget_w + 1e-9
    assert max(violations(pr, r.position_m, r.power_w).values()) <= FEASIBILITY_TOL
    assert r.avg_secrecy_bps_hz <= r.baselines["hover_upper_bound"] + 1e-9
    assert r.avg_secrecy_bps_hz > r.baselines["straight_optimal_power"]


def test_result_is_json_ready_and_progress_reported(paper60):
    msgs: list[str] = []
    r = plan(paper60, progress=msgs.append)
    d = json.loads(json.dumps(r.to_dict()))
    assert len(d["time_s"]) == 120 and np.shape(d["position_m"]) == (120, 2)
    assert len(d["power_w"]) == 120
    assert set(d["baselines"]) == {
        "straight_equal_power",
        "straight_optimal_power",
        "hover_upper_bound",
    }
    assert any("start" in m for m in msgs)


@pytest.mark.parametrize(
    "kwargs", [dict(method="magic"), dict(starts=()), dict(starts=("x",)), dict(n_hover_starts=-1)]
)
def test_bad_options(paper60, kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        plan(paper60, **kwargs)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(
    pts=st.lists(st.tuples(st.floats(-300, 300), st.floats(-300, 300)), min_size=5, max_size=5),
    power=st.sampled_from([0.01, 1.0, 10.0]),
    peak=st.sampled_from([math.inf, 0.5]),
)
def test_random_scenes_give_feasible_plans(pts, power, peak):
    start, end, bs, bob, eve = pts
    d_min = math.dist(start, end) / 30.0 + 0.5
    duration = max(10.0, math.ceil(d_min * 2 + 1) / 2 + 5.0)
    pr = PlanProblem(
        start_m=start,
        end_m=end,
        bs_m=bs,
        bob_m=bob,
        eve_m=eve,
        altitude_m=100.0,
        duration_s=duration,
        slot_s=0.5,
        vmax_mps=30.0,
        gamma0_per_w=1e8,
        bs_power_w=10.0,
        avg_power_w=power,
        peak_power_w=peak,
    )
    r = plan(pr)
    assert max(violations(pr, r.position_m, r.power_w).values()) <= FEASIBILITY_TOL
    assert r.avg_secrecy_bps_hz >= r.baselines["straight_optimal_power"] - 1e-9
    assert r.avg_secrecy_bps_hz <= r.baselines["hover_upper_bound"] + 1e-6
    assert np.all(np.diff(r.objective_history) >= 0)
