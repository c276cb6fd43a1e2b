"""Replanning the rest of a mission from the vehicle's estimated state (issue 10, item 5 core).

Pure: no I/O, no threads; the flight loop decides when to call it and keeps flying the old plan
until the new one is ready. ``replan(problem, position_m, power_w, state)`` plans slots k..N-1
(k = the first slot at or after the state's time, 0-based) from the state propagated to slot k,
``q_k = p + v (t_k - t)`` with ``v_0 = v`` (the vehicle is moving, not hovering), to the same
end, within the same limits, with the power budget that is left:
``(N P - sum of the planned power of slots 0..k-1) / (N - k)`` on average.

Warm start: the old plan's remainder shifted onto the estimated position (the offset fades out
linearly towards the end), projected onto the limits from the new state (a convex problem,
``feasibility.project_m``), then the joint solve, then the exact power step. The result is the
best of: that, the projected warm start and, when it is feasible from the new state (the vehicle
is on its plan), the old remainder itself, so it is never worse than the old plan's remainder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.alternating import optimal_power_w
from groundstation.planning.evaluate import avg_secrecy, objective_bps_hz, violations
from groundstation.planning.feasibility import project_m
from groundstation.planning.joint import joint_solve
from groundstation.planning.planner import FEASIBILITY_TOL, JOINT_ITER_DYNAMIC
from groundstation.planning.problem import PlanError, PlanProblem

__all__ = ["EstimatedState", "Replan", "replan", "rest_problem"]


@dataclass(frozen=True, kw_only=True)
class EstimatedState:
    """The vehicle's estimate at mission time ``t_s`` (s after the plan's first slot):
    position ``p_ne_m`` and velocity ``v_ne_mps`` in the plan's [north, east] frame."""

    t_s: float
    p_ne_m: tuple[float, float]
    v_ne_mps: tuple[float, float]


@dataclass(frozen=True, kw_only=True)
class Replan:
    """The rest of the mission from slot ``first_slot`` (0-based): ``time_s`` (M,) mission
    times, ``position_m`` (M, 2), ``power_w`` (M,); ``avg_secrecy_bps_hz`` the mean secrecy over
    those M slots; ``old_remainder_bps_hz`` the old plan's over the same slots (``None`` if the
    old remainder cannot be flown from the state); ``source`` which candidate won ("joint",
    "warm_start" or "old_plan"); ``problem`` the sub-problem."""

    first_slot: int
    time_s: NDArray[np.float64]
    position_m: NDArray[np.float64]
    power_w: NDArray[np.float64]
    avg_secrecy_bps_hz: float
    old_remainder_bps_hz: float | None
    source: str
    problem: PlanProblem


def rest_problem(problem: PlanProblem, state: EstimatedState, power_w: NDArray) -> tuple[
    int, PlanProblem
]:
    """The sub-problem of slots k..N-1 from the state (see the module doc) and k."""
    n, h = problem.n_slots, problem.slot_s
    k = max(1, math.ceil(state.t_s / h - 1e-9))
    if k > n - 2:
        raise PlanError(f"state.t_s={state.t_s!r}: expected a time before the last two slots")
    p = np.asarray(state.p_ne_m, dtype=float)
    v = np.asarray(state.v_ne_mps, dtype=float)
    q_k = p + v * (k * h - state.t_s)
    m = n - k
    left_w = problem.budget_w - float(np.sum(np.asarray(power_w, dtype=float)[:k]))
    avg = max(left_w / m, 1e-9 * problem.avg_power_w)
    sub = replace(
        problem,
        start_m=(float(q_k[0]), float(q_k[1])),
        duration_s=m * h,
        avg_power_w=avg,
        start_velocity_ne_mps=(float(v[0]), float(v[1])),
    )
    return k, sub


def _feasible(pr: PlanProblem, q: NDArray, p: NDArray) -> bool:
    return max(violations(pr, q, p).values()) <= FEASIBILITY_TOL


def replan(
    problem: PlanProblem,
    position_m: NDArray,
    power_w: NDArray,
    state: EstimatedState,
    *,
    max_iter: int = JOINT_ITER_DYNAMIC,
) -> Replan:
    """Replan the rest of ``problem``'s mission (current plan ``position_m`` (N, 2),
    ``power_w`` (N,)) from ``state``. Raises ``PlanError`` (``TooShortError`` with the
    shortest duration) if the end can no longer be reached within the mission."""
    k, sub = rest_problem(problem, state, power_w)
    q_old = np.asarray(position_m, dtype=float)[k:]
    p_old = np.asarray(power_w, dtype=float)[k:]
    m = sub.n_slots
    fade = np.linspace(1.0, 0.0, m)[:, None]
    warm = q_old + fade * (np.asarray(sub.start_m) - q_old[0])
    cands: list[tuple[float, str, NDArray, NDArray]] = []
    if sub.dynamic:
        warm, _ = project_m(sub, warm, initial_m=warm)
    p_warm = optimal_power_w(sub, warm)
    if _feasible(sub, warm, p_warm):
        cands.append((objective_bps_hz(sub, warm, p_warm), "warm_start", warm, p_warm))
    old_value = None
    if _feasible(sub, q_old, p_old):
        old_value = avg_secrecy(sub, q_old, p_old)
        cands.append((objective_bps_hz(sub, q_old, p_old), "old_plan", q_old, p_old))
    start_q, start_p = (cands[0][2], cands[0][3]) if cands else (warm, p_warm)
    q, _, _ = joint_solve(sub, start_q, start_p, max_iter=max_iter)
    p = optimal_power_w(sub, q)
    if sub.dynamic and not _feasible(sub, q, p):
        q, _ = project_m(sub, q, initial_m=q)
        p = optimal_power_w(sub, q)
    if _feasible(sub, q, p):
        cands.append((objective_bps_hz(sub, q, p), "joint", q, p))
    if not cands:
        raise PlanError("replan: no path within the limits found from the state")
    _, source, q, p = max(cands, key=lambda c: c[0])
    return Replan(
        first_slot=k,
        time_s=problem.time_s[k:],
        position_m=q,
        power_w=p,
        avg_secrecy_bps_hz=avg_secrecy(sub, q, p),
        old_remainder_bps_hz=old_value,
        source=source,
        problem=sub,
    )
