"""``plan(problem) -> PlanResult``: multi-start AO / joint solve, best plan kept.

Pipeline (``method``):

- ``"joint"`` (default, fast): from every start (hover paths at the best hover points, and the
  straight line), the exact optimal power, then the joint IPOPT solve of (13), then the exact
  power step again; keep the best.
- ``"ao"``: the paper's alternating optimisation (section 3.2) from every start.
- ``"ao+joint"``: the AO from every start, then the joint solve warm-started from each AO result.

Every returned plan satisfies every exact constraint of (13) (checked before returning; a
candidate that fails is discarded), and ``avg_secrecy_bps_hz`` is always re-evaluated exactly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.alternating import alternating, optimal_power_w
from groundstation.planning.baselines import (
    hover_upper_bound,
    hover_value_map,
    straight_equal_power,
    straight_line_m,
    straight_optimal_power,
)
from groundstation.planning.evaluate import avg_secrecy, objective_bps_hz, violations
from groundstation.planning.feasibility import project_m, reaching_path_m
from groundstation.planning.grid_dp import grid_dp_path_m
from groundstation.planning.joint import joint_solve
from groundstation.planning.legs import hover_start_m, straight_start_m
from groundstation.planning.problem import PlanError, PlanProblem
from groundstation.planning.starts import hover_candidates_m, hover_path_m

__all__ = ["DEFAULT_STARTS", "FEASIBILITY_TOL", "METHODS", "START_KINDS", "PlanResult", "plan"]

METHODS = ("joint", "ao", "ao+joint")
START_KINDS = ("hover", "straight", "dp")
DEFAULT_STARTS = ("hover", "straight")
STRAIGHT_JOINT_ITER = 100
"""IPOPT iteration budget of the joint solve from the straight-line start (JOINT_ITER otherwise;
with the vehicle's limits the straight start is kept as it is, a feasible baseline: the joint
solve from it never converged in 300 iterations and never won)."""
JOINT_ITER = 300
JOINT_ITER_DYNAMIC = 300
"""With the vehicle's limits IPOPT needs 200-530 iterations at N = 120 to converge fully; after
300 the plan (projected onto the limits) is within 4e-4 bps/Hz of it (docs/planning.md)."""
FEASIBILITY_TOL = 1e-6
"""Largest violation (m, W or bps/Hz) of any exact constraint a returned plan may have."""

Progress = Callable[[str], None]


@dataclass(frozen=True, kw_only=True)
class PlanResult:
    """A plan in the paper frame: ``time_s`` (N,) slot start times, ``position_m`` (N, 2)
    [north, east] m at altitude ``problem.altitude_m``, ``power_w`` (N,) UAV power.

    ``avg_secrecy_bps_hz`` is the exact mean of ``max(R_ub - R_ue, 0)`` with Eve at the centre
    points (the worst of them with several), ``avg_worst_case_secrecy_bps_hz`` the same against
    each eavesdropper's worst point of its disc (equal with every radius 0); ``objective`` what
    the plan maximised (``"nominal"``: the centres, ``"worst_case"``: the discs);
    ``objective_history`` the exact objective (mean of ``R_ub - R_ue``, bps/Hz) after each
    iteration of the winning run (non-decreasing); ``method`` and ``start`` name the winner; ``baselines`` holds the
    baselines' average secrecy (bps/Hz); ``status`` is ``"converged"`` or ``"not_converged"``
    (the plan is feasible either way); ``solve_s`` the wall time of ``plan`` (s).
    """

    time_s: NDArray[np.float64]
    position_m: NDArray[np.float64]
    power_w: NDArray[np.float64]
    avg_secrecy_bps_hz: float
    objective_history: tuple[float, ...]
    method: str
    start: str
    baselines: Mapping[str, float] = field(default_factory=dict)
    status: str = "converged"
    solve_s: float = float("nan")
    model: str = "accel"
    accel_max_mps2: float = float("inf")
    end_at_rest: bool = False
    objective: str = "nominal"
    avg_worst_case_secrecy_bps_hz: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-ready dict with the documented PLAN.json keys."""
        return {
            "time_s": self.time_s.tolist(),
            "position_m": self.position_m.tolist(),
            "power_w": self.power_w.tolist(),
            "avg_secrecy_bps_hz": self.avg_secrecy_bps_hz,
            "objective_history": list(self.objective_history),
            "method": self.method,
            "start": self.start,
            "baselines": dict(self.baselines),
            "status": self.status,
            "solve_s": self.solve_s,
            # the vehicle's limits the plan meets; accel_max_mps2 null = none (the paper's plan)
            "model": self.model,
            "accel_max_mps2": self.accel_max_mps2 if math.isfinite(self.accel_max_mps2) else None,
            "end_at_rest": self.end_at_rest,
            "objective": self.objective,
            "avg_worst_case_secrecy_bps_hz": self.avg_worst_case_secrecy_bps_hz,
        }


