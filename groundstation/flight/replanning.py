"""Replanning in flight (``planner.replan = "on"``): the loop calls ``Replanner.on_tick`` once per
control tick, after the tick's command; the numerical work is ``planning.replan.replan``.

- At most every ``period_s`` of mission time (the first at ``period_s``), from a usable estimate
  and only when the vehicle is off its plan (``DEVIATION_M`` from the reference, or a hold since
  the last request), a replan of slots ``j..N-1`` starts in a background thread; ``j`` is the first slot at or after the
  request plus ``latency_s``, so the result has ``latency_s`` of simulated time to arrive. The
  loop keeps flying the current reference meanwhile. The state the replan starts from is the
  controller's own prediction at the slot time (``ControlOutput.predicted_m``, the MPC's
  predicted positions over its horizon: position at ``t_j``, slot velocity over the slot before
  it); without one, the estimate moved on at its velocity.
- The result is spliced in at the slot's tick ``S`` (ticks count from the mission start): the
  reference from tick ``S`` on is the new remainder resampled as the mission's reference is.
  Lockstep (``wait=True``): the loop waits for the result at tick ``S - 1`` if it is not ready,
  so a flight stays deterministic whatever the machine's load. Real time (``wait=False``): it is
  spliced at the first tick after it is ready (from the next tick on).
- A wind replan (``wind_watch``, ``flight.wind_watch.WindWatch``): every tick the watch
  takes a sample; when nothing is pending and ``wind_watch.due(k)`` gives a new problem (the
  mission's problem in a wind estimate that moved from the one the plan was made for), the rest
  of the mission is replanned in it at once, whatever the period and the deviation, within the
  new problem's own bounds (no catch-up bound: the wind's envelope is the limit) and accepted
  whenever it is feasible (the old remainder was planned for another wind). The new problem is
  the replanner's from then on (periodic replans plan in it too).
- A replan that is kept (no gain, infeasible, unreachable) changes nothing; either way the sink
  gets an event ``"replan at t=... s: ..."``, and an applied one ``on_plan`` (the flown plan:
  slots ``from_slot..`` replaced), if the sink has that method.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import wait as futures_wait
from dataclasses import dataclass

import numpy as np

from ..control.reference import Reference, resample_plan
from ..planning.problem import PlanProblem
from ..planning.replan import MIN_SLOTS, ReplanResult, replan
from .types import ControlOutput, StateEstimate

__all__ = ["MIN_GAIN_BPS_HZ", "REPLAN_LATENCY_S", "AppliedReplan", "Replanner", "splice_reference"]

REPLAN_LATENCY_S = 1.0
"""Simulated time from a replan request to its splice (s): above the replan's solve time
(median 0.3 s, p99 0.7 s wall on this 2-core machine under load, docs/planning.md), so that in
real time the result is nearly always ready at its slot."""
DEVIATION_M = 10.0
"""A replan is asked for only when the vehicle is off its plan: its estimate more than this far
from the reference, or a hold (no usable estimate) since the last request. On the plan, the
vehicle's own margin above the plan's bound catches up a lag better than a replan within that
bound would (measured, docs/planning.md)."""
MIN_GAIN_BPS_HZ = 0.005
"""Predicted gain of the mission's average secrecy a new plan needs to be spliced in. Smaller
predicted gains flew worse than no replan (a splice costs a transient, and the prediction
assumes the new plan flown exactly): measured, docs/planning.md."""
WAIT_WALL_S = 25.0
"""Longest wall-time wait for a result in lockstep (below the child vehicle's lockstep timeout
when replanning, ``vehicle_child.LOCKSTEP_TIMEOUT_LONG_S``); a result later than that is dropped
(an event says so): the flight goes on, no longer reproducible. A replan takes ~0.5 s of CPU,
but up to 8 s of wall time was measured on this 2-core machine shared by 5 jobs."""
_LEAD_SLOTS = 2
"""Points prepended to a remainder before resampling it (along its initial velocity), so that
the interpolation at the splice sees the vehicle's motion, not a hover."""


@dataclass(frozen=True)
class AppliedReplan:
    """One replan spliced in: at tick ``tick`` (from the mission start), slots ``from_slot..``."""

    tick: int
    result: ReplanResult
    cause: str = "periodic"  # or "wind"


