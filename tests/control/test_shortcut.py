"""The certified shortcut past OSQP (issue 14, ``active_set.ActiveSetShortcut``).

A step that skips OSQP returns the exact optimum of the QP OSQP would have solved. Checked on
random states and on the bench's closed loop against three independent computations: qpOASES
(an active-set solver, on the condensed QP in dV with the polygon rows built separately, no
change of variables), OSQP itself at tight tolerances, and the KKT conditions with the
multipliers. Where nothing certifies, OSQP runs.
"""

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from groundstation.control.mpc import MpcConfig, MpcController, SolveStatus, build_problem
from groundstation.control.plant import LagVehicle
from groundstation.control.reference import resample_plan
from groundstation.control.scenarios import paper_like_plan
from tests.control.conftest import random_feasible_instance
from tests.control.test_mpc import _QpOases


def _tight_osqp(p, q, a, l, u):
    """OSQP itself on the same QP (the same bounds, margins included), tight and polished."""
    solver = osqp.OSQP()
    solver.setup(sp.triu(sp.csc_matrix(p), format="csc"), q, sp.csc_matrix(a), l, u,
                 verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polishing=True,
                 adaptive_rho_interval=25)  # fmt: skip
    res = solver.solve(raise_error=False)
    assert res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    return res.x


def _qp_data(c: MpcController, x_hat, ref, d=None):
    """P, q, A, l, u of the QP OSQP gets for this step, rebuilt from the public pieces."""
    _, form, cons, _, a = build_problem(c.config, c.r3)
    q = form.gradient(x_hat, ref, d)
    l, u = cons.bounds(x_hat[c.qp.command_start : c.qp.command_start + 2])
    if c.config.model == "lag":
        acc = c._acc
        off = acc.c_z @ x_hat + (0.0 if d is None else acc.c_w @ d)
        l = np.concatenate([l, -acc.bound - off])
        u = np.concatenate([u, acc.bound - off])
    return 2.0 * form.hessian, q, a.toarray(), l, u


def _assert_kkt(p, q, a, l, u, v, y):
    """Stationarity, primal feasibility, dual sign and complementarity (OSQP's convention)."""
    np.testing.assert_allclose(p @ v + q + a.T @ y, 0.0, atol=1e-8 * max(1.0, np.abs(q).max()))
    av = a @ v
    assert np.all(av <= u + 1e-9) and np.all(av >= l - 1e-9)
    assert np.all(y[av < u - 1e-7] <= 0.0) and np.all(y[av > l + 1e-7] >= 0.0)


def _near_reference(rng, c, n):
    """x_hat and a straight reference near it: offsets of 5 cm to 2 m, a command change of
    1 cm/s to 2 m/s, reference speeds up to 1.05 Vmax: some steps unconstrained, most not."""
    vmax = c.constraints.vmax_imposed_mps
    v_ref = rng.normal(size=2)
    v_ref *= rng.uniform(0.0, 1.05) * vmax / np.linalg.norm(v_ref)
    v_prev = v_ref + rng.normal(size=2) * rng.choice([0.01, 0.3, 2.0])
    v_prev *= min(1.0, 0.95 * vmax / np.linalg.norm(v_prev))
    p0 = rng.normal(size=2) * 5.0
    steps = np.arange(n + 1)[:, None] * c.config.dt_s
    offset = rng.normal(size=2) * rng.choice([0.05, 0.5, 2.0])
    ref = np.hstack([p0 + offset + steps * v_ref, np.tile(v_ref, (n + 1, 1))])
    return np.concatenate([p0, v_prev]), ref


def _commands(sol, v_prev):
    return (v_prev + np.cumsum(sol.dv_plan_mps, axis=0)).reshape(-1)


@pytest.mark.parametrize("with_drift", [False, True])
def test_certified_steps_equal_qpoases_osqp_and_kkt_on_random_states(with_drift):
    config = MpcConfig(horizon=10, vmax_mps=3.0, accel_max_mps2=2.0)
    fast = MpcController(config)
    qpoases = _QpOases(fast)
    rng = np.random.default_rng(77 + with_drift)
    paths = {"unconstrained": 0, "active_set": 0, "osqp": 0, "fallback": 0}
    for _ in range(120):
        x_hat, ref = _near_reference(rng, fast, 10)
        d = rng.normal(size=2) * 0.3 if with_drift else None
        fast.reset()  # no guess from an unrelated state
        sol = fast.solve(x_hat, ref, d)
        paths[sol.path] += 1
        if sol.path in ("osqp", "fallback"):
            continue
        assert sol.status is SolveStatus.SOLVED and not sol.fallback_used
        assert sol.iterations == 0 and sol.solve_s == 0.0
        plan_ref = qpoases(x_hat, ref, d)
        np.testing.assert_allclose(sol.dv_plan_mps, plan_ref, atol=1e-8)
        p, q, a, l, u = _qp_data(fast, x_hat, ref, d)
        v = _commands(sol, x_hat[2:])
        np.testing.assert_allclose(v, _tight_osqp(p, q, a, l, u), atol=1e-6)
        # the multipliers the certificate carries prove optimality on the QP OSQP gets
        cert = fast._pending_warm
        np.testing.assert_allclose(cert.v, v, atol=1e-12)
        _assert_kkt(p, q, a, l, u, cert.v, cert.dual(a.shape[0]))
    # both shortcuts are exercised (random states: no useful guess from the previous one)
    # measured (seeds 77, 78): 25 / 17 unconstrained, 76 / 79 active set, 19 / 24 by OSQP
    assert paths["unconstrained"] >= 10 and paths["active_set"] >= 40, paths


