"""Convex problems on the set of dynamically feasible paths (``dynamics.py``), with IPOPT.

Speed ``||q_{n+1} - q_n|| <= vmax slot`` and the model's bound ``||F_n|| <= accel_max`` are convex
(second-order cone) in the positions, so these are convex problems and IPOPT's local solution is
the global one:

- ``end_gap_m``: the smallest distance to the end that any feasible path from the start reaches in
  N slots (``q_N`` free); 0 iff the mission is feasible. ``shortest_n_slots`` bisects on N.
- ``project_m``: the feasible path (start and end fixed) closest to a given path in the sum of
  squared distances: how the planner turns a hover or straight start into a feasible one.

NLPs are built once per (N, end_at_rest) and cached; positions are scaled by ``_L``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from groundstation.planning.trajectory import POSITION_SCALE_M as _L
from groundstation.planning.trajectory import TIGHT_IPOPT_OPTS, fixed_ends

if TYPE_CHECKING:
    from groundstation.planning.problem import PlanProblem

__all__ = [
    "dynamic_params",
    "dynamic_rows",
    "end_gap_m",
    "project_m",
    "reaching_path_m",
    "shortest_n_slots",
]

MARGIN = 1e-7
"""Relative margin on the squared bounds, so that IPOPT's tolerance stays inside them."""
N_DYN_PARAMS = 6


def dynamic_params(problem: PlanProblem) -> np.ndarray:
    """``[c2, c1, c0_n, c0_e, s_n, s_e]`` of the scaled force rows: ``F / A = c2 D2 q~ + c1
    (q~_{j+2} - q~_j) - c0`` with ``q~ = q / _L`` (``c1 = c0 = 0`` for the "accel" model) and
    the point before the start ``q~_0 = q~_1 - s``, ``s = v_0 slot_s / _L`` (0: from rest)."""
    h, a = problem.slot_s, problem.accel_max_mps2
    k = problem.force_drag_per_s
    w = np.asarray(problem.force_wind_ne_mps, dtype=float)
    s = np.asarray(problem.initial_velocity_ne_mps, dtype=float) * h / _L
    return np.array([_L / (h * h * a), k * _L / (2 * h * a), *(k * w / a), *s])


def dynamic_rows(q: ca.SX, par: ca.SX, *, end_at_rest: bool) -> ca.SX:
    """``||F_n / accel_max||^2`` (<= 1) per slot, symbolic in the scaled positions q (N, 2)."""
    ext = [q[0, :] - par[4:6].T, q] + ([q[-1, :]] if end_at_rest else [])
    qe = ca.vertcat(*ext)
    m = qe.shape[0]
    d2 = qe[2:, :] - 2 * qe[1 : m - 1, :] + qe[: m - 2, :]
    dc = qe[2:, :] - qe[: m - 2, :]
    ones = ca.DM.ones(m - 2, 1)
    f = par[0] * d2 + par[1] * dc - ones @ par[2:4].T
    return ca.sum2(f**2)


def _speed_rows(q: ca.SX, step2: ca.SX) -> ca.SX:
    dq = q[1:, :] - q[:-1, :]
    return ca.sum2(dq**2) / step2


@lru_cache(maxsize=32)
def _gap_solver(n: int, end_at_rest: bool) -> ca.Function:
    q = ca.SX.sym("q", n, 2)
    par = ca.SX.sym("par", 3 + N_DYN_PARAMS)  # end (2), step2, dynamic params
    f = ca.sum2((q[n - 1, :] - par[0:2].T) ** 2)
    g = ca.vertcat(_speed_rows(q, par[2]), dynamic_rows(q, par[3:], end_at_rest=end_at_rest))
    nlp = {"x": ca.reshape(q, -1, 1), "p": par, "f": f, "g": g}
    return ca.nlpsol("end_gap", "ipopt", nlp, TIGHT_IPOPT_OPTS)


@lru_cache(maxsize=32)
def _projection_solver(n: int, end_at_rest: bool) -> ca.Function:
    q = ca.SX.sym("q", n, 2)
    target = ca.SX.sym("target", n, 2)
    par = ca.SX.sym("par", 1 + N_DYN_PARAMS)  # step2, dynamic params
    f = ca.sum1(ca.sum2((q - target) ** 2)) / n
    g = ca.vertcat(_speed_rows(q, par[0]), dynamic_rows(q, par[1:], end_at_rest=end_at_rest))
    nlp = {
        "x": ca.reshape(q, -1, 1),
        "p": ca.vertcat(ca.reshape(target, -1, 1), par),
        "f": f,
        "g": g,
    }
    return ca.nlpsol("project", "ipopt", nlp, TIGHT_IPOPT_OPTS)


def _n_rows(n: int, end_at_rest: bool) -> int:
    return (n - 1) + (n - 1 + int(end_at_rest))


def end_gap_m(problem: PlanProblem, n_slots: int | None = None) -> float:
    """Smallest distance (m) from the end that a feasible path from the start reaches at slot N
    (``n_slots``, default the problem's). Needs a finite ``accel_max_mps2``."""
    return _closest_to_end(problem, n_slots)[0]


