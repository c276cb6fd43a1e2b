"""The SCA surrogate of the trajectory sub-problem is an inner approximation, tight at q^r."""

import numpy as np
import pytest

from groundstation.planning.alternating import optimal_power_w
from groundstation.planning.baselines import straight_line_m
from groundstation.planning.evaluate import objective_bps_hz, plan_rates, violations
from groundstation.planning.starts import hover_path_m
from groundstation.planning.trajectory import (
    surrogate_function,
    surrogate_parameters,
    trajectory_sca_step,
)
from tests.planning.conftest import paper_problem

L = 100.0


def _eval(problem, q, theta, q_ref, p):
    n = problem.n_slots
    x = np.concatenate([(q / L).ravel(order="F"), theta / L**2])
    f, g = surrogate_function(n)(x, surrogate_parameters(problem, q_ref, p))
    g = np.asarray(g).ravel()
    return -float(f), g[: n - 1], g[n - 1 : 2 * n - 1], g[2 * n - 1 :]


def _problem():
    return paper_problem(30.0, 5.0)  # N = 60, keeps the checks small


def test_surrogate_tight_at_reference():
    pr = _problem()
    q = hover_path_m(pr, (300.0, 50.0))
    p = optimal_power_w(pr, q)
    theta = np.sum((q - np.asarray(pr.eve_m)) ** 2, axis=1)
    val, _, g_theta, g_caus = _eval(pr, q, theta, q, p)
    assert val == pytest.approx(objective_bps_hz(pr, q, p), abs=1e-12)
    np.testing.assert_allclose(g_theta, 0.0, atol=1e-12)
    # the power step puts p at the causality cap where it is positive: (21) is tight there
    assert np.all(g_caus <= 1e-9)


def test_surrogate_is_a_lower_bound_and_constraints_are_inner():
    pr = _problem()
    rng = np.random.default_rng(7)
    q_ref = hover_path_m(pr, (300.0, 50.0))
    p = optimal_power_w(pr, q_ref)
    checked = 0
    for _ in range(50):
        q = q_ref + rng.normal(0, 40.0, q_ref.shape)
        q_e = np.asarray(pr.eve_m)
        # largest theta allowed by (20): the tangent of ||q - eve||^2 at q_ref
        tangent = np.sum((q_ref - q_e) ** 2, axis=1) + 2 * np.sum((q_ref - q_e) * (q - q_ref), 1)
        if np.any(tangent < 0):
            continue  # no theta >= 0 is feasible in that slot: outside the surrogate's domain
        theta = tangent
        checked += 1
        val, _, g_theta, g_caus = _eval(pr, q, theta, q_ref, p)
        assert np.all(g_theta <= 1e-12)
        assert np.all(theta <= np.sum((q - q_e) ** 2, axis=1) + 1e-9)
        assert val <= objective_bps_hz(pr, q, p) + 1e-12
        # wherever the surrogate causality holds, the true one does
        r = plan_rates(pr, q, p)
        ok = g_caus <= 0
        assert np.all(r.r_ub[ok] <= r.r_au[ok] + 1e-12)
    assert checked >= 25


def test_sca_step_is_feasible_and_ascends():
    pr = _problem()
    for q0 in (straight_line_m(pr), hover_path_m(pr, (300.0, 50.0))):
        p = optimal_power_w(pr, q0)
        q1, ok = trajectory_sca_step(pr, q0, p)
        assert ok
        v = violations(pr, q1, p)
        assert max(v.values()) <= 1e-9, v
        assert objective_bps_hz(pr, q1, p) >= objective_bps_hz(pr, q0, p) - 1e-12
