"""Robust planning against eavesdroppers known only to discs: the worst-case objective, checked
by an independent evaluation (dense sampling of each disc), against the nominal plan, at radius 0
against today's plans, and every constraint of the plan recomputed here."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from groundstation.planning import PlanError, plan
from groundstation.planning.dynamics import specific_force_mps2
from tests.planning.conftest import paper_problem

EVE = (400.0, 300.0)
SECOND = ((170.0, -40.0), 10.0)
H = 100.0
G0 = 1e8


def _disc_points(centre, radius, n_r=60, n_phi=360):
    rho = np.linspace(0.0, radius, n_r)
    phi = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    rr, pp = np.meshgrid(rho, phi)
    return np.column_stack(
        [centre[0] + (rr * np.cos(pp)).ravel(), centre[1] + (rr * np.sin(pp)).ravel()]
    )


def sampled_worst_case_bps_hz(problem, q, p):
    """Average secrecy against the worst sampled point of every disc: no closed form used."""
    d_ub = H**2 + np.sum((q - np.asarray(problem.bob_m)) ** 2, axis=1)
    r_ub = np.log2(1 + p * G0 / d_ub)
    r_ue = np.zeros(len(q))
    for c, r in problem.eves:
        pts = _disc_points(c, r) if r > 0 else np.array([c])
        d2 = H**2 + np.min(np.sum((q[:, None, :] - pts[None, :, :]) ** 2, axis=2), axis=1)
        r_ue = np.maximum(r_ue, np.log2(1 + p * G0 / d2))
    return float(np.mean(np.maximum(r_ub - r_ue, 0.0)))


def check_constraints(problem, q, p, tol=1e-6):
    """Every constraint of the plan, recomputed from its definition."""
    assert np.allclose(q[0], problem.start_m, atol=tol) and np.allclose(
        q[-1], problem.end_m, atol=tol
    )
    speed = np.linalg.norm(np.diff(q, axis=0), axis=1) / problem.slot_s
    assert np.max(speed) <= problem.vmax_mps + tol
    assert np.min(p) >= -tol and np.sum(p) <= problem.budget_w + tol
    d_au = H**2 + np.sum((q - np.asarray(problem.bs_m)) ** 2, axis=1)
    d_ub = H**2 + np.sum((q - np.asarray(problem.bob_m)) ** 2, axis=1)
    r_au = np.log2(1 + problem.bs_power_w * G0 / d_au)
    r_ub = np.log2(1 + p * G0 / d_ub)
    assert np.max(r_ub - r_au) <= tol  # information causality
    if problem.dynamic:
        f = specific_force_mps2(
            q,
            problem.slot_s,
            end_at_rest=problem.end_at_rest,
            drag_per_s=problem.force_drag_per_s,
            wind_ne_mps=problem.force_wind_ne_mps,
        )
        assert np.max(np.linalg.norm(f, axis=1)) <= problem.accel_max_mps2 + tol


@pytest.fixture(scope="module")
def nominal():
    return plan(paper_problem(60.0, 10.0))


def test_radius_zero_is_todays_plan_to_the_bit(nominal):
    for objective in ("nominal", "worst_case"):
        pr = paper_problem(60.0, 10.0, eves=((EVE, 0.0),), objective=objective)
        r = plan(pr)
        assert np.array_equal(r.position_m, nominal.position_m)
        assert np.array_equal(r.power_w, nominal.power_w)
        assert r.avg_secrecy_bps_hz == nominal.avg_secrecy_bps_hz == r.avg_worst_case_secrecy_bps_hz


def test_epigraph_form_at_radius_zero_reaches_todays_optimum(nominal):
    # the same Eve twice: the epigraph solve (several eavesdroppers) on today's problem
    pr = paper_problem(60.0, 10.0, eves=((EVE, 0.0), (EVE, 0.0)), objective="worst_case")
    r = plan(pr)
    assert r.avg_worst_case_secrecy_bps_hz == pytest.approx(nominal.avg_secrecy_bps_hz, rel=1e-5)
    check_constraints(pr, r.position_m, r.power_w)


@pytest.mark.parametrize(
    "eves",
    [((EVE, 10.0),), ((EVE, 25.0),), ((EVE, 50.0),), ((EVE, 25.0), SECOND)],
    ids=["r10", "r25", "r50", "two"],
)
def test_robust_never_worse_in_the_worst_case_and_checked_by_sampling(eves):
    robust_pr = paper_problem(60.0, 10.0, eves=eves, objective="worst_case")
    nominal_pr = dataclasses.replace(robust_pr, objective="nominal")
    robust, naive = plan(robust_pr), plan(nominal_pr)
    for pr, r in ((robust_pr, robust), (nominal_pr, naive)):
        sampled = sampled_worst_case_bps_hz(robust_pr, r.position_m, r.power_w)
        assert sampled == pytest.approx(r.avg_worst_case_secrecy_bps_hz, abs=2e-4)
        assert sampled >= r.avg_worst_case_secrecy_bps_hz - 1e-12  # samples are never worse
        check_constraints(pr, r.position_m, r.power_w)
    assert robust.objective == "worst_case" and naive.objective == "nominal"
    assert robust.avg_worst_case_secrecy_bps_hz >= naive.avg_worst_case_secrecy_bps_hz - 1e-9
    # the worst case is below what the nominal plan promises against the centres
    assert robust.avg_worst_case_secrecy_bps_hz <= naive.avg_secrecy_bps_hz
    if len(eves) > 1:  # a second suspect near Bob: measurably above the nominal plan
        assert robust.avg_worst_case_secrecy_bps_hz > 1.005 * naive.avg_worst_case_secrecy_bps_hz


@pytest.mark.slow
def test_robust_plan_within_the_vehicles_limits():
    pr = paper_problem(
        60.0,
        10.0,
        eves=((EVE, 25.0), SECOND),
        objective="worst_case",
        model="thrust",
        accel_max_mps2=9.0,
        drag_per_s=0.3,
        wind_ne_mps=(0.0, 3.0),
    )
    r = plan(pr)
    check_constraints(pr, r.position_m, r.power_w)
    naive = plan(dataclasses.replace(pr, objective="nominal"))
    assert r.avg_worst_case_secrecy_bps_hz >= naive.avg_worst_case_secrecy_bps_hz - 1e-9
    sampled = sampled_worst_case_bps_hz(pr, r.position_m, r.power_w)
    assert sampled == pytest.approx(r.avg_worst_case_secrecy_bps_hz, abs=2e-4)


def test_bad_eavesdroppers():
    with pytest.raises(PlanError, match=r"eves\[0\]\.radius_m=-1.0"):
        paper_problem(eves=((EVE, -1.0),))
    with pytest.raises(PlanError, match="covers Bob"):
        paper_problem(eves=(((210.0, 0.0), 20.0),), eve_m=(210.0, 0.0))
    with pytest.raises(PlanError, match="first disc's centre"):
        paper_problem(eves=(((0.0, 0.0), 5.0),))
    with pytest.raises(PlanError, match="objective='robust'"):
        paper_problem(objective="robust")
    with pytest.raises(PlanError, match="method='ao'"):
        plan(paper_problem(eves=((EVE, 5.0),), objective="worst_case"), method="ao")


def test_monte_carlo_draws_lie_in_the_discs_and_never_beat_the_worst_case(nominal):
    from groundstation.planning.robustness import draw_eves_m, robustness

    pr = paper_problem(60.0, 10.0, eves=((EVE, 25.0), SECOND), objective="worst_case")
    rng = np.random.default_rng(3)
    eves = draw_eves_m(pr, 2000, rng)
    for k, (c, r) in enumerate(pr.eves):
        d = np.linalg.norm(eves[:, k] - c, axis=1)
        assert np.max(d) <= r
        # uniform by area: the fraction within half the radius is 1/4
        assert np.mean(d <= r / 2) == pytest.approx(0.25, abs=0.03)
    q, p = nominal.position_m, nominal.power_w
    rb = robustness(pr, q, p, eves[:200])
    assert rb.worst_case_bps_hz <= rb.mc_p5_bps_hz <= rb.mc_mean_bps_hz
    assert rb.worst_case_bps_hz == pytest.approx(sampled_worst_case_bps_hz(pr, q, p), abs=2e-4)


def test_plan_json_and_line_carry_the_worst_case(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "plan.json"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation",
            "plan",
            str(root / "missions" / "paper-uncertain-eve.toml"),
            "--set",
            "planner.accel_max_mps2=inf",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    assert d["objective"] == "worst_case"
    assert 0 < d["avg_worst_case_secrecy_bps_hz"] < d["avg_secrecy_bps_hz"]
    assert f"worst case {d['avg_worst_case_secrecy_bps_hz']:.4f} bps/Hz" in r.stdout


def test_a_replan_keeps_the_eavesdroppers_and_the_objective():
    from groundstation.planning.replan import remainder_problem

    pr = paper_problem(60.0, 10.0, eves=((EVE, 25.0), SECOND), objective="worst_case")
    rest = remainder_problem(pr, 40, np.array([300.0, 0.0]), np.zeros(2), used_power_w=10.0)
    assert rest.eves == pr.eves and rest.objective == "worst_case"