def splice_reference(
    reference: Reference,
    *,
    tick: int,
    slot_s: float,
    from_slot: int,
    position_m: np.ndarray,
    initial_velocity_ne_mps: np.ndarray,
    interpolation: str,
) -> Reference:
    """The reference with samples ``tick..`` replaced by the remainder ``position_m`` (slots
    ``from_slot..``, the first at ``from_slot * slot_s`` = tick ``tick``) resampled at the
    reference's period, and the velocity of sample ``tick - 1`` (the one carrying it into the
    splice) from the same resampling. Same length as ``reference``."""
    dt = float(reference.t_s[1] - reference.t_s[0])
    lead = _LEAD_SLOTS
    v0 = np.asarray(initial_velocity_ne_mps, float)
    q = np.asarray(position_m, float)
    pre = q[0] - slot_s * v0 * np.arange(lead, 0, -1)[:, None]
    t_rel = slot_s * np.arange(-lead, len(q))
    part = resample_plan(t_rel, np.vstack([pre, q]), dt, interpolation=interpolation)
    i0 = round(lead * slot_s / dt)  # the sample of the splice slot in `part`
    p_new, v_new = part.p_m[i0:], part.v_mps[i0:]
    k_total = reference.n_samples
    p = np.array(reference.p_m)
    v = np.array(reference.v_mps)
    n = min(len(p_new), k_total - tick)
    p[tick : tick + n] = p_new[:n]
    v[tick : tick + n] = v_new[:n]
    if n < k_total - tick:  # the remainder ends earlier: hold its end point
        p[tick + n :] = p_new[-1]
        v[tick + n :] = 0.0
    if tick >= 1:
        v[tick - 1] = part.v_mps[i0 - 1]
    return Reference(t_s=reference.t_s, p_m=p, v_mps=v)


