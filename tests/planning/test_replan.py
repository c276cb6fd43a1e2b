"""Replanning the rest of a mission from an estimated state (planning/replan.py).

Every constraint of a new remainder is checked by an evaluation written here from the problem's
definition (numpy only, not evaluate.py): speed, the thrust model's force from the estimated
velocity, end point, power >= 0, causality, and the budget over the WHOLE mission (flown slots
plus the remainder). Also: continuity with the estimated state, never worse than the old
remainder scored from that state, and the default initial velocity keeps the from-rest rows.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from groundstation.mission import load_mission
from groundstation.planning import plan, problem_from_mission
from groundstation.planning.evaluate import violations
from groundstation.planning.feasibility import dynamic_params
from groundstation.planning.replan import remainder_problem, replan
from tests.flying import PAPER

TOL = 1e-6
TILT_MPS2 = 9.80665  # g tan(45 deg)


@pytest.fixture(scope="module")
def paper():
    problem = problem_from_mission(load_mission(PAPER))
    res = plan(problem)
    return problem, res.position_m, res.power_w


def independent_violations(problem, q, p, v0, accel_max_mps2):
    """Largest violation per constraint of a remainder, from the definitions (m, m/s^2, W,
    bps/Hz)."""
    h = problem.slot_s
    q_before = q[0] - np.asarray(v0) * h
    ext = np.vstack([q_before, q] + ([q[-1]] if problem.end_at_rest else []))
    v = np.diff(ext, axis=0) / h
    a = np.diff(v, axis=0) / h
    k = problem.drag_per_s if problem.model == "thrust" else 0.0
    w = np.asarray(problem.wind_ne_mps) if problem.model == "thrust" else np.zeros(2)
    force = np.linalg.norm(a + k * (0.5 * (v[1:] + v[:-1]) - w), axis=1)
    h2 = problem.altitude_m**2
    d_ub = h2 + np.sum((q - np.asarray(problem.bob_m)) ** 2, axis=1)
    d_au = h2 + np.sum((q - np.asarray(problem.bs_m)) ** 2, axis=1)
    g0 = problem.gamma0_per_w
    r_ub = np.log2(1 + g0 * p / d_ub)
    r_au = np.log2(1 + g0 * problem.bs_power_w / d_au)
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    return {
        "speed_m": max(float(np.max(steps)) - problem.vmax_mps * h, 0.0),
        "force_mps2": max(float(np.max(force)) - accel_max_mps2, 0.0),
        "end_m": float(np.linalg.norm(q[-1] - np.asarray(problem.end_m))),
        "nonneg_w": max(-float(np.min(p)), 0.0),
        "causality_bps_hz": max(float(np.max(r_ub - r_au)), 0.0),
    }


def test_default_initial_velocity_is_from_rest(paper):
    problem, q, p = paper
    assert problem.initial_velocity_ne_mps == (0.0, 0.0)
    assert np.all(dynamic_params(problem)[4:] == 0.0)
    # the plan meets the from-rest rows: v_0 = 0 by the independent evaluation
    worst = independent_violations(problem, q, p, (0.0, 0.0), problem.accel_max_mps2)
    assert max(worst.values()) <= TOL


def test_initial_velocity_enters_the_first_force_row(paper):
    problem, q, p = paper
    v0 = (-20.0, 5.0)
    moved = replace(problem, initial_velocity_ne_mps=v0, accel_max_mps2=math.inf)
    # evaluate.py's force for a dynamic copy with that v0, against the hand computation
    dyn = replace(moved, accel_max_mps2=1e6)
    h = problem.slot_s
    a1 = ((q[1] - q[0]) / h - np.asarray(v0)) / h
    k, w = problem.drag_per_s, np.asarray(problem.wind_ne_mps)
    f1 = np.linalg.norm(a1 + k * (0.5 * ((q[1] - q[0]) / h + np.asarray(v0)) - w))
    from groundstation.planning.dynamics import specific_force_mps2

    f = specific_force_mps2(
        q,
        h,
        end_at_rest=dyn.end_at_rest,
        drag_per_s=k,
        wind_ne_mps=tuple(w),
        initial_velocity_ne_mps=v0,
    )
    assert np.linalg.norm(f[0]) == pytest.approx(f1, rel=1e-12)
    assert violations(dyn, q, p)["force_mps2"] == 0.0


@pytest.mark.parametrize(
    ("from_slot", "lag_slots", "catch_up"),
    [(12, 6, None), (24, 8, TILT_MPS2), (60, 4, TILT_MPS2)],
)
def test_replan_from_a_lagging_state_is_feasible_continuous_and_no_worse(
    paper, from_slot, lag_slots, catch_up
):
    problem, q, p = paper
    n, h = problem.n_slots, problem.slot_s
    j = from_slot - lag_slots  # the vehicle is where the plan was lag_slots ago
    state_p, state_v = q[j] + np.array([3.0, -2.0]), (q[j] - q[j - 1]) / h
    res = replan(problem, q, p, from_slot, state_p, state_v, catch_up_accel_mps2=catch_up)
    assert res.accepted, res.reason
    qn, pn = res.position_m, res.power_w
    assert qn.shape == (n - from_slot, 2) and pn.shape == (n - from_slot,)
    # continuity: the remainder starts at the state, with the state's velocity before it
    assert np.allclose(qn[0], state_p, rtol=0, atol=1e-9)  # (a pull-back mix: to an ulp)
    assert np.allclose(res.initial_velocity_ne_mps, state_v, atol=0, rtol=0)
    bound = problem.accel_max_mps2 if catch_up is None else catch_up
    assert res.accel_max_mps2 == bound
    worst = independent_violations(problem, qn, pn, state_v, bound)
    assert max(worst.values()) <= TOL, worst
    # the budget over the whole mission: the flown slots' power plus the remainder's
    assert np.sum(p[:from_slot]) + np.sum(pn) <= problem.budget_w + TOL
    # never worse than the old remainder scored from the same state
    assert res.new_bps_hz >= res.old_bps_hz
    rem = remainder_problem(problem, from_slot, state_p, state_v, np.sum(p[:from_slot]))
    if catch_up is not None:
        rem = replace(rem, accel_max_mps2=catch_up)
    assert max(violations(rem, qn, pn).values()) <= TOL


def test_replan_on_the_plan_changes_little_and_a_late_one_keeps_the_plan(paper):
    problem, q, p = paper
    h = problem.slot_s
    k = 30
    res = replan(problem, q, p, k, q[k], (q[k] - q[k - 1]) / h)
    if res.accepted:  # already optimal from its own state: the gain is tiny
        assert abs(res.gain_bps_hz) < 1e-3
    late = replan(problem, q, p, problem.n_slots - 2, q[-2], (q[-2] - q[-3]) / h)
    assert not late.accepted
    assert np.array_equal(late.position_m, q[-2:]) and np.array_equal(late.power_w, p[-2:])


def test_unreachable_end_keeps_the_plan(paper):
    problem, q, p = paper
    k = 100  # 10 s left, but the vehicle is back at the hover point near Bob
    res = replan(problem, q, p, k, np.array([186.0, -22.0]), np.zeros(2))
    assert not res.accepted and "no remaining problem" in res.reason
    assert np.array_equal(res.position_m, q[k:])


def test_remainder_problem_budget_and_validation(paper):
    problem, q, p = paper
    rem = remainder_problem(problem, 40, q[40], np.zeros(2), float(np.sum(p[:40])))
    assert rem.n_slots == problem.n_slots - 40
    assert rem.budget_w == pytest.approx(problem.budget_w - np.sum(p[:40]), rel=1e-12)
    with pytest.raises(ValueError, match="no budget left"):
        remainder_problem(problem, 40, q[40], np.zeros(2), problem.budget_w)
    fast = remainder_problem(problem, 40, q[40], np.array([100.0, 0.0]), 0.0)
    assert math.hypot(*fast.initial_velocity_ne_mps) <= problem.vmax_mps
