"""Replanning the rest of the mission from an estimated state (issue 10, item 5's pure core):
feasible from the state (checked by the independent evaluation of test_dynamics), within the
budget that is left, and never worse than the old plan's remainder."""

import numpy as np
import pytest

from groundstation.planning import PlanError, plan
from groundstation.planning.replan import EstimatedState, replan
from tests.planning.conftest import paper_problem
from tests.planning.test_dynamics import TOL, limits, worst_violation

H = 0.5


@pytest.fixture(scope="module")
def mission():
    pr = paper_problem(60.0, 10.0, **limits("thrust", 9.0, False))
    r = plan(pr)
    return pr, r.position_m, r.power_w


def _on_plan(q, k, lead_s=0.2):
    """The vehicle exactly on its plan, lead_s before slot k."""
    v = (q[k] - q[k - 1]) / H
    return EstimatedState(t_s=k * H - lead_s, p_ne_m=tuple(q[k] - v * lead_s), v_ne_mps=tuple(v))


def _check(pr, q, p, state, rr):
    sub = rr.problem
    k = rr.first_slot
    assert k == int(np.ceil(state.t_s / H - 1e-9))
    np.testing.assert_allclose(rr.time_s, np.arange(k, pr.n_slots) * H)
    # it starts where the estimate will be at slot k, moving at the estimated velocity
    want = np.asarray(state.p_ne_m) + np.asarray(state.v_ne_mps) * (k * H - state.t_s)
    np.testing.assert_allclose(sub.start_m, want, atol=1e-9)
    assert sub.start_velocity_ne_mps == pytest.approx(state.v_ne_mps)
    v = worst_violation(sub, rr.position_m.tolist(), rr.power_w.tolist())
    assert max(v.values()) <= TOL, v
    assert np.allclose(rr.position_m[-1], pr.end_m)
    # the budget that is left: N P minus what the flown slots were planned to spend
    assert np.sum(rr.power_w) <= pr.n_slots * pr.avg_power_w - np.sum(p[:k]) + 1e-6


@pytest.mark.parametrize("k", [6, 20, 60, 100])
def test_on_plan_replan_is_feasible_and_never_worse(mission, k):
    pr, q, p = mission
    state = _on_plan(q, k)
    rr = replan(pr, q, p, state)
    _check(pr, q, p, state, rr)
    assert rr.old_remainder_bps_hz is not None  # on plan, the old remainder can be flown
    assert rr.avg_secrecy_bps_hz >= rr.old_remainder_bps_hz - 1e-12
    r = np.asarray(q[k:])
    assert rr.old_remainder_bps_hz == pytest.approx(
        _independent_secrecy(pr, r, p[k:]), rel=1e-12
    )


def _independent_secrecy(pr, q, p):
    h2 = pr.altitude_m**2
    out = []
    for qi, pi in zip(q, p, strict=True):
        d_ub = h2 + np.sum((qi - pr.bob_m) ** 2)
        d_ue = h2 + np.sum((qi - pr.eve_m) ** 2)
        g = pr.gamma0_per_w
        out.append(max(np.log2(1 + g * pi / d_ub) - np.log2(1 + g * pi / d_ue), 0.0))
    return float(np.mean(out))


@pytest.mark.parametrize(
    ("k", "dp", "dv"),
    [(20, (5.0, -3.0), (2.0, 1.0)), (60, (10.0, 5.0), (-3.0, 2.0)), (6, (-8.0, 0.0), (-6.0, 0.0))],
)
def test_off_plan_replan_is_feasible_from_the_state(mission, k, dp, dv):
    """A gust or a slow start: the old remainder cannot be flown from there, the replan can,
    and costs little (measured: 0.22 % and 0.02 % less than the old remainder, 1.7 % more when
    the vehicle is ahead of its plan; bound 2 %)."""
    pr, q, p = mission
    on = _on_plan(q, k)
    state = EstimatedState(
        t_s=on.t_s,
        p_ne_m=tuple(np.add(on.p_ne_m, dp)),
        v_ne_mps=tuple(np.add(on.v_ne_mps, dv)),
    )
    rr = replan(pr, q, p, state)
    _check(pr, q, p, state, rr)
    old = replan(pr, q, p, on).old_remainder_bps_hz
    assert rr.avg_secrecy_bps_hz >= 0.98 * old


def test_too_late_to_replan(mission):
    pr, q, p = mission
    with pytest.raises(PlanError, match="t_s"):
        replan(pr, q, p, EstimatedState(t_s=59.4, p_ne_m=tuple(q[-1]), v_ne_mps=(0.0, 0.0)))
