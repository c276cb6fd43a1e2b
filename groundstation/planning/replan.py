"""Replanning the rest of a mission in flight, pure.

The mission's slot grid stays fixed (slot n at ``t_n = n slot_s`` from the mission start, the
grid the flown-secrecy metric uses). A replan from slot ``k`` (0-based) takes the vehicle's
estimated state at ``t_k`` (position and velocity, north/east) and plans slots ``k..N-1`` again:

- the remaining problem (``remainder_problem``) is the mission's own problem over ``M = N - k``
  slots with ``q'_1`` = the estimated position, ``v'_0`` = the estimated velocity (instead of
  ``v_0 = 0``: ``PlanProblem.initial_velocity_ne_mps``), the same end point, ``end_at_rest``,
  vehicle limits and scene, and the power budget that is left: ``N P - sum_{n<k} p_n`` (the
  power of the slots already flown), i.e. an average ``avg_power_w`` of that over ``M`` slots;
- the old remainder ``q_k..q_{N-1}`` is first moved onto the feasible set from the state
  (``feasibility.project_m``: the feasible path closest to it, what the vehicle can at best fly
  of it; IPOPT starts from the reachability solve's feasible path) and scored with its OLD power, relay-limited (``max(min(R_ub, R_au) - R_ue, 0)``,
  what the flown metric counts): ``old_bps_hz``;
- one joint IPOPT solve (``joint.joint_solve``, capped iterations) warm-started from that
  projection with the exact optimal power, then the exact power step; a path IPOPT left
  slightly outside the limits is pulled back towards the feasible projection (convex
  constraints: bisection on the mix);
- the new remainder is accepted only if every exact constraint holds to ``FEASIBILITY_TOL`` and
  it beats ``old_bps_hz`` by ``min_gain_bps_hz``; otherwise the old plan is kept. The remainder
  may be planned with the vehicle's real bound (``catch_up_accel_mps2``, e.g. its tilt limit,
  above the plan's margin): chasing a reference ahead of it, the vehicle uses that margin, and
  a replan within the plan's bound locks the lag in and flies worse (measured).

Secrecy figures here are MISSION averages of the remaining slots' contributions (the sum over
slots k..N-1 divided by N), so they add to the flown part's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.alternating import optimal_power_w
from groundstation.planning.evaluate import avg_secrecy
from groundstation.planning.feasibility import project_m, reaching_path_m
from groundstation.planning.joint import joint_solve
from groundstation.planning.planner import feasible, pull_back_m
from groundstation.planning.problem import PlanError, PlanProblem

__all__ = [
    "MIN_SLOTS",
    "REPLAN_ITER",
    "ReplanResult",
    "old_from_state",
    "remainder_problem",
    "replan",
]

REPLAN_ITER = 150
"""IPOPT iteration cap of the replan's one joint solve (warm-started, so it rarely needs more;
an iterate stopped at the cap is still used if it is feasible after the pull-back)."""
MIN_SLOTS = 4
"""Fewest remaining slots worth replanning (fewer: the old plan is kept)."""
_SPEED_MARGIN = 1e-6
"""The estimated speed is clipped to ``vmax (1 - margin)``: a plan starts within its own limit."""


@dataclass(frozen=True, kw_only=True)
class ReplanResult:
    """One replan from slot ``from_slot``: ``position_m`` (M, 2) and ``power_w`` (M,) for slots
    ``from_slot..N-1`` (the new remainder if ``accepted``, else the old one unchanged);
    ``old_bps_hz`` the old remainder scored from the state, ``new_bps_hz`` the new one (NaN if
    there is none), both mission averages of the remaining slots; ``reason`` says why it was
    kept or what won; ``solve_s`` the wall time; ``converged`` whether IPOPT reported success;
    ``initial_velocity_ne_mps`` the remainder's ``v_0`` (the state's velocity, clipped to vmax)."""

    from_slot: int
    position_m: NDArray[np.float64]
    power_w: NDArray[np.float64]
    accepted: bool
    reason: str
    old_bps_hz: float
    new_bps_hz: float
    solve_s: float
    converged: bool = False
    initial_velocity_ne_mps: tuple[float, float] = (0.0, 0.0)
    accel_max_mps2: float = math.inf  # the remainder's bound (the plan's, or the catch-up one)

    @property
    def gain_bps_hz(self) -> float:
        """Predicted gain of the mission's average secrecy (NaN without a new plan)."""
        return self.new_bps_hz - self.old_bps_hz


def remainder_problem(
    problem: PlanProblem,
    from_slot: int,
    p_ne_m: NDArray,
    v_ne_mps: NDArray,
    used_power_w: float,
) -> PlanProblem:
    """The problem of slots ``from_slot..N-1`` from the state (``p_ne_m``, ``v_ne_mps``) with the
    budget left after ``used_power_w`` (W summed over the slots flown). Raises ``PlanError`` (or
    its ``TooShortError``) when there is nothing left to plan: no budget, too few slots, or the
    end unreachable from that state."""
    n = problem.n_slots
    m = n - from_slot
    if not (0 <= from_slot and m >= 2):
        raise PlanError(f"from_slot={from_slot!r}: expected 0 <= from_slot <= {n - 2}")
    left_w = problem.budget_w - float(used_power_w)
    if not left_w > 0.0:
        raise PlanError(f"used_power_w={used_power_w!r}: no budget left of {problem.budget_w} W")
    v = np.asarray(v_ne_mps, dtype=float)
    speed = float(np.hypot(*v))
    vmax = problem.vmax_mps * (1.0 - _SPEED_MARGIN)
    if speed > vmax:
        v = v * (vmax / speed)
    return replace(
        problem,
        start_m=tuple(float(x) for x in p_ne_m),
        duration_s=m * problem.slot_s,
        avg_power_w=left_w / m,
        initial_velocity_ne_mps=tuple(float(x) for x in v) if problem.dynamic else (0.0, 0.0),
    )