@dataclass(frozen=True)
class _Candidate:
    q: NDArray
    p: NDArray
    history: tuple[float, ...]
    method: str
    start: str
    converged: bool


def _starts(
    problem: PlanProblem, kinds: tuple[str, ...], lam: float, count: int
) -> list[tuple[str, NDArray]]:
    out: list[tuple[str, NDArray]] = []
    # with the vehicle's limits every start is built feasible: hover paths from straight legs
    # flown from rest (legs.py), the others projected onto the feasible set (feasibility.py)
    dyn = problem.dynamic
    if "hover" in kinds:
        value = lambda g: hover_value_map(problem, lam, g)[0]  # noqa: E731
        # with limits fewer hover points fit in the duration: the best `count` of those that do
        found = 0
        for pt in hover_candidates_m(problem, value, count=count if not dyn else 12 * count):
            q = hover_start_m(problem, pt) if dyn else hover_path_m(problem, pt)
            if q is not None and found < count:
                out.append((f"hover({pt[0]:.0f},{pt[1]:.0f})", q))
                found += 1
    straight = straight_start_m(problem) if dyn else straight_line_m(problem)
    if straight is None:  # the wind across the line: only a curve reaches the end in time
        q = reaching_path_m(problem)
        straight = project_m(problem, q, initial_m=q)[0]
    if "dp" in kinds:
        q = grid_dp_path_m(problem, lam=lam)[0]
        if dyn and straight is not None:
            q = project_m(problem, q, initial_m=straight)[0]
        out.append(("grid_dp", q))
    if "straight" in kinds and straight is not None:
        out.append(("straight", straight))
    moving = problem.initial_velocity_ne_mps != (0.0, 0.0)
    if dyn and moving:  # the legs start from rest: project onto the limits
        out = [(name, project_m(problem, q, initial_m=q)[0]) for name, q in out]
    return out


def feasible(problem: PlanProblem, q: NDArray, p: NDArray) -> bool:
    """Every exact constraint met to :data:`FEASIBILITY_TOL`."""
    return max(violations(problem, q, p).values()) <= FEASIBILITY_TOL


def pull_back_m(problem: PlanProblem, q: NDArray, q_ok: NDArray) -> NDArray:
    """With the vehicle's limits, a path that breaks them slightly (IPOPT stopped at its
    iteration limit) moved towards the feasible start ``q_ok`` just enough to meet them: the
    speed, force and end-point constraints are convex in the positions, so every mix
    ``(1 - s) q + s q_ok`` with s large enough is feasible (bisection on s)."""
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        qm = (1 - mid) * q + mid * q_ok
        if feasible(problem, qm, optimal_power_w(problem, qm)):
            hi = mid
        else:
            lo = mid
    return (1 - hi) * q + hi * q_ok


