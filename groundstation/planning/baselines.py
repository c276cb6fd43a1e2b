"""Baselines and bounds: straight flight (equal or optimised power) and the hover upper bound."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from groundstation.planning.evaluate import avg_secrecy
from groundstation.planning.power import power_at_multiplier_w, water_fill_w
from groundstation.planning.problem import PlanProblem

__all__ = [
    "Baseline",
    "hover_upper_bound",
    "straight_equal_power",
    "straight_line_m",
    "straight_optimal_power",
]


@dataclass(frozen=True, kw_only=True)
class Baseline:
    """A baseline plan: positions (N, 2) m, powers (N,) W, and its average secrecy (bps/Hz)."""

    position_m: NDArray[np.float64]
    power_w: NDArray[np.float64]
    avg_secrecy_bps_hz: float


def straight_line_m(problem: PlanProblem) -> NDArray[np.float64]:
    """Straight flight from start to end at constant speed, arriving at the last slot (N, 2) m."""
    s = np.linspace(0.0, 1.0, problem.n_slots)[:, None]
    return (1.0 - s) * np.asarray(problem.start_m) + s * np.asarray(problem.end_m)


def straight_equal_power(problem: PlanProblem) -> Baseline:
    """Straight flight, equal power ``avg_power_w`` in every slot, capped by causality (13b)
    and the peak limit (so the budget is never exceeded)."""
    q = straight_line_m(problem)
    _, _, cap = problem.channel(q)
    p = np.minimum(problem.avg_power_w, cap)
    return Baseline(position_m=q, power_w=p, avg_secrecy_bps_hz=avg_secrecy(problem, q, p))


def straight_optimal_power(problem: PlanProblem) -> Baseline:
    """Straight flight with the exact optimal power (water-filling) for that trajectory."""
    q = straight_line_m(problem)
    a, e, cap = problem.channel(q)
    p = water_fill_w(a, e, cap, problem.budget_w)
    return Baseline(position_m=q, power_w=p, avg_secrecy_bps_hz=avg_secrecy(problem, q, p))


def hover_value_map(
    problem: PlanProblem, lam: float, q_m: NDArray
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-slot Lagrangian value ``max_p f(p; q) - lam p`` (bps/Hz) at positions q_m (K, 2),
    and the maximising power (W)."""
    a, e, cap = problem.channel(q_m)
    p = power_at_multiplier_w(a, e, cap, lam)
    return np.log2(1 + a * p) - np.log2(1 + e * p) - lam * p, p


def _grid(problem: PlanProblem, spacing_m: float) -> NDArray[np.float64]:
    pts = np.array([problem.start_m, problem.end_m, problem.bs_m, problem.bob_m, problem.eve_m])
    lo = pts.min(axis=0) - 2 * problem.altitude_m
    hi = pts.max(axis=0) + 2 * problem.altitude_m
    xs = np.arange(lo[0], hi[0] + spacing_m, spacing_m)
    ys = np.arange(lo[1], hi[1] + spacing_m, spacing_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


def hover_upper_bound(problem: PlanProblem, *, spacing_m: float = 2.0) -> tuple[float, Point2]:
    """Upper bound on the average secrecy of ANY plan (any duration): the Lagrangian dual of
    the budget, ``min_lam [lam P + max_q max_p (f(p; q) - lam p)]``, i.e. hovering for ever at the
    best point with the best power. Maximised over a grid of ``spacing_m`` (the grid maximum is
    within a grid cell of the true one; the bound is reported from the grid). Returns the
    bound (bps/Hz) and the best hover point (north, east) m."""
    grid = _grid(problem, spacing_m)

    def dual(lam: float) -> float:
        v, _ = hover_value_map(problem, lam, grid)
        return lam * problem.avg_power_w + float(np.max(v))

    a, e, _ = problem.channel(grid)
    lam_hi = float(np.max(np.where(a > e, (a - e) / np.log(2), 0.0)))
    res = minimize_scalar(
        dual,
        bounds=(0.0, max(lam_hi, 1e-12)),
        method="bounded",
        options={"xatol": 1e-12 * max(lam_hi, 1e-12)},
    )
    lam = float(res.x) if res.fun < dual(0.0) else 0.0
    v, _ = hover_value_map(problem, lam, grid)
    k = int(np.argmax(v))
    return lam * problem.avg_power_w + float(v[k]), (float(grid[k, 0]), float(grid[k, 1]))


Point2 = tuple[float, float]
