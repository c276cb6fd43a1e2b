"""Straight legs the vehicle can fly from rest (``dynamics.py``): a closed form and small LPs.

Along a straight leg of direction u the model's force splits into the part along u and the
constant part across it, ``-k w_perp`` ("thrust" model; 0 for "accel"), so a 1-D profile with
``|a + k (v_mean - w_par)| <= A_par = sqrt(A^2 - (k w_perp)^2)`` and ``|v| <= vmax`` is feasible
in 2-D. The fewest moves that cover a leg come from the longest distance n moves can cover, in
closed form (``_reach_m``: the greatest feasible profile); a profile for a given number of moves
is a small LP (scipy's HiGHS). Used to build feasible starts for the joint solve (fly to a hover
point as fast as the vehicle can, hover, leave just in time) and a fast sufficient test of
reachability.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

if TYPE_CHECKING:
    from groundstation.planning.problem import PlanProblem

__all__ = ["fewest_moves", "hover_start_m", "leg_m", "straight_start_m"]

_REL_MARGIN = 1e-6  # relative margin on the bounds: the LP's tolerance stays inside them


def _along(problem: PlanProblem, a: NDArray, b: NDArray) -> tuple[NDArray, float, float, float]:
    """Unit direction a -> b, distance, force bound along it and wind along it."""
    d = b - a
    dist = float(np.linalg.norm(d))
    u = d / dist if dist > 0 else np.array([1.0, 0.0])
    k = problem.force_drag_per_s
    w = np.asarray(problem.force_wind_ne_mps, dtype=float)
    w_par = float(u @ w)
    w_perp = float(u[0] * w[1] - u[1] * w[0])
    a_par2 = problem.accel_max_mps2**2 - (k * w_perp) ** 2
    return u, dist, math.sqrt(max(a_par2, 0.0)), w_par


def _profile(
    problem: PlanProblem,
    dist: float,
    a_par: float,
    w_par: float,
    moves: int,
    *,
    end_at_rest: bool,
    objective: str,
) -> NDArray[np.float64] | None:
    """Velocities v_1..v_moves (1-D, m/s) from rest covering ``dist`` exactly, or None.

    ``objective``: "early" (arrive as early as possible), "late" (leave as late as possible),
    "cruise" (the smallest top speed)."""
    if moves < 1:
        return None if dist > 0 else np.zeros(0)
    h, k = problem.slot_s, problem.force_drag_per_s
    m = moves
    nv = m + (objective == "cruise")
    rows, lo, hi = [], [], []
    amax = a_par * (1 - _REL_MARGIN)
    n_force = m + int(end_at_rest)
    for j in range(n_force):  # force between v_{j} and v_{j+1} (v_0 = 0, v_{m+1} = 0)
        r = np.zeros(nv)
        if j < m:
            r[j] = 1 / h + k / 2
        if j > 0:
            r[j - 1] = -1 / h + k / 2
        rows.append(r)
        lo.append(k * w_par - amax)
        hi.append(k * w_par + amax)
    a_ub = np.vstack([np.array(rows), -np.array(rows)])
    b_ub = np.concatenate([hi, -np.array(lo)])
    vmax = problem.vmax_mps * (1 - _REL_MARGIN)
    bounds = [(-vmax, vmax)] * m
    c = np.zeros(nv)
    if objective == "early":
        c[:m] = -np.arange(m, 0, -1)
    elif objective == "late":
        c[:m] = np.arange(m, 0, -1)
    else:  # cruise: minimise t with |v_j| <= t
        c[m] = 1.0
        bounds.append((0.0, vmax))
        ext = np.zeros((2 * m, nv))
        ext[:m, :m] = np.eye(m)
        ext[m:, :m] = -np.eye(m)
        ext[:, m] = -1.0
        a_ub = np.vstack([a_ub, ext])
        b_ub = np.concatenate([b_ub, np.zeros(2 * m)])
    a_eq = np.zeros((1, nv))
    a_eq[0, :m] = h
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[dist], bounds=bounds, method="highs")
    if res.status != 0:
        return None
    return np.asarray(res.x[:m], dtype=float)


def _reach_m(
    problem: PlanProblem, a_par: float, w_par: float, moves: int, *, end_at_rest: bool
) -> float | None:
    """The longest distance (m) ``moves`` moves from rest can cover under the bounds of
    :func:`_profile`, or None where the closed form does not hold.

    Each force row bounds ``alpha v_{j+1} - beta v_j`` (``alpha = 1/h + k/2``, ``beta = 1/h -
    k/2``). With ``beta > 0`` and rest itself feasible (``|k w_par| <= amax``) every row bounds a
    velocity by an increasing function of its neighbour, so the feasible profiles are closed under
    the element-wise maximum and the greatest one covers the longest distance: the top speed
    after a forward pass (the most acceleration from rest, capped at vmax) and a backward pass
    (the most braking that still stops in time, with ``end_at_rest``), the two passes of a
    time-optimal velocity profile. Every distance from 0 up to it is feasible (the profiles are a
    convex set holding rest). Checked against the LP in tests/planning/test_legs.py."""
    h, k = problem.slot_s, problem.force_drag_per_s
    amax = a_par * (1 - _REL_MARGIN)
    vmax = problem.vmax_mps * (1 - _REL_MARGIN)
    alpha, beta = 1 / h + k / 2, 1 / h - k / 2
    f_hi, f_lo = k * w_par + amax, k * w_par - amax
    if beta <= 0 or f_lo > 0 or f_hi < 0:
        return None
    u = [0.0] * (moves + 1)  # u[0]: at rest
    for j in range(moves):
        u[j + 1] = min(vmax, (f_hi + beta * u[j]) / alpha)
    nxt = 0.0 if end_at_rest else math.inf
    for j in range(moves, 0, -1):
        u[j] = min(u[j], (alpha * nxt - f_lo) / beta)
        nxt = u[j]
    return h * math.fsum(u)


def fewest_moves(
    problem: PlanProblem, a: NDArray, b: NDArray, *, end_at_rest: bool, limit: int
) -> int | None:
    """Fewest slot moves (<= limit) of a straight leg a -> b from rest, or None."""
    u, dist, a_par, w_par = _along(problem, np.asarray(a, float), np.asarray(b, float))
    if dist == 0.0:
        return 0
    if a_par <= abs(problem.force_drag_per_s * w_par):
        return None

    def ok(m: int) -> bool:
        reach = _reach_m(problem, a_par, w_par, m, end_at_rest=end_at_rest)
        if reach is not None:
            return dist <= reach
        profile = _profile(
            problem, dist, a_par, w_par, m, end_at_rest=end_at_rest, objective="early"
        )
        return profile is not None

    lo = max(1, math.ceil(dist / problem.step_m * (1 - 1e-9)))
    if lo > limit:
        return None
    hi = lo
    while not ok(hi):
        if hi >= limit:
            return None
        lo, hi = hi + 1, min(limit, 2 * hi)
    while lo < hi:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid + 1
    return hi


def leg_m(
    problem: PlanProblem,
    a: NDArray,
    b: NDArray,
    moves: int,
    *,
    end_at_rest: bool,
    objective: str,
) -> NDArray[np.float64] | None:
    """Points after a (excluded) to b (included), ``moves`` of them, on a feasible profile."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    u, dist, a_par, w_par = _along(problem, a, b)
    v = _profile(problem, dist, a_par, w_par, moves, end_at_rest=end_at_rest, objective=objective)
    if v is None:
        return None
    s = np.cumsum(v) * problem.slot_s
    s[-1] = dist
    return a + s[:, None] * u


