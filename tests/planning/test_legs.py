"""The straight legs' closed-form reach against linear programs built here (scipy's HiGHS)."""

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from groundstation.planning import legs

from .conftest import paper_problem


def _lp_reach_m(problem, a_par, w_par, moves, *, end_at_rest):
    """The longest distance of ``moves`` moves from rest, by an LP: maximise h * sum(v) under the
    trapezoidal force rows of docs/planning.md and |v| <= vmax (the margins of legs.py)."""
    h, k = problem.slot_s, problem.force_drag_per_s
    amax = a_par * (1 - legs._REL_MARGIN)
    vmax = problem.vmax_mps * (1 - legs._REL_MARGIN)
    rows = []
    for j in range(moves + int(end_at_rest)):  # force from v_j to v_{j+1}, v_0 = v_{m+1} = 0
        r = np.zeros(moves)
        if j < moves:
            r[j] = 1 / h + k / 2
        if j > 0:
            r[j - 1] = -1 / h + k / 2
        rows.append(r)
    a = np.array(rows)
    b_hi = np.full(len(rows), k * w_par + amax)
    b_lo = np.full(len(rows), k * w_par - amax)
    res = linprog(
        -h * np.ones(moves),
        A_ub=np.vstack([a, -a]),
        b_ub=np.concatenate([b_hi, -b_lo]),
        bounds=[(-vmax, vmax)] * moves,
        method="highs",
    )
    assert res.status == 0
    return -res.fun


def _cases(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        model = str(rng.choice(["accel", "thrust"]))
        wind = tuple(rng.uniform(-8, 8, 2)) if model == "thrust" else (0.0, 0.0)
        drag = float(rng.uniform(0.0, 1.5)) if model == "thrust" else 0.0
        accel = float(rng.uniform(1.0, 10.0)) + drag * math.hypot(*wind)
        problem = paper_problem(
            200.0,
            start_m=(0.0, 0.0),
            end_m=(10.0, 0.0),  # a short mission: its own check passes at any of these limits
            model=model,
            accel_max_mps2=accel,
            drag_per_s=drag,
            wind_ne_mps=wind,
            vmax_mps=float(rng.uniform(5.0, 30.0)),
        )
        a = rng.uniform(-300, 300, 2)
        b = a + rng.uniform(-150, 150, 2)
        yield problem, a, b, bool(rng.integers(2)), int(rng.integers(1, 60))


def test_the_closed_form_reach_is_the_lps_longest_leg():
    checked = 0
    for problem, a, b, end_at_rest, moves in _cases(100):
        _, _, a_par, w_par = legs._along(problem, a, b)
        reach = legs._reach_m(problem, a_par, w_par, moves, end_at_rest=end_at_rest)
        if reach is None:
            continue
        lp = _lp_reach_m(problem, a_par, w_par, moves, end_at_rest=end_at_rest)
        assert reach == pytest.approx(lp, rel=1e-7, abs=1e-7)
        checked += 1
    assert checked > 80  # the closed form holds for nearly every case drawn


def test_fewest_moves_is_the_fewest_the_lp_profile_flies():
    """Each answer is feasible for the LP profile of legs.leg_m and one move fewer is not."""
    answered = 0
    for problem, a, b, end_at_rest, _ in _cases(60, seed=2):
        limit = problem.n_slots - 2
        m = legs.fewest_moves(problem, a, b, end_at_rest=end_at_rest, limit=limit)
        if m is None:
            continue
        answered += 1
        fly = dict(end_at_rest=end_at_rest, objective="early")
        assert legs.leg_m(problem, a, b, m, **fly) is not None
        if m > 1:
            assert legs.leg_m(problem, a, b, m - 1, **fly) is None
    assert answered > 40


def test_no_closed_form_where_rest_itself_is_infeasible():
    problem = paper_problem(60.0, model="thrust", accel_max_mps2=5.0, drag_per_s=0.5)
    assert legs._reach_m(problem, 1.0, 3.0, 10, end_at_rest=True) is None  # k w = 1.5 > 1
