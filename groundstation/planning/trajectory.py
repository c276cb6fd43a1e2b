"""Trajectory sub-problem (paper (18)-(22)) for fixed powers, by SCA with IPOPT.

At the reference trajectory ``q^r`` every approximation is INNER (conservative), so the
solution is feasible for the true problem and its true objective is at least the surrogate's:

- (19) ``R_ub`` is convex in ``z = ||q - bob||^2``; its tangent in z is a global lower bound,
  and ``-B ||q - bob||^2`` (B > 0) is concave in q.
- (20) with ``theta_n <= ||q - eve||^2``, ``-log2(1 + beta / (H^2 + theta))`` is concave and
  increasing in theta; replacing ``||q - eve||^2`` by its tangent at ``q^r`` (a global lower
  bound of a convex function) only shrinks theta's range.
- (21), derived: (18b) is ``beta_u (H^2 + ||q - bs||^2) <= beta_0 (H^2 + ||q - bob||^2)``; the
  left side is convex, and the right side is replaced by its tangent lower bound
  ``beta_0 (H^2 + ||q^r - bob||^2 + 2 (q^r - bob)^T (q - q^r))``. (The paper drops the H^2 on
  the right, which is a typo: without it the constraint is not tight at ``q^r``.)

The result is a concave maximisation with convex constraints, solved exactly by IPOPT. The NLP is
built once per N, the scene and reference are parameters.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from groundstation.planning.problem import PlanProblem

__all__ = ["surrogate_function", "surrogate_parameters", "trajectory_sca_step"]

_L = POSITION_SCALE_M = 100.0  # the solvers' position unit, m


def fixed_ends(problem: PlanProblem, n: int, *, end: bool = True) -> tuple[NDArray, NDArray]:
    """Bounds (n, 2) of the scaled positions: the start (and the end) fixed, the rest free."""
    lbq = np.full((n, 2), -np.inf)
    ubq = np.full((n, 2), np.inf)
    lbq[0] = ubq[0] = np.asarray(problem.start_m) / _L
    if end:
        lbq[-1] = ubq[-1] = np.asarray(problem.end_m) / _L
    return lbq, ubq


_SPEED_MARGIN = 1e-7


def _surrogate(n: int):
    """Symbols and expressions of the convex surrogate (22) in scaled units."""
    q = ca.SX.sym("q", n, 2)
    th = ca.SX.sym("th", n)
    qr = ca.SX.sym("qr", n, 2)
    beta = ca.SX.sym("beta", n)  # p_n gamma0 / L^2
    par = ca.SX.sym("par", 10)
    bs, bob, eve = par[0:2].T, par[2:4].T, par[4:6].T
    h2, beta0, step2, scale_obj = par[6], par[7], par[8], par[9]
    ones = ca.DM.ones(n, 1)
    dr_b = ca.sum2((qr - ones @ bob) ** 2)
    dr_e = ca.sum2((qr - ones @ eve) ** 2)
    d_b = ca.sum2((q - ones @ bob) ** 2)
    lin_b = dr_b + 2 * ca.sum2((qr - ones @ bob) * (q - qr))
    lin_e = dr_e + 2 * ca.sum2((qr - ones @ eve) * (q - qr))
    r_lb = ca.log(1 + beta / (h2 + dr_b)) - beta / ((h2 + dr_b) * (h2 + dr_b + beta)) * (d_b - dr_b)
    r_e = ca.log(1 + beta / (h2 + th))
    f = -ca.sum1(r_lb - r_e) / scale_obj
    dq = q[1:, :] - q[:-1, :]
    g_speed = ca.sum2(dq**2) / step2
    g_theta = th - lin_e
    g_caus = (beta * (h2 + ca.sum2((q - ones @ bs) ** 2)) - beta0 * (h2 + lin_b)) / (beta0 * h2)
    x = ca.vertcat(ca.reshape(q, -1, 1), th)
    p = ca.vertcat(ca.reshape(qr, -1, 1), beta, par)
    return x, p, f, ca.vertcat(g_speed, g_theta, g_caus)


@lru_cache(maxsize=16)
def surrogate_function(n: int) -> ca.Function:
    """casadi Function ``(x, p) -> (f, g)`` of the surrogate: x = [q (column-major, scaled by
    _L), theta (scaled by _L^2)], p = [q^r, beta, scene]; f = -(surrogate mean rate) in bps/Hz,
    g = [speed (<= 1), theta - tangent (<= 0), causality (<= 0)]. Exposed for tests."""
    x, p, f, g = _surrogate(n)
    return ca.Function("surrogate", [x, p], [f, g])


TIGHT_IPOPT_OPTS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.max_iter": 200,
    "ipopt.tol": 1e-10,
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.bound_relax_factor": 0.0,
}
"""Quiet IPOPT, tight tolerances, bounds not relaxed: the convex subproblems (the SCA step here,
the end-gap and projection solves in feasibility.py)."""


@lru_cache(maxsize=16)
def _solver(n: int) -> ca.Function:
    x, p, f, g = _surrogate(n)
    return ca.nlpsol("traj_sca", "ipopt", {"x": x, "p": p, "f": f, "g": g}, TIGHT_IPOPT_OPTS)


def surrogate_parameters(problem: PlanProblem, q_ref_m: NDArray, power_w: NDArray) -> NDArray:
    """Parameter vector p of the surrogate for reference q_ref_m (N, 2) m and powers (N,) W."""
    n = problem.n_slots
    h = problem.altitude_m
    qr = np.asarray(q_ref_m, dtype=float) / _L
    beta = np.asarray(power_w, dtype=float) * problem.gamma0_per_w / _L**2
    par = np.array(
        [
            *(np.asarray(problem.bs_m) / _L),
            *(np.asarray(problem.bob_m) / _L),
            *(np.asarray(problem.eve_m) / _L),
            (h / _L) ** 2,
            problem.bs_power_w * problem.gamma0_per_w / _L**2,
            (problem.step_m / _L) ** 2,
            math.log(2.0) * n,
        ]
    )
    return np.concatenate([qr.ravel(order="F"), beta, par])


def trajectory_sca_step(
    problem: PlanProblem, q_ref_m: NDArray, power_w: NDArray
) -> tuple[NDArray[np.float64], bool]:
    """One SCA step of the trajectory sub-problem at the reference q_ref_m (N, 2) m, fixed
    powers (N,) W. Returns the new trajectory (N, 2) m and IPOPT's success flag."""
    n = problem.n_slots
    qr = np.asarray(q_ref_m, dtype=float) / _L
    p = np.asarray(power_w, dtype=float)
    lbq, ubq = fixed_ends(problem, n)
    th0 = np.sum((qr - np.asarray(problem.eve_m) / _L) ** 2, axis=1)
    x0 = np.concatenate([qr.ravel(order="F"), th0])
    lbx = np.concatenate([lbq.ravel(order="F"), np.zeros(n)])
    ubx = np.concatenate([ubq.ravel(order="F"), np.full(n, np.inf)])
    ubg = np.concatenate(
        [np.full(n - 1, 1.0 - _SPEED_MARGIN), np.zeros(n), np.where(p > 0, 0.0, np.inf)]
    )
    solver = _solver(n)
    sol = solver(
        x0=x0,
        p=surrogate_parameters(problem, q_ref_m, p),
        lbx=lbx,
        ubx=ubx,
        lbg=-np.inf,
        ubg=ubg,
    )
    x = np.asarray(sol["x"]).ravel()
    q = x[: 2 * n].reshape((n, 2), order="F") * _L
    q[0] = problem.start_m
    q[-1] = problem.end_m
    return q, bool(solver.stats()["success"])
