"""Initial trajectories for the local solvers: straight line and hover-at-a-point paths."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.baselines import scene_grid_m
from groundstation.planning.problem import PlanProblem

__all__ = ["hover_candidates_m", "hover_path_m"]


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
    problem: PlanProblem,
    value_fn: Callable[[NDArray], NDArray],
    *,
    spacing_m: float = 10.0,
    count: int = 3,
    separation_m: float = 60.0,
) -> list[tuple[float, float]]:
    """The ``count`` best hover points by ``value_fn`` ((K, 2) m -> (K,)) among those the UAV
    can visit within the duration, at least ``separation_m`` apart."""
    grid = scene_grid_m(problem, spacing_m)
    reach = (problem.n_slots - 3) * problem.step_m
    d = np.linalg.norm(grid - problem.start_m, axis=1) + np.linalg.norm(
        grid - problem.end_m, axis=1
    )
    grid = grid[d <= reach]
    if len(grid) == 0:
        return []
    v = value_fn(grid)
    out: list[tuple[float, float]] = []
    for k in np.argsort(-v):
        g = grid[k]
        if all(math.dist(g, o) > separation_m for o in out):
            out.append((float(g[0]), float(g[1])))
        if len(out) >= count:
            break
    return out
