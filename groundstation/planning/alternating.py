"""Alternating optimisation of section 3.2: exact power step, SCA trajectory step, repeat.

Every iterate is feasible for the true problem (13) (the power step enforces causality in
closed form; the trajectory step uses inner approximations), and a step is only kept if the
exact objective does not decrease, so the objective history is non-decreasing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.evaluate import objective_bps_hz, violations
from groundstation.planning.power import water_fill_w
from groundstation.planning.problem import PlanProblem
from groundstation.planning.trajectory import trajectory_sca_step

__all__ = ["AoResult", "alternating", "optimal_power_w"]


@dataclass(frozen=True, kw_only=True)
class AoResult:
    """Result of the AO: trajectory (N, 2) m, power (N,) W, exact objective per iteration
    (bps/Hz, mean over slots), iterations run and whether it converged."""

    position_m: NDArray[np.float64]
    power_w: NDArray[np.float64]
    history: tuple[float, ...]
    iterations: int
    converged: bool


def optimal_power_w(problem: PlanProblem, q_m: NDArray) -> NDArray[np.float64]:
    """Exact optimal power (W) for the fixed trajectory q_m: the water-filling of power.py."""
    a, e, cap = problem.channel(q_m)
    return water_fill_w(a, e, cap * (1.0 - 1e-12), problem.budget_w)


def alternating(
    problem: PlanProblem,
    q0_m: NDArray,
    *,
    max_iter: int = 40,
    rel_tol: float = 1e-6,
    progress: Callable[[int, float], None] | None = None,
) -> AoResult:
    """Run the AO from the trajectory q0_m (N, 2) m (must satisfy the speed limit)."""
    q = np.asarray(q0_m, dtype=float).copy()
    p = optimal_power_w(problem, q)
    f = objective_bps_hz(problem, q, p)
    history = [f]
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        q_new, _ = trajectory_sca_step(problem, q, p)
        p_new = optimal_power_w(problem, q_new)
        f_new = objective_bps_hz(problem, q_new, p_new)
        viol = violations(problem, q_new, p_new)
        if f_new < f or max(viol.values()) > 1e-9:
            converged = True  # no further (feasible) ascent from here
            break
        gain = f_new - f
        q, p, f = q_new, p_new, f_new
        history.append(f)
        if progress is not None:
            progress(it, f)
        if gain <= rel_tol * max(abs(f), 1e-3):
            converged = True
            break
    return AoResult(
        position_m=q, power_w=p, history=tuple(history), iterations=it, converged=converged
    )