def _mission_avg(problem: PlanProblem, n_total: int, q: NDArray, p: NDArray) -> float:
    """Sum over these slots of ``max(min(R_ub, R_au) - R_ue, 0)``, divided by the mission's N."""
    m = problem.n_slots
    return avg_secrecy(problem, q, p, relay_limited=True) * m / n_total


def old_from_state(
    rem: PlanProblem, q_old_m: NDArray, *, n_total: int, p_old_w: NDArray
) -> tuple[NDArray[np.float64] | None, float]:
    """The old remainder moved onto the feasible set from the state (``project_m``; None if no
    feasible projection was found) and its score with the OLD power (relay-limited, mission
    average; -inf without a projection)."""
    q_old = np.asarray(q_old_m, dtype=float)
    # IPOPT's initial point: a feasible path from the state that reaches the end (the convex
    # reachability solve); from the old path itself (infeasible) it rarely converges
    init = reaching_path_m(rem) if rem.dynamic else None
    q, _ok = project_m(rem, q_old, initial_m=init)
    if not feasible(rem, q, np.zeros(rem.n_slots)):
        return None, -math.inf
    return q, _mission_avg(rem, n_total, q, np.asarray(p_old_w, dtype=float))


def replan(
    problem: PlanProblem,
    plan_position_m: NDArray,
    plan_power_w: NDArray,
    from_slot: int,
    p_ne_m: NDArray,
    v_ne_mps: NDArray,
    *,
    max_iter: int = REPLAN_ITER,
    min_gain_bps_hz: float = 0.0,
    catch_up_accel_mps2: float | None = None,
    clock: Callable[[], float] | None = None,
) -> ReplanResult:
    """Replan slots ``from_slot..N-1`` of the plan (``plan_position_m`` (N, 2), ``plan_power_w``
    (N,)) from the state at slot ``from_slot``; never raises on a failed replan (the result
    then keeps the old remainder, ``accepted=False``). ``min_gain_bps_hz``: the mission-average
    gain over the old remainder a new plan needs to be accepted. ``catch_up_accel_mps2``: the
    bound (same model) of the remainder, new and old, if above the plan's: what the vehicle
    really has when it chases a reference ahead of it (its tilt limit). ``clock`` (s, injected: the
    core reads no clock) only measures ``solve_s`` (NaN without one)."""
    clock = clock or (lambda: math.nan)
    t0 = clock()
    q_all = np.asarray(plan_position_m, dtype=float)
    p_all = np.asarray(plan_power_w, dtype=float)
    n = problem.n_slots
    k = int(from_slot)
    q_old, p_old = q_all[k:].copy(), p_all[k:].copy()
    v0 = tuple(float(x) for x in np.asarray(v_ne_mps, dtype=float))
    accel = problem.accel_max_mps2

    def result(q_m, p_w, accepted: bool, reason: str, old: float, new: float, ok: bool):
        return ReplanResult(
            from_slot=k,
            position_m=q_m,
            power_w=p_w,
            accepted=accepted,
            reason=reason,
            old_bps_hz=old,
            new_bps_hz=new,
            solve_s=clock() - t0,
            converged=ok,
            initial_velocity_ne_mps=v0,
            accel_max_mps2=accel,
        )

    def keep(reason: str, old: float = math.nan, new: float = math.nan, ok: bool = False):
        return result(q_old, p_old, False, reason, old, new, ok)

    if n - k < MIN_SLOTS:
        return keep(f"only {n - k} slots left (< {MIN_SLOTS})")
    try:
        rem = remainder_problem(problem, k, p_ne_m, v_ne_mps, float(np.sum(p_all[:k])))
        if catch_up_accel_mps2 is not None and catch_up_accel_mps2 > rem.accel_max_mps2:
            rem = replace(rem, accel_max_mps2=float(catch_up_accel_mps2))
    except PlanError as e:
        return keep(f"no remaining problem: {e}")
    v0, accel = rem.initial_velocity_ne_mps, rem.accel_max_mps2
    q_proj, old = old_from_state(rem, q_old, n_total=n, p_old_w=p_old)
    if q_proj is None:
        return keep("no feasible path near the old plan from this state")

    p_ws = optimal_power_w(rem, q_proj)
    q, _p, ok = joint_solve(rem, q_proj, p_ws, max_iter=max_iter)
    p = optimal_power_w(rem, q)
    if not feasible(rem, q, p):
        q = pull_back_m(rem, q, q_proj)  # the projection itself if nothing nearer is feasible
        p = optimal_power_w(rem, q)
    if not feasible(rem, q, p):
        return keep("the new plan breaks a constraint", old)
    new = _mission_avg(rem, n, q, p)
    if not new >= old + min_gain_bps_hz:
        return keep(f"no gain ({new - old:+.2e} bps/Hz)", old, new, ok)
    reason = f"{'converged' if ok else 'iteration cap'}, gain {new - old:+.4f} bps/Hz"
    return result(q, p, True, reason, old, new, ok)
