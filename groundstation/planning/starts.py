"""Initial trajectories for the local solvers: straight line and hover-at-a-point paths."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.problem import PlanProblem

__all__ = ["hover_path_m", "hover_candidates_m"]


def _leg(a: NDArray, b: NDArray, step_m: float) -> NDArray[np.float64]:
    """Points from a (excluded) to b (included) at most step_m apart, at full speed."""
    d = float(np.linalg.norm(b - a))
    k = max(1, math.ceil(d / step_m * (1 + 1e-9)))
    s = np.arange(1, k + 1)[:, None] / k
    return a + s * (b - a)


def hover_path_m(problem: PlanProblem, hover_m: tuple[float, float]) -> NDArray[np.float64] | None:
    """Fly at full speed to hover_m, hover, then fly on to the end arriving just in time.

    Returns (N, 2) m, or None if the hover point cannot be visited within the duration.
    """
    n = problem.n_slots
    s = np.asarray(problem.start_m, dtype=float)
    h = np.asarray(hover_m, dtype=float)
    e = np.asarray(problem.end_m, dtype=float)
    go = _leg(s, h, problem.step_m)
    back = _leg(h, e, problem.step_m)
    n_hover = n - 1 - len(go) - len(back)
    if n_hover < 0:
        return None
    return np.vstack([s[None, :], go, np.repeat(h[None, :], n_hover, axis=0), back])


def hover_candidates_m(
    problem: PlanProblem, value_fn, *, spacing_m: float = 10.0, count: int = 3
) -> list[tuple[float, float]]:
    """Best distinct hover points by value_fn (K, 2) -> (K,) among the points reachable within
    the duration, at least a few grid cells apart."""
    pts = np.array([problem.start_m, problem.end_m, problem.bs_m, problem.bob_m, problem.eve_m])
    lo = pts.min(axis=0) - 2 * problem.altitude_m
    hi = pts.max(axis=0) + 2 * problem.altitude_m
    gx, gy = np.meshgrid(
        np.arange(lo[0], hi[0] + spacing_m, spacing_m),
        np.arange(lo[1], hi[1] + spacing_m, spacing_m),
        indexing="ij",
    )
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    reach = (problem.n_slots - 3) * problem.step_m
    d = np.linalg.norm(grid - problem.start_m, axis=1) + np.linalg.norm(
        grid - problem.end_m, axis=1
    )
    grid = grid[d <= reach]
    if len(grid) == 0:
        return []
    v = value_fn(grid)
    order = np.argsort(-v)
    out: list[tuple[float, float]] = []
    for k in order:
        g = grid[k]
        if all(math.dist(g, o) > 6 * spacing_m for o in out):
            out.append((float(g[0]), float(g[1])))
        if len(out) >= count:
            break
    return out