def hover_start_m(problem: PlanProblem, hover_m) -> NDArray[np.float64] | None:
    """Fly to hover_m as fast as the vehicle can from rest, stop, hover, leave as late as
    possible and reach the end at the last slot (at rest if ``end_at_rest``); None if it does
    not fit in the duration."""
    n = problem.n_slots
    s, h, e = (np.asarray(p, float) for p in (problem.start_m, hover_m, problem.end_m))
    m1 = fewest_moves(problem, s, h, end_at_rest=True, limit=n - 2)
    if m1 is None:
        return None
    m2 = fewest_moves(problem, h, e, end_at_rest=problem.end_at_rest, limit=n - 2 - m1)
    if m2 is None:
        return None
    n_hover = n - 1 - m1 - m2  # >= 1: the slot at rest between the two legs
    go = leg_m(problem, s, h, m1, end_at_rest=True, objective="early")
    back = leg_m(problem, h, e, m2, end_at_rest=problem.end_at_rest, objective="late")
    if go is None or back is None or n_hover < 1:
        return None
    parts = [s[None, :], go.reshape(-1, 2), np.repeat(h[None, :], n_hover, axis=0), back]
    return np.vstack(parts)


def straight_start_m(problem: PlanProblem) -> NDArray[np.float64] | None:
    """The straight line start -> end at the lowest top speed the vehicle can fly it, or None
    if no straight profile fits."""
    s, e = np.asarray(problem.start_m, float), np.asarray(problem.end_m, float)
    pts = leg_m(
        problem, s, e, problem.n_slots - 1, end_at_rest=problem.end_at_rest, objective="cruise"
    )
    return None if pts is None else np.vstack([s[None, :], pts.reshape(-1, 2)])
