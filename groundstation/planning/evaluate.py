"""Exact evaluation of a plan: objective, reported secrecy rate and constraint violations."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.dynamics import specific_force_mps2
from groundstation.planning.problem import PlanProblem
from groundstation.secrecy import Rates, secrecy_per_slot_bps_hz, worst_case_rates_bps_hz

__all__ = ["avg_secrecy", "objective_bps_hz", "plan_rates", "violations"]


def plan_rates(
    problem: PlanProblem, q_m: NDArray, power_w: NDArray, *, discs: tuple | None = None
) -> Rates:
    """Exact rates (bps/Hz) of eqs. (4)-(6) for the plan, ``R_ue`` the worst eavesdropper's at
    its worst point of ``discs`` (default the objective's, ``problem.discs``; one known Eve: the
    paper's rates to the bit)."""
    return worst_case_rates_bps_hz(
        q_m,
        power_w=power_w,
        bs_power_w=problem.bs_power_w,
        gamma0_per_w=problem.gamma0_per_w,
        altitude_m=problem.altitude_m,
        bs_m=problem.bs_m,
        bob_m=problem.bob_m,
        eves=problem.discs if discs is None else discs,
    )


def objective_bps_hz(problem: PlanProblem, q_m: NDArray, power_w: NDArray) -> float:
    """The planner's objective (13a) divided by N: mean of ``R_ub,n - R_ue,n`` (not clipped)."""
    r = plan_rates(problem, q_m, power_w)
    return float(np.mean(r.r_ub - r.r_ue))


def avg_secrecy(
    problem: PlanProblem,
    q_m: NDArray,
    power_w: NDArray,
    *,
    relay_limited: bool = False,
    discs: tuple | None = None,
) -> float:
    """Reported average secrecy rate, mean of ``max(R_ub - R_ue, 0)`` (bps/Hz); with
    ``relay_limited`` of ``max(min(R_ub, R_au) - R_ue, 0)``; ``discs`` as in :func:`plan_rates`."""
    r = plan_rates(problem, q_m, power_w, discs=discs)
    return float(np.mean(secrecy_per_slot_bps_hz(r, relay_limited=relay_limited)))


def violations(problem: PlanProblem, q_m: NDArray, power_w: NDArray) -> dict[str, float]:
    """Largest violation of every exact constraint of (13) and of the vehicle's limits from
    rest (``dynamics.py``), in the constraint's own unit (m, m/s, W, bps/Hz or m/s^2); 0 means
    satisfied."""
    q = np.asarray(q_m, dtype=float)
    p = np.asarray(power_w, dtype=float)
    r = plan_rates(problem, q, np.maximum(p, 0.0))
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    force = 0.0
    if problem.dynamic and q.shape == (problem.n_slots, 2):
        f = specific_force_mps2(
            q,
            problem.slot_s,
            end_at_rest=problem.end_at_rest,
            drag_per_s=problem.force_drag_per_s,
            wind_ne_mps=problem.force_wind_ne_mps,
            initial_velocity_ne_mps=problem.initial_velocity_ne_mps,
        )
        force = float(max(np.max(np.linalg.norm(f, axis=1)) - problem.accel_max_mps2, 0.0))
    return {
        "start_m": float(np.linalg.norm(q[0] - np.asarray(problem.start_m))),
        "end_m": float(np.linalg.norm(q[-1] - np.asarray(problem.end_m))),
        "speed_mps": float(max(np.max(steps) / problem.slot_s - problem.vmax_mps, 0.0)),
        "budget_w": float(max(np.sum(p) - problem.budget_w, 0.0)),
        "nonneg_w": float(max(-np.min(p), 0.0)),
        "peak_w": float(max(np.max(p) - problem.peak_power_w, 0.0)),
        "causality_bps_hz": float(max(np.max(r.r_ub - r.r_au), 0.0)),
        "force_mps2": force,  # the model's |a_n| or |a_n + k (v_mean - w)| over accel_max
        "shape": float(q.shape != (problem.n_slots, 2) or p.shape != (problem.n_slots,)),
    }