def reaching_path_m(problem: PlanProblem) -> NDArray[np.float64]:
    """A feasible path from the start that ends as close to the end as any (``end_gap_m``),
    (N, 2) m, with its last point moved onto the end: a start for ``project_m``."""
    q = _closest_to_end(problem, None)[1]
    q[-1] = problem.end_m
    return q


def _closest_to_end(problem: PlanProblem, n_slots: int | None) -> tuple[float, NDArray]:
    n = problem.n_slots if n_slots is None else n_slots
    if n < 2:
        return math.dist(problem.start_m, problem.end_m), np.array([problem.start_m], float)
    par = np.concatenate(
        [np.asarray(problem.end_m) / _L, [(problem.step_m / _L) ** 2], dynamic_params(problem)]
    )
    lbq, ubq = fixed_ends(problem, n, end=False)
    x0 = _coasting_m(problem, n) / _L  # hovering at the start (from rest): feasible
    ubg = np.full(_n_rows(n, problem.end_at_rest), 1.0 - MARGIN)
    sol = _gap_solver(n, problem.end_at_rest)(
        x0=x0.ravel(order="F"),
        p=par,
        lbx=lbq.ravel(order="F"),
        ubx=ubq.ravel(order="F"),
        lbg=-np.inf,
        ubg=ubg,
    )
    q = np.asarray(sol["x"]).reshape((n, 2), order="F")
    return float(np.linalg.norm(q[-1] - np.asarray(problem.end_m) / _L) * _L), q * _L


def _coasting_m(problem: PlanProblem, n: int) -> NDArray[np.float64]:
    """(n, 2) m from the start with zero force in every slot (``F_j = 0``): from rest, the hover
    at the start (held: the hover's force, drag against the wind, is within the bound); from a
    velocity ``v_0`` (a replan in flight), drifting with the drag towards the wind (the "accel"
    model: on at ``v_0``). Feasible while the speed stays within vmax."""
    h, k = problem.slot_s, problem.force_drag_per_s
    w = np.asarray(problem.force_wind_ne_mps, dtype=float)
    v = np.asarray(problem.initial_velocity_ne_mps, dtype=float)
    if not np.any(v):  # from rest: the hover (as before initial velocities existed)
        return np.repeat(np.asarray(problem.start_m, dtype=float)[None, :], n, axis=0)
    q = np.empty((n, 2))
    q[0] = problem.start_m
    for j in range(1, n):
        v = (v * (1 / h - k / 2) + k * w) / (1 / h + k / 2)
        q[j] = q[j - 1] + h * v
    return q


GAP_TOL_M = 1e-4
"""A path ending within this distance of the end counts as reaching it (the joint solve then
closes the gap with the end fixed)."""


def shortest_n_slots(problem: PlanProblem, n_low: int) -> int:
    """Smallest N >= n_low whose ``end_gap_m`` is within ``GAP_TOL_M`` (bisection; the gap does
    not grow with N, since the vehicle may wait at the start)."""
    lo, hi = n_low, max(n_low, 2)
    while end_gap_m(problem, hi) > GAP_TOL_M:
        lo, hi = hi + 1, 2 * hi
    while lo < hi:
        mid = (lo + hi) // 2
        if end_gap_m(problem, mid) > GAP_TOL_M:
            lo = mid + 1
        else:
            hi = mid
    return hi


def project_m(
    problem: PlanProblem, target_m: NDArray, *, initial_m: NDArray | None = None
) -> tuple[NDArray[np.float64], bool]:
    """The feasible path closest to ``target_m`` (N, 2) with ``q_1 = start`` and ``q_N = end``,
    and whether IPOPT converged. ``initial_m``: IPOPT's initial point (a feasible path such as
    ``legs.straight_start_m``; IPOPT struggles from far outside the set), default the target."""
    n = problem.n_slots
    t = np.asarray(target_m, dtype=float) / _L
    s, e = np.asarray(problem.start_m) / _L, np.asarray(problem.end_m) / _L
    par = np.concatenate(
        [t.ravel(order="F"), [(problem.step_m / _L) ** 2], dynamic_params(problem)]
    )
    lbq, ubq = fixed_ends(problem, n)
    x0 = (t if initial_m is None else np.asarray(initial_m, dtype=float) / _L).copy()
    x0[0], x0[-1] = s, e
    solver = _projection_solver(n, problem.end_at_rest)
    sol = solver(
        x0=x0.ravel(order="F"),
        p=par,
        lbx=lbq.ravel(order="F"),
        ubx=ubq.ravel(order="F"),
        lbg=-np.inf,
        ubg=np.full(_n_rows(n, problem.end_at_rest), 1.0 - MARGIN),
    )
    q = np.asarray(sol["x"]).reshape((n, 2), order="F") * _L
    q[0], q[-1] = problem.start_m, problem.end_m
    return q, bool(solver.stats()["success"])
