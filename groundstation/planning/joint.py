"""Joint solve of power and trajectory on the EXACT non-convex problem (13) with IPOPT.

Goes beyond the paper's alternating scheme: where causality (13b) binds, the power is pinned to
the trajectory (``p_n = p0 d_ub^2 / d_au^2``), and AO cannot move the UAV towards Bob without first
lowering the power, which its power step will never do. A joint Newton step moves both. The NLP
is built once per N (scene values are parameters) and cached. Variables are scaled: positions in
units of ``_L`` m, powers in units of the budget's average power.

Several eavesdroppers, or eavesdroppers known only to a disc (``problem.single_eve`` false): the
objective ``sum_n R_ub,n - max_k R_ue,n,k`` is not smooth where the worst eavesdropper changes,
so it is solved in epigraph form, a slack ``t_n`` per slot bounding every eavesdropper's rate,
``log(1 + g0 p_n / (H^2 + max(||q_n - c_k|| - r_k, 0)^2)) <= t_n`` for every k, and the objective
``sum_n log(1 + g0 p_n / d_ub,n) - t_n``. Each row is once continuously differentiable (the
squared clipped distance is C1; ``||.||`` is taken as ``sqrt(s^2 + 1e-12)`` in scaled units, a
bias below 1e-10 m at the disc's edge); the plan is always re-evaluated exactly after.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from groundstation.planning.feasibility import N_DYN_PARAMS, dynamic_params, dynamic_rows
from groundstation.planning.problem import PlanProblem
from groundstation.planning.trajectory import POSITION_SCALE_M as _L
from groundstation.planning.trajectory import fixed_ends

__all__ = ["joint_solve"]

_SPEED_MARGIN = 1e-7  # relative margin on the squared step so IPOPT's tolerance stays inside
DYNAMIC_MARGIN = 1e-5
"""With the vehicle's limits: relative margin on the squared speed and force bounds (5e-6 of the
bound, 0.00015 m/s at 30 m/s). IPOPT often stops at its iteration limit there, and an iterate
that close to convergence is then still inside the true bounds."""


_EPS2 = 1e-12  # smoothing of ||q - c||^2 under the square root, scaled units


@lru_cache(maxsize=32)
def _solver(n: int, max_iter: int, rows: str, n_eves: int = 0) -> ca.Function:
    """``rows``: "none" (the paper's problem), "free" or "rest" (the vehicle's limits from rest,
    end free or at rest; ``dynamics.py``). ``n_eves``: 0 for the one known Eve (the paper's
    objective), else the number of discs of the epigraph form (slack ``t`` per slot)."""
    q = ca.SX.sym("q", n, 2)  # scaled positions
    p = ca.SX.sym("p", n)  # scaled powers
    n_disc = 3 * n_eves  # centre (2) and radius per disc, after the fixed parameters
    par = ca.SX.sym("par", 12 + n_disc + (N_DYN_PARAMS if rows != "none" else 0))
    bs, bob, eve = par[0:2].T, par[2:4].T, par[4:6].T
    h2, g0, p0, step2, pscale, scale_obj = (par[i] for i in range(6, 12))
    ones = ca.DM.ones(n, 1)
    d_ub = h2 + ca.sum2((q - ones @ bob) ** 2)
    d_au = h2 + ca.sum2((q - ones @ bs) ** 2)
    pw = p * pscale
    x = [ca.reshape(q, -1, 1), p]
    g_eves = []
    if n_eves == 0:
        d_ue = h2 + ca.sum2((q - ones @ eve) ** 2)
        f = -ca.sum1(ca.log(1 + g0 * pw / d_ub) - ca.log(1 + g0 * pw / d_ue)) / scale_obj
    else:
        t = ca.SX.sym("t", n)  # epigraph slack: the worst eavesdropper's rate per slot (nats)
        x.append(t)
        f = -ca.sum1(ca.log(1 + g0 * pw / d_ub) - t) / scale_obj
        for k in range(n_eves):
            c, r = par[12 + 3 * k : 14 + 3 * k].T, par[14 + 3 * k]
            s = ca.sqrt(ca.sum2((q - ones @ c) ** 2) + _EPS2)
            d_k = h2 + ca.fmax(s - r, 0) ** 2
            g_eves.append(ca.log(1 + g0 * pw / d_k) - t)  # <= 0
    dq = q[1:, :] - q[:-1, :]
    g_speed = ca.sum2(dq**2) / step2  # <= 1 - margin
    g_caus = (pw * d_au - p0 * d_ub) / (p0 * h2)  # <= 0
    g_budget = ca.sum1(p) / n  # <= 1 (avg power scale)
    g = [g_speed, g_caus, g_budget]
    if rows != "none":  # ||F_n / accel_max||^2 <= 1 - margin
        g.append(dynamic_rows(q, par[12 + n_disc :], end_at_rest=rows == "rest"))
    g.extend(g_eves)
    nlp = {"x": ca.vertcat(*x), "p": par, "f": f, "g": ca.vertcat(*g)}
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
    n_eves = 0 if problem.single_eve else len(problem.discs)
    if n_eves:
        discs = [(*(np.asarray(c) / _L), r / _L) for c, r in problem.discs]
        par = np.concatenate([par, np.ravel(discs)])
    rows = "none"
    if problem.dynamic:
        rows = "rest" if problem.end_at_rest else "free"
        par = np.concatenate([par, dynamic_params(problem)])
    lbq, ubq = fixed_ends(problem, n)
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
    if n_eves:  # the slack starts at the worst eavesdropper's rate of the start (nats)
        _, e, _ = problem.channel(np.asarray(q_m, dtype=float))
        t0 = np.log1p(e * np.clip(np.asarray(power_w, dtype=float), 0, problem.peak_power_w))
        x0 = np.concatenate([x0, t0])
        lbx = np.concatenate([lbx, np.zeros(n)])
        ubx = np.concatenate([ubx, np.full(n, np.inf)])
        ubg.append(np.zeros(n * n_eves))
    ubg = np.concatenate(ubg)
    solver = _solver(n, max_iter, rows, n_eves)
    sol = solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=-np.inf, ubg=ubg)
    x = np.asarray(sol["x"]).ravel()
    q = x[: 2 * n].reshape((n, 2), order="F") * _L
    q[0] = problem.start_m
    q[-1] = problem.end_m
    p = np.maximum(x[2 * n : 3 * n] * ps, 0.0)
    return q, p, bool(solver.stats()["success"])
