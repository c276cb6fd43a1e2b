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
    "HoverBound",
    "hover_upper_bound",
    "hover_value_map",
    "scene_grid_m",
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


@dataclass(frozen=True, kw_only=True)
class HoverBound:
    """The hover bound (bps/Hz), the best hover point (north, east) m, the budget's multiplier
    ``lam`` (bps/Hz per W; 0 when the budget does not bind) and the hover power (W)."""

    bound_bps_hz: float
    point_m: tuple[float, float]
    lam: float
    power_w: float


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
    a, e, cap = problem.channel(np.atleast_2d(q_m))
    p = power_at_multiplier_w(a, e, cap, lam)
    return np.log2(1 + a * p) - np.log2(1 + e * p) - lam * p, p


def scene_grid_m(problem: PlanProblem, spacing_m: float) -> NDArray[np.float64]:
    """Grid (K, 2) m over the scene's bounding box grown by twice the altitude."""
    pts = np.array([problem.start_m, problem.end_m, problem.bs_m, problem.bob_m, problem.eve_m])
    lo = pts.min(axis=0) - 2 * problem.altitude_m
    hi = pts.max(axis=0) + 2 * problem.altitude_m
    gx, gy = np.meshgrid(
        np.arange(lo[0], hi[0] + spacing_m, spacing_m),
        np.arange(lo[1], hi[1] + spacing_m, spacing_m),
        indexing="ij",
    )
    return np.column_stack([gx.ravel(), gy.ravel()])


def _max_value(problem: PlanProblem, lam: float, grid: NDArray) -> tuple[float, NDArray]:
    """Max over q of the per-slot Lagrangian value: the two best grid points, each refined by
    three levels of zoomed 41 x 41 grids (robust to the kinks where the power cap switches)."""
    v, _ = hover_value_map(problem, lam, grid)
    best_v, best_q = float(np.max(v)), grid[int(np.argmax(v))]
    spacing = float(np.max(np.abs(np.diff(grid[:2], axis=0)))) or 1.0
    u = np.linspace(-1.0, 1.0, 41)
    du = np.stack(np.meshgrid(u, u, indexing="ij"), axis=-1).reshape(-1, 2)
    for k in np.argsort(-v)[:2]:
        x, half = grid[k], spacing
        for _ in range(4):
            pts = x + half * du
            vz, _ = hover_value_map(problem, lam, pts)
            j = int(np.argmax(vz))
            x, half = pts[j], half / 10.0
            if vz[j] > best_v:
                best_v, best_q = float(vz[j]), x
    return best_v, best_q


def hover_upper_bound(
    problem: PlanProblem, *, spacing_m: float = 10.0, extra_points_m: NDArray | None = None
) -> HoverBound:
    """Upper bound on the average secrecy rate of ANY plan of this scene (any duration):
    the Lagrangian dual of the budget, ``min_lam [lam P + max_q max_p (f(p; q) - lam p)]``:
    hovering for ever at the best point with the best power. The inner max over q is found on a
    ``spacing_m`` grid (plus ``extra_points_m`` (K, 2) m, e.g. a plan's positions) and refined
    locally (zoomed grids); the outer min by bounded search. Numerically the inner max is a
    (very good) lower estimate of the supremum, so the bound is exact only up to it."""
    grid = scene_grid_m(problem, spacing_m)
    if extra_points_m is not None:
        grid = np.vstack([grid, np.asarray(extra_points_m, dtype=float).reshape(-1, 2)])

    def dual(lam: float) -> float:
        return lam * problem.avg_power_w + _max_value(problem, lam, grid)[0]

    a, e, _ = problem.channel(grid)
    lam_hi = max(float(np.max(np.where(a > e, (a - e) / np.log(2), 0.0))), 1e-12)
    d0 = dual(0.0)
    lam, best = 0.0, d0
    # the dual is convex in lam; it is minimised at 0 when the budget does not bind
    if dual(1e-9 * lam_hi) < d0:
        res = minimize_scalar(
            dual, bounds=(0.0, lam_hi), method="bounded", options={"xatol": 1e-10 * lam_hi}
        )
        if res.fun < best:
            lam, best = float(res.x), float(res.fun)
    _, point = _max_value(problem, lam, grid)
    _, p = hover_value_map(problem, lam, point[None, :])
    return HoverBound(
        bound_bps_hz=best,
        point_m=(float(point[0]), float(point[1])),
        lam=lam,
        power_w=float(p[0]),
    )
