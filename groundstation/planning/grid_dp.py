"""Global search over grid paths by dynamic programming: an independent check and a start.

For a budget multiplier ``lam`` the Lagrangian of (13) separates per slot: the best power at q
is ``argmax_p f(p; q) - lam p`` on ``[0, cap(q)]`` (``baselines.hover_value_map``), so the best
trajectory maximises ``sum_n g(q_n)`` over paths with moves of at most ``vmax * slot``. On a
square grid (anchored at the start) this is solved exactly by DP; with ``lam = 0`` and a budget
that does not bind, the DP value is the global optimum over grid paths. The end is snapped to the
nearest grid node, and the path's last point is then replaced by the exact end (so the last move
may exceed the speed limit by at most half a grid diagonal; the local solvers repair that).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.baselines import hover_value_map
from groundstation.planning.problem import PlanProblem

__all__ = ["grid_dp_path_m"]


def grid_dp_path_m(
    problem: PlanProblem, *, lam: float = 0.0, spacing_m: float = 5.0
) -> tuple[NDArray[np.float64], float]:
    """Best grid path (N, 2) m for multiplier ``lam`` and its mean Lagrangian value (bps/Hz)."""
    n = problem.n_slots
    start = np.asarray(problem.start_m, dtype=float)
    end = np.asarray(problem.end_m, dtype=float)
    pts = np.array([problem.start_m, problem.end_m, problem.bs_m, problem.bob_m, problem.eve_m])
    margin = 2 * problem.altitude_m
    lo = np.floor((pts.min(axis=0) - margin - start) / spacing_m).astype(int)
    hi = np.ceil((pts.max(axis=0) + margin - start) / spacing_m).astype(int)
    ii = np.arange(lo[0], hi[0] + 1)
    jj = np.arange(lo[1], hi[1] + 1)
    gx, gy = np.meshgrid(start[0] + ii * spacing_m, start[1] + jj * spacing_m, indexing="ij")
    shape = gx.shape
    cells = np.column_stack([gx.ravel(), gy.ravel()])
    g = hover_value_map(problem, lam, cells)[0].reshape(shape)
    d_start = np.linalg.norm(cells - start, axis=1).reshape(shape)
    end_idx = np.unravel_index(int(np.argmin(np.linalg.norm(cells - end, axis=1))), shape)
    d_end = np.linalg.norm(cells - cells[np.ravel_multi_index(end_idx, shape)], axis=1).reshape(
        shape
    )
    r = int(math.floor(problem.step_m / spacing_m + 1e-9))
    offs = [
        (di, dj)
        for di in range(-r, r + 1)
        for dj in range(-r, r + 1)
        if math.hypot(di, dj) * spacing_m <= problem.step_m * (1 + 1e-12)
    ]
    step = problem.step_m
    tol = 1e-9 * step
    v = np.full(shape, -np.inf)
    s_idx = (-lo[0], -lo[1])
    v[s_idx] = g[s_idx]
    arg = np.zeros((n, *shape), dtype=np.int16)
    pad = np.full((shape[0] + 2 * r, shape[1] + 2 * r), -np.inf)
    for k in range(1, n):
        pad[r:-r, r:-r] = v
        best = np.full(shape, -np.inf)
        best_o = np.zeros(shape, dtype=np.int16)
        for o, (di, dj) in enumerate(offs):
            cand = pad[r - di : r - di + shape[0], r - dj : r - dj + shape[1]]
            better = cand > best
            best = np.where(better, cand, best)
            best_o = np.where(better, o, best_o)
        ok = (d_start <= k * step + tol) & (d_end <= (n - 1 - k) * step + tol)
        v = np.where(ok, best + g, -np.inf)
        arg[k] = best_o
    value = float(v[end_idx])
    path = np.empty((n, 2))
    idx = end_idx
    for k in range(n - 1, -1, -1):
        path[k] = (gx[idx], gy[idx])
        if k > 0:
            di, dj = offs[arg[k][idx]]
            idx = (idx[0] - di, idx[1] - dj)
    path[0] = start
    path[-1] = end
    return path, value / n