def test_lag_model_certified_steps_equal_tight_osqp_and_kkt():
    """The lag model's QP adds the demand rows (16-sided, parallel to the first step's speed
    and dv facets): the certificate covers them too."""
    kw = {"horizon": 10, "model": "lag", "accel_polygon_sides": 16, "vmax_mps": 6.0}
    fast = MpcController(MpcConfig(**kw))
    rng = np.random.default_rng(5)
    paths = {"unconstrained": 0, "active_set": 0, "osqp": 0, "fallback": 0}
    for _ in range(80):
        x4, ref = _near_reference(rng, fast, 10)
        x_hat = np.concatenate([x4[:2], x4[2:] + rng.normal(size=2) * 0.5, x4[2:]])
        d = rng.normal(size=2)
        fast.reset()
        sol = fast.solve(x_hat, ref, d)
        paths[sol.path] += 1
        if sol.path in ("osqp", "fallback"):
            continue
        p, q, a, l, u = _qp_data(fast, x_hat, ref, d)
        v_cmds = _commands(sol, x_hat[4:])
        np.testing.assert_allclose(v_cmds, _tight_osqp(p, q, a, l, u), atol=1e-6)
        cert = fast._pending_warm
        _assert_kkt(p, q, a, l, u, cert.v, cert.dual(a.shape[0]))
    # measured: 50 unconstrained, 29 active set, 1 by OSQP
    assert paths["active_set"] >= 15 and paths["unconstrained"] >= 25, paths


def test_osqp_runs_when_nothing_certifies():
    """No corrections allowed and an infeasible unconstrained optimum: OSQP solves the step
    (and agrees with the certified answer of a controller that may correct)."""
    base = {"horizon": 10, "vmax_mps": 3.0, "accel_max_mps2": 2.0}
    unc = MpcController(MpcConfig(**base, shortcut="unconstrained"))
    full = MpcController(MpcConfig(**base))
    rng = np.random.default_rng(8)
    ran = 0
    for _ in range(40):
        x_hat, ref = random_feasible_instance(rng, unc)
        unc.reset()
        full.reset()
        a, b = unc.solve(x_hat, ref), full.solve(x_hat, ref)
        assert a.path in ("unconstrained", "osqp", "fallback")
        if a.path != "unconstrained":
            ran += 1
            assert a.iterations > 0
            if (
                a.status.usable and b.path == "active_set"
            ):  # OSQP's answer within its tolerance of the exact one
                np.testing.assert_allclose(a.dv_mps, b.dv_mps, atol=0.05)
        else:
            np.testing.assert_array_equal(a.dv_plan_mps, b.dv_plan_mps)
    assert ran >= 20  # measured: all 40 (these random states all need constraints)


def test_closed_loop_steps_equal_the_exact_optimum_and_rarely_need_osqp():
    """The bench's loop (paper model, N1 = 20, linear reference, 5 m/s crosswind): every step
    re-solved by qpOASES on the same state. Measured: 31 % unconstrained, 69 % active set,
    none OSQP; the certified plans equal qpOASES's to 3.7e-12 m/s."""
    c = MpcController(MpcConfig(horizon=20))
    qpoases = _QpOases(c)
    t, p_plan = paper_like_plan(duration_s=60.0)
    ref = resample_plan(t, p_plan, 0.1)
    rng = np.random.default_rng(0)
    wind = np.array([0.0, 5.0]) + rng.normal(size=(ref.n_samples, 2))
    vehicle = LagVehicle()
    p, v, v_cmd = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    paths = {"unconstrained": 0, "active_set": 0, "osqp": 0, "fallback": 0}
    worst = 0.0
    for k in range(ref.n_samples - 1):
        x_hat = np.concatenate([p, v_cmd])
        window = ref.window(k, 20)
        sol = c.solve(x_hat, window)
        paths[sol.path] += 1
        if sol.path in ("unconstrained", "active_set"):
            worst = max(worst, float(np.abs(sol.dv_plan_mps - qpoases(x_hat, window)).max()))
        v_cmd = sol.v_cmd_mps
        p, v = vehicle.step(p, v, v_cmd, wind[k], 0.1)
    assert worst < 1e-9, worst  # measured 3.7e-12 m/s
    assert paths["osqp"] + paths["fallback"] <= 3 and paths["active_set"] > 350, paths