def _joint_from(
    problem: PlanProblem, c: _Candidate, method: str, max_iter: int = 300
) -> _Candidate:
    q, p, ok = joint_solve(problem, c.q, c.p, max_iter=max_iter)
    p = optimal_power_w(problem, q)
    if problem.dynamic and not feasible(problem, q, p):
        # IPOPT stopped at its iteration limit just outside the limits: the closest feasible
        # path (a convex projection, ~20 iterations, moves it by centimetres), else pull back
        qp, _ = project_m(problem, q, initial_m=q)
        if feasible(problem, qp, optimal_power_w(problem, qp)):
            q = qp
        elif feasible(problem, c.q, c.p):
            q = pull_back_m(problem, q, c.q)
        p = optimal_power_w(problem, q)
    f = objective_bps_hz(problem, q, p)
    if not feasible(problem, q, p) or f < c.history[-1]:
        return c
    return _Candidate(q, p, (*c.history, f), method, c.start, ok)


def plan(
    problem: PlanProblem,
    *,
    method: str = "joint",
    starts: tuple[str, ...] = DEFAULT_STARTS,
    n_hover_starts: int | None = None,
    progress: Progress | None = None,
    clock: Callable[[], float] | None = None,
) -> PlanResult:
    """Plan the trajectory and power that maximise the average secrecy rate.

    ``method`` is one of METHODS; ``starts`` a subset of START_KINDS: ``"hover"`` (fly to
    each of the ``n_hover_starts`` best hover points, hover, fly on; default 2, with the
    vehicle's limits the second only if the first did not converge), ``"straight"`` and
    ``"dp"`` (the grid-DP global path, slower); ``progress(message)`` is called as the work goes on; ``clock`` (s) only
    measures ``solve_s``.
    """
    if method not in METHODS:
        raise ValueError(f"method={method!r}: expected one of {', '.join(METHODS)}")
    if method != "joint" and not problem.single_eve:
        raise PlanError(
            f"method={method!r}: the paper's AO plans against one known eavesdropper; expected "
            "method='joint' with several eavesdroppers or a radius > 0 (objective='worst_case')"
        )
    bad = [k for k in starts if k not in START_KINDS]
    if bad or not starts:
        raise ValueError(f"starts={starts!r}: expected a non-empty subset of {START_KINDS}")
    # With the vehicle's limits one joint solve takes ~300 IPOPT iterations (0.45 s CPU at
    # N = 120): the second-best hover start is solved only when the best one did not converge
    # (it found 2.4812 against 2.4460 bps/Hz with vmax 10 m/s, T = 120 s, thrust 9.8; a converged
    # first start, as in the paper's scenario, has not been beaten: docs/planning.md).
    lazy_second = n_hover_starts is None and problem.dynamic
    if n_hover_starts is None:
        n_hover_starts = 2
    if n_hover_starts < 0:
        raise ValueError(f"n_hover_starts={n_hover_starts!r}: expected an integer >= 0")
    clock = clock or (lambda: math.nan)  # injected: the core reads no clock
    t0 = clock()
    say = progress or (lambda _msg: None)
    bound = hover_upper_bound(problem)
    runs = _starts(problem, tuple(starts), bound.lam, n_hover_starts)
    cands: list[_Candidate] = []
    for i, (name, q0) in enumerate(runs, 1):
        if (
            lazy_second
            and name.startswith("hover")
            and any(c.converged for c in cands if c.start.startswith("hover"))
        ):
            continue
        say(f"start {i}/{len(runs)}: {name}")
        if method == "joint":
            p0 = optimal_power_w(problem, q0)
            c = _Candidate(q0, p0, (objective_bps_hz(problem, q0, p0),), "start", name, False)
            # the straight line is a poor start for the joint solve (it rarely converges); it
            # gets a smaller iteration budget so that all starts fit the time target
            # with limits the straight start is a feasible baseline, solved only when no hover
            # path fits in the duration (a mission near its shortest duration)
            alone = not any(n.startswith("hover") for n, _ in runs)
            if name != "straight" or not problem.dynamic or alone:
                it = JOINT_ITER_DYNAMIC if problem.dynamic else JOINT_ITER
                it = STRAIGHT_JOINT_ITER if name == "straight" and not alone else it
                c = _joint_from(problem, c, "joint", it)
        else:

            def ao_progress(it: int, f: float, name: str = name) -> None:
                say(f"  {name}: AO iteration {it}: {f:.6f} bps/Hz")

            ao = alternating(problem, q0, progress=ao_progress)
            c = _Candidate(ao.position_m, ao.power_w, ao.history, "ao", name, ao.converged)
            if method == "ao+joint":
                c = _joint_from(problem, c, "ao+joint")
        if feasible(problem, c.q, c.p):
            cands.append(c)
            say(f"  {name}: {method} -> {avg_secrecy(problem, c.q, c.p):.6f} bps/Hz")
    if not cands:  # cannot happen with feasible starts; keep a defined, feasible answer anyway
        q0 = straight_line_m(problem)
        p0 = optimal_power_w(problem, q0)
        cands.append(
            _Candidate(q0, p0, (objective_bps_hz(problem, q0, p0),), "start", "straight", False)
        )
    if problem.objective == "worst_case" and problem.discs != _centres(problem):
        cands.extend(_nominal_candidate(problem, method, starts, n_hover_starts, say))
    best = max(cands, key=lambda c: c.history[-1])
    baselines = {
        "straight_equal_power": straight_equal_power(problem).avg_secrecy_bps_hz,
        "straight_optimal_power": straight_optimal_power(problem).avg_secrecy_bps_hz,
        # the plan's own points join the candidates of the bound's inner max over q
        "hover_upper_bound": max(
            bound.bound_bps_hz,
            bound.lam * problem.avg_power_w
            + float(np.max(hover_value_map(problem, bound.lam, best.q)[0])),
        ),
    }
    return PlanResult(
        time_s=problem.time_s,
        position_m=best.q,
        power_w=best.p,
        avg_secrecy_bps_hz=avg_secrecy(problem, best.q, best.p, discs=_centres(problem)),
        objective_history=best.history,
        method=best.method,
        start=best.start,
        baselines=baselines,
        status="converged" if best.converged else "not_converged",
        solve_s=clock() - t0,
        model=problem.model,
        accel_max_mps2=problem.accel_max_mps2,
        end_at_rest=problem.end_at_rest,
        objective=problem.objective,
        avg_worst_case_secrecy_bps_hz=avg_secrecy(problem, best.q, best.p, discs=problem.eves),
    )


def _centres(problem: PlanProblem) -> tuple:
    return tuple((c, 0.0) for c, _ in problem.eves)


def _nominal_candidate(
    problem: PlanProblem,
    method: str,
    starts: tuple[str, ...],
    n_hover_starts: int | None,
    say: Progress,
) -> list[_Candidate]:
    """The nominal plan (planned for the centre points) with the worst case's optimal power: a
    candidate of the worst-case plan, so that the robust plan is never worse in the worst case
    than the nominal one. For a fixed path the water-filling maximises the worst-case objective
    (``PlanProblem.channel``), and the clipped worst case of the nominal power is at most that of
    the same power with the slots it loses switched off, a feasible power."""
    say("the nominal plan (the eavesdroppers' centre points) as a candidate")
    nominal = plan(
        dataclasses.replace(problem, objective="nominal"),
        method=method,
        starts=starts,
        n_hover_starts=n_hover_starts,
    )
    q = nominal.position_m
    p = optimal_power_w(problem, q)
    if not feasible(problem, q, p):
        return []
    f = objective_bps_hz(problem, q, p)
    converged = nominal.status == "converged"
    return [_Candidate(q, p, (f,), "nominal", f"nominal/{nominal.start}", converged)]