class Replanner:
    """Periodic replanning for one flight (see the module docstring). ``controller`` has a
    ``reference`` and ``set_reference(reference)``; ``event(text)`` records an event at the
    current vehicle time; ``on_plan(from_slot, position_m, power_w)`` (optional) records the
    flown plan; ``clock`` (s) times the solves; ``catch_up_accel_mps2`` the vehicle's real bound
    the old plan is scored with (``planning.replan.replan``)."""

    def __init__(
        self,
        problem: PlanProblem,
        position_m: np.ndarray,
        power_w: np.ndarray,
        *,
        controller,
        dt_s: float,
        interpolation: str,
        period_s: float,
        wait: bool,
        event: Callable[[str], None],
        on_plan: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
        clock: Callable[[], float] | None = None,
        latency_s: float = REPLAN_LATENCY_S,
        deviation_m: float = DEVIATION_M,
        catch_up_accel_mps2: float | None = None,
        min_gain_bps_hz: float = MIN_GAIN_BPS_HZ,
        solve: Callable[..., ReplanResult] = replan,
        wind_watch=None,
    ):
        ratio = problem.slot_s / dt_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"slot_s={problem.slot_s!r}: expected a whole multiple of dt_s={dt_s!r}"
            )
        self.problem = problem
        self.position_m = np.array(position_m, float)
        self.power_w = np.array(power_w, float)
        self.controller = controller
        self.dt_s, self.interpolation = dt_s, interpolation
        self.period_s, self.latency_s, self.wait = period_s, latency_s, wait
        self.deviation_m = deviation_m
        self.catch_up_accel_mps2 = catch_up_accel_mps2
        self.min_gain_bps_hz = min_gain_bps_hz
        self._held = False  # a hold since the last request
        self.event, self.on_plan, self.clock, self.solve = event, on_plan, clock, solve
        self.ticks_per_slot = round(ratio)
        self.next_request_s = period_s
        self.applied: list[AppliedReplan] = []
        self.results: list[ReplanResult] = []
        self.causes: list[str] = []  # per result: "periodic" or "wind"
        self.wind_watch = wind_watch
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="replan")
        self._pending: tuple[int, Future, str] | None = None  # (splice tick, result, cause)

    # ------------------------------------------------------------------------------ per tick
    def on_tick(
        self,
        k: int,
        estimate: StateEstimate | None,
        control: ControlOutput | None,
    ) -> None:
        """After tick k's command: splice a result due at tick k + 1, then maybe request one."""
        if self._pending is not None:
            tick, fut, cause = self._pending
            if k + 1 >= tick and self.wait and not fut.done():
                futures_wait([fut], timeout=WAIT_WALL_S)
                if not fut.done():
                    self._pending = None
                    self.event(f"replan dropped: not ready within {WAIT_WALL_S:g} s wall")
            if self._pending is not None and k + 1 >= tick and fut.done():
                self._pending = None
                try:
                    res = fut.result()
                except Exception as e:  # noqa: BLE001 - a failed replan keeps the current plan
                    self.event(f"replan failed: {type(e).__name__}: {e}")
                else:
                    self._apply(max(tick, k + 1), res, cause)
        usable = estimate is not None and estimate.status == "ok"
        self._held = self._held or not usable
        t_mission = k * self.dt_s
        watch = self.wind_watch
        if watch is not None:
            watch.sample(k, estimate)
            if self._pending is None and usable:
                problem = watch.due(k, estimate, self._slot_for(k))
                if problem is not None:
                    self.problem = problem
                    self._request(k, estimate, control, cause="wind")
        if self._pending is None and usable and t_mission >= self.next_request_s - 1e-9:
            ref = self.controller.reference
            p_ref = ref.p_m[min(k, ref.n_samples - 1)]
            off = float(np.hypot(*(np.asarray(estimate.p_ne_m, float) - p_ref)))
            if (self._held or off > self.deviation_m) and self._request(k, estimate, control):
                self._held = False
                self.next_request_s = t_mission + self.period_s

    def set_plan(self, problem: PlanProblem, position_m: np.ndarray, power_w: np.ndarray) -> None:
        """Replan from now on in ``problem`` (e.g. the wind learnt before the mission,
        ``flight.wind_step``), the plan flown being ``position_m`` / ``power_w``; a replan in
        progress (of the old problem) is dropped."""
        self.problem = problem
        self.position_m = np.array(position_m, float)
        self.power_w = np.array(power_w, float)
        self._pending = None

    def close(self) -> None:
        """Stop: a running replan is left to finish in its thread, its result dropped."""
        self._pending = None
        self._pool.shutdown(wait=False, cancel_futures=True)

    # ------------------------------------------------------------------------------ internals
    def _request(
        self, k: int, est: StateEstimate, control: ControlOutput | None, cause: str = "periodic"
    ) -> bool:
        slot = self._slot_for(k)
        if slot > self.problem.n_slots - MIN_SLOTS:
            self.next_request_s = math.inf  # too close to the end: no more replans
            return False
        tick = slot * self.ticks_per_slot
        p, v = self._state_at(k, tick, est, control)
        args = (self.problem, self.position_m.copy(), self.power_w.copy(), slot, p, v)
        wind = cause == "wind"
        fut = self._pool.submit(
            self.solve,
            *args,
            clock=self.clock,
            catch_up_accel_mps2=None if wind else self.catch_up_accel_mps2,
            min_gain_bps_hz=-math.inf if wind else self.min_gain_bps_hz,
        )
        self._pending = (tick, fut, cause)
        return True

    def _slot_for(self, k: int) -> int:
        """The first slot a replan requested at tick k can start at (``latency_s`` later)."""
        return math.ceil((k * self.dt_s + self.latency_s) / self.problem.slot_s - 1e-9)

    def _state_at(
        self, k: int, tick: int, est: StateEstimate, control: ControlOutput | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted position at tick ``tick`` and the slot velocity of the slot before it."""
        pred = None if control is None else control.predicted_m
        i, j = tick - k, tick - k - self.ticks_per_slot
        if pred is not None and len(pred) > i and j >= 0 and np.all(np.isfinite(pred[: i + 1])):
            pred = np.asarray(pred, float)
            return pred[i].copy(), (pred[i] - pred[j]) / self.problem.slot_s
        lead = tick * self.dt_s - (k * self.dt_s)
        v = np.asarray(est.v_ne_mps, float)
        return np.asarray(est.p_ne_m, float) + lead * v, v.copy()

    def _apply(self, tick: int, res: ReplanResult, cause: str = "periodic") -> None:
        self.results.append(res)
        self.causes.append(cause)
        what = "wind replan" if cause == "wind" else "replan"
        when = f"{what} at t={res.from_slot * self.problem.slot_s:.1f} s"
        if not res.accepted:
            self.event(f"{when}: kept the current plan ({res.reason}; {res.solve_s:.2f} s)")
            return
        ctl = self.controller
        v0 = np.asarray(res.initial_velocity_ne_mps, float)
        ref = splice_reference(
            ctl.reference,
            tick=tick,
            slot_s=self.problem.slot_s,
            from_slot=res.from_slot,
            position_m=res.position_m,
            initial_velocity_ne_mps=v0,
            interpolation=self.interpolation,
        )
        ctl.set_reference(ref)
        self.position_m[res.from_slot :] = res.position_m
        self.power_w[res.from_slot :] = res.power_w
        self.applied.append(AppliedReplan(tick, res, cause))
        p0 = res.position_m[0]
        self.event(
            f"{when}: slots {res.from_slot}..{self.problem.n_slots - 1} from "
            f"({p0[0]:.1f}, {p0[1]:.1f}) m at {np.hypot(*v0):.1f} m/s, predicted "
            f"{res.old_bps_hz:.4f} -> {res.new_bps_hz:.4f} bps/Hz ({res.reason}; "
            f"{res.solve_s:.2f} s)"
        )
        if self.on_plan is not None:
            self.on_plan(res.from_slot, res.position_m.copy(), res.power_w.copy())
