"""Joint solve of power and trajectory on the EXACT non-convex problem (13) with IPOPT.

Goes beyond the paper's alternating scheme: where causality (13b) binds, the power is pinned to
the trajectory (``p_n = p0 d_ub^2 / d_au^2``), and AO cannot move the UAV towards Bob without first
lowering the power, which its power step will never do. A joint Newton step moves both. The NLP
is built once per N (scene values are parameters) and cached. Variables are scaled: positions in
units of ``_L`` m, powers in units of the budget's average power.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from groundstation.planning.feasibility import N_DYN_PARAMS, dynamic_params, dynamic_rows
from groundstation.planning.problem import PlanProblem

__all__ = ["joint_solve"]

_L = 100.0  # position scale, m
_SPEED_MARGIN = 1e-7  # relative margin on the squared step so IPOPT's tolerance stays inside
DYNAMIC_MARGIN = 1e-5
"""With the vehicle's limits: relative margin on the squared speed and force bounds (5e-6 of the
bound, 0.00015 m/s at 30 m/s). IPOPT often stops at its iteration limit there, and an iterate
that close to convergence is then still inside the true bounds."""


@lru_cache(maxsize=32)
def _solver(n: int, max_iter: int, rows: str) -> ca.Function:
    """``rows``: "none" (the paper's problem), "free" or "rest" (the vehicle's limits from rest,
    end free or at rest; ``dynamics.py``)."""
    q = ca.SX.sym("q", n, 2)  # scaled positions
    p = ca.SX.sym("p", n)  # scaled powers
    par = ca.SX.sym("par", 12 + (N_DYN_PARAMS if rows != "none" else 0))
    bs, bob, eve = par[0:2].T, par[2:4].T, par[4:6].T
    h2, g0, p0, step2, pscale, scale_obj = (par[i] for i in range(6, 12))
    ones = ca.DM.ones(n, 1)
    d_ub = h2 + ca.sum2((q - ones @ bob) ** 2)
    d_ue = h2 + ca.sum2((q - ones @ eve) ** 2)
    d_au = h2 + ca.sum2((q - ones @ bs) ** 2)
    pw = p * pscale
    f = -ca.sum1(ca.log(1 + g0 * pw / d_ub) - ca.log(1 + g0 * pw / d_ue)) / scale_obj
    dq = q[1:, :] - q[:-1, :]
    g_speed = ca.sum2(dq**2) / step2  # <= 1 - margin
    g_caus = (pw * d_au - p0 * d_ub) / (p0 * h2)  # <= 0
    g_budget = ca.sum1(p) / n  # <= 1 (avg power scale)
    g = [g_speed, g_caus, g_budget]
    if rows != "none":  # ||F_n / accel_max||^2 <= 1 - margin
        g.append(dynamic_rows(q, par[12:], end_at_rest=rows == "rest"))
    nlp = {"x": ca.vertcat(ca.reshape(q, -1, 1), p), "p": par, "f": f, "g": ca.vertcat(*g)}
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.max_iter": max_iter,
        "ipopt.tol": 1e-9,
        "ipopt.acceptable_tol": 1e-7,
        "ipopt.constr_viol_tol": 1e-9,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.warm_start_init_point": "yes",
        "ipopt.warm_start_bound_push": 1e-9,
        "ipopt.warm_start_mult_bound_push": 1e-9,
        "ipopt.warm_start_slack_bound_push": 1e-9,
        "ipopt.bound_relax_factor": 0.0,
    }
    if rows != "none":
        opts.update(DYNAMIC_OPTS)
    return ca.nlpsol("joint", "ipopt", nlp, opts)


DYNAMIC_OPTS: dict[str, object] = {}
"""IPOPT options that differ with the vehicle's limits (see docs/planning.md)."""


def joint_solve(
    problem: PlanProblem, q_m: NDArray, power_w: NDArray, *, max_iter: int = 300
) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """Locally optimal (q, p) of the exact problem from the start (q_m, power_w).

    Returns positions (N, 2) m, powers (N,) W and whether IPOPT reported success. The result is
    NOT yet repaired to exact feasibility: pass it through the power step (water-filling) after.
    """
    n = problem.n_slots
    h = problem.altitude_m
    ps = problem.avg_power_w
    par = np.array(
        [
            *(np.asarray(problem.bs_m) / _L),
            *(np.asarray(problem.bob_m) / _L),
            *(np.asarray(problem.eve_m) / _L),
            (h / _L) ** 2,
            problem.gamma0_per_w / _L**2,
            problem.bs_power_w,
            (problem.step_m / _L) ** 2,
            ps,
            math.log(2.0) * n,
        ]
    )
    rows = "none"
    if problem.dynamic:
        rows = "rest" if problem.end_at_rest else "free"
        par = np.concatenate([par, dynamic_params(problem)])
    lbq = np.full((n, 2), -np.inf)
    ubq = np.full((n, 2), np.inf)
    for k, pt in ((0, problem.start_m), (n - 1, problem.end_m)):
        lbq[k] = ubq[k] = np.asarray(pt) / _L
    lbx = np.concatenate([lbq.ravel(order="F"), np.zeros(n)])
    ubx = np.concatenate([ubq.ravel(order="F"), np.full(n, problem.peak_power_w / ps)])
    q0 = np.asarray(q_m, dtype=float) / _L
    q0[0] = np.asarray(problem.start_m) / _L
    q0[-1] = np.asarray(problem.end_m) / _L
    x0 = np.concatenate([q0.ravel(order="F"), np.clip(np.asarray(power_w) / ps, 0, ubx[2 * n :])])
    margin = _SPEED_MARGIN if rows == "none" else DYNAMIC_MARGIN
    ubg = [np.full(n - 1, 1.0 - margin), np.zeros(n), [1.0]]
    if rows != "none":
        ubg.append(np.full(n - 1 + int(rows == "rest"), 1.0 - margin))
    ubg = np.concatenate(ubg)
    solver = _solver(n, max_iter, rows)
    sol = solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=-np.inf, ubg=ubg)
    x = np.asarray(sol["x"]).ravel()
    q = x[: 2 * n].reshape((n, 2), order="F") * _L
    q[0] = problem.start_m
    q[-1] = problem.end_m
    p = np.maximum(x[2 * n :] * ps, 0.0)
    return q, p, bool(solver.stats()["success"])