def test_off_is_osqp_every_step_and_the_setting_is_validated():
    c = MpcController(MpcConfig(horizon=5, shortcut="off"))
    rng = np.random.default_rng(1)
    for _ in range(5):
        x_hat, ref = random_feasible_instance(rng, c)
        sol = c.solve(x_hat, ref)
        assert sol.path == "osqp" and sol.iterations > 0
    with pytest.raises(ValueError, match="shortcut: got 'fast'"):
        MpcConfig(shortcut="fast")
    with pytest.raises(ValueError, match="active_set_corrections"):
        MpcConfig(active_set_corrections=-1)


def test_dependent_working_sets_are_exchanged_and_the_answers_stay_exact():
    """A fast straight dash (N1 = 10): working sets where a speed facet and the dv facets that sum
    to it are all guessed active are dependent; the dual ratio test exchanges one bound and the
    certified plans still equal qpOASES's. Measured: 33 dependent sets, 187 of 200 steps
    certified, worst difference 9.1e-13 m/s."""
    c = MpcController(MpcConfig(horizon=10, max_iter=30, check_termination=1, time_limit_s=0.0))
    qpoases = _QpOases(c)
    t_plan, p_plan = paper_like_plan(duration_s=20.0, hover_fraction=0.0, end_m=(300.0, 100.0))
    ref = resample_plan(t_plan, p_plan, 0.1)
    vehicle = LagVehicle()
    p, v, v_cmd = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    certified, worst = 0, 0.0
    for k in range(ref.n_samples - 1):
        x_hat, window = np.concatenate([p, v_cmd]), ref.window(k, 10)
        sol = c.solve(x_hat, window)
        if sol.path in ("unconstrained", "active_set"):
            certified += 1
            worst = max(worst, float(np.abs(sol.dv_plan_mps - qpoases(x_hat, window)).max()))
        v_cmd = sol.v_cmd_mps
        p, v = vehicle.step(p, v, v_cmd, np.zeros(2), 0.1)
    assert c._shortcut.dependent >= 10, c._shortcut.dependent
    assert worst < 1e-9, worst
    assert certified >= 180, certified


@pytest.mark.parametrize("model", ["paper", "lag"])
def test_certified_plans_and_predictions_equal_the_models_own(model):
    """Issue 14: a certified step's plan and prediction come out of the shortcut's one fused
    product (and, with active bounds, one correction of it); they equal the plan rebuilt from
    the commands (dV = D V - E0 v_prev) and CondensedQp.predict of that plan. Measured: plans
    to 4.7e-14 / 6.2e-15 m/s, predictions to 1.1e-13 m (paper / lag, positions of hundreds
    of m); bounds: 1e-11 m/s and 1e-9 m."""
    kw = {"horizon": 20} if model == "paper" else {"horizon": 20, "model": "lag"}
    c = MpcController(MpcConfig(**kw))
    t, p_plan = paper_like_plan(duration_s=60.0)
    ref = resample_plan(t, p_plan, 0.1)
    rng = np.random.default_rng(3)
    vehicle = LagVehicle()
    p, v, v_cmd = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    paths = {"unconstrained": 0, "active_set": 0, "osqp": 0, "fallback": 0}
    worst_plan = worst_pred = 0.0
    for k in range(ref.n_samples - 1):
        wind = np.array([0.0, 4.0]) + rng.normal(size=2)
        if model == "lag":
            x_hat, window, d = np.concatenate([p, v, v_cmd]), ref.ground_window(k, 20), wind
        else:
            x_hat, window, d = np.concatenate([p, v_cmd]), ref.window(k, 20), None
        sol = c.solve(x_hat, window, d)
        paths[sol.path] += 1
        if sol.path in ("unconstrained", "active_set"):
            v_prev = x_hat[c.qp.command_start : c.qp.command_start + 2]
            plan = c.form.increments(c._pending_warm.v, v_prev)
            worst_plan = max(worst_plan, float(np.abs(sol.dv_plan_mps - plan).max()))
            pred = c.qp.predict(x_hat, sol.dv_plan_mps, d)
            worst_pred = max(worst_pred, float(np.abs(sol.predicted - pred).max()))
            np.testing.assert_array_equal(sol.v_cmd_mps, v_prev + sol.dv_mps)
        v_cmd = sol.v_cmd_mps
        p, v = vehicle.step(p, v, v_cmd, wind, 0.1)
    assert paths["unconstrained"] >= 20 and paths["active_set"] >= 20, paths
    assert worst_plan < 1e-11, worst_plan
    assert worst_pred < 1e-9, worst_pred
