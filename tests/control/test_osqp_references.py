"""Every MPC step is an OSQP solve; its answers against independent references.

At the flight's settings (eps 1e-4, warm-started, no polishing) on the bench's closed loop
(the paper-like plan, the lag vehicle, 5 m/s crosswind with turbulence): on unconstrained steps
against the closed form ``CondensedQp.unconstrained`` (loose bounds), on constrained ones
against qpOASES (an active-set solver; for the paper's model on the condensed QP in dV with
the polygon rows built separately, no change of variables). The bounds below are the accuracy
the settings give (measured values in the docstrings), not solver noise: a regression of the
settings or of the warm start shows here.
"""

import casadi as ca
import numpy as np
import pytest

from groundstation.control.mpc import MpcConfig, MpcController, SolveStatus, build_problem
from groundstation.control.plant import LagVehicle
from groundstation.control.reference import resample_plan
from groundstation.control.scenarios import paper_like_plan
from tests.control.test_mpc import _QpOases


class _QpOasesCommands:
    """qpOASES on the QP OSQP gets (commands V, every row, margins included), rebuilt from
    the public pieces; for the lag model, whose demand rows the dV reference does not have."""

    def __init__(self, c: MpcController):
        self.c = c
        _, self.form, self.cons, _, a = build_problem(c.config, c.r3)
        self.p, self.a = 2.0 * self.form.hessian, a.toarray()
        self.solver = ca.conic(
            "ref",
            "qpoases",
            {"h": ca.Sparsity.dense(*self.p.shape), "a": ca.Sparsity.dense(*self.a.shape)},
            {"printLevel": "none", "error_on_fail": True},
        )

    def __call__(self, x_hat, ref, d=None):
        c0 = self.c.qp.command_start
        v_prev = x_hat[c0 : c0 + 2]
        l, u = self.cons.bounds(v_prev)
        acc = self.c._acc
        if acc is not None:
            off = acc.c_z @ x_hat + (0.0 if d is None else acc.c_w @ d)
            l = np.concatenate([l, -acc.bound - off])
            u = np.concatenate([u, acc.bound - off])
        g = self.form.gradient(x_hat, ref, d)
        res = self.solver(h=self.p, g=g, a=self.a, lba=l, uba=u)
        return self.form.increments(np.array(res["x"]).reshape(-1), v_prev)


def _closed_loop(c: MpcController, reference, *, lag: bool, duration_s=60.0):
    """The bench's loop; per step the worst plan and first-command differences (m/s) from
    ``reference(x_hat, window, d)``, and the steps' solutions."""
    n = c.config.horizon
    t, p_plan = paper_like_plan(duration_s=duration_s)
    ref = resample_plan(t, p_plan, 0.1)
    rng = np.random.default_rng(0)
    wind = np.array([0.0, 5.0]) + rng.normal(size=(ref.n_samples, 2))
    vehicle = LagVehicle()
    p, v, v_cmd = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    plan_err, first_err, sols = [], [], []
    for k in range(ref.n_samples - 1):
        if lag:
            x_hat, window, d = np.concatenate([p, v, v_cmd]), ref.ground_window(k, n), wind[k]
        else:
            x_hat, window, d = np.concatenate([p, v_cmd]), ref.window(k, n), None
        sol = c.solve(x_hat, window, d)
        sols.append(sol)
        exact = reference(x_hat, window, d)
        plan_err.append(float(np.abs(sol.dv_plan_mps - exact).max()))
        first_err.append(float(np.abs(sol.dv_mps - exact[0]).max()))
        assert c.constraints.violation(sol.dv_plan_mps, v_cmd) == 0.0  # the exact polygons
        v_cmd = sol.v_cmd_mps
        p, v = vehicle.step(p, v, v_cmd, wind[k], 0.1)
    return np.array(plan_err), np.array(first_err), sols


@pytest.mark.parametrize("model", ["paper", "lag"])
def test_unconstrained_closed_loop_steps_equal_the_closed_form(model):
    """Loose bounds (no row active): each step's OSQP plan against -H^-1 E'/2. Measured: first
    commands within 2.3e-4 / 1.8e-4 m/s (paper / lag; medians 4.0e-5 / 3.0e-5), plans within
    5.1e-4 / 2.1e-3 m/s."""
    kw = {"model": "lag", "demand_max_mps2": 1e4} if model == "lag" else {}
    cfg = MpcConfig(horizon=20, vmax_mps=1e3, accel_max_mps2=1e4, time_limit_s=0.0, **kw)
    c = MpcController(cfg)
    plan_err, first_err, sols = _closed_loop(
        c, lambda x, w, d: c.qp.unconstrained(x, w, d), lag=model == "lag"
    )
    assert all(s.status is SolveStatus.SOLVED and s.iterations > 0 for s in sols)
    assert c.steps == c.osqp_solves == len(sols) and c.fallbacks == 0
    assert first_err.max() < 1e-3, first_err.max()
    assert plan_err.max() < 5e-3, plan_err.max()


def test_paper_model_closed_loop_steps_match_qpoases():
    """The bench's default (paper model, N1 = 20, speed limit active on the fast legs): every
    step solved by OSQP, against qpOASES on the dV form. On the long speed-limited legs ADMM
    converges slowly: early stops at max_iter use OSQP's feasible iterate, flagged. Measured
    first-command differences: 525 SOLVED steps max 2.8e-2 m/s, median 1.4e-4; 19
    SOLVED_INACCURATE max 5.7e-2; 56 MAX_ITER max 0.16, median 4.7e-2."""
    c = MpcController(MpcConfig(horizon=20, time_limit_s=0.0))
    plan_err, first_err, sols = _closed_loop(c, _QpOases(c), lag=False)
    assert c.steps == c.osqp_solves == len(sols)
    assert all(s.iterations > 0 for s in sols)
    solved = np.array([s.status is SolveStatus.SOLVED for s in sols])
    usable = np.array([s.status.usable for s in sols])
    assert solved.sum() >= 0.8 * len(sols), solved.sum()
    assert c.fallbacks == (~usable).sum()
    assert all(
        s.status is SolveStatus.MAX_ITER for s, ok in zip(sols, usable, strict=True) if not ok
    )
    assert first_err[solved].max() < 0.05, first_err[solved].max()
    assert np.median(first_err[solved]) < 1e-3, np.median(first_err[solved])
    assert first_err.max() < 0.25, first_err.max()


def test_lag_model_closed_loop_steps_match_qpoases():
    """The flights' model (lag, N1 = 20, 16-sided demand and dv polygons, the wind known):
    every step converged by OSQP, against qpOASES on the same QP. Measured: first command within
    9.6e-3 m/s (median 3.5e-5), plans within 2.0e-2 m/s."""
    cfg = MpcConfig(
        horizon=20, model="lag", demand_max_mps2=12.0, accel_polygon_sides=16, time_limit_s=0.0
    )
    c = MpcController(cfg)
    plan_err, first_err, sols = _closed_loop(c, _QpOasesCommands(c), lag=True)
    assert c.steps == c.osqp_solves == len(sols) and c.fallbacks == 0
    assert all(s.status is SolveStatus.SOLVED for s in sols)
    assert first_err.max() < 1e-2, first_err.max()
    assert np.median(first_err) < 1e-3, np.median(first_err)
    assert plan_err.max() < 5e-2, plan_err.max()
