"""The wind in flight (``planner.wind = "learned"``, ``planner.wind_replan_mps`` finite): the
hover's estimator kept running on the flight's telemetry, and the rest of the mission replanned
when its estimate moves from the wind the plan was made for.

Every control tick ``sample`` pairs the vehicle's latest ATTITUDE (kept streaming after the
hover) with the estimate's ground velocity (``estimation.wind.FlightWind``: the same balance as
the hover's, with the ground acceleration). Once the window is full, ``due`` compares its mean
with the wind of the current plan: beyond ``threshold_mps`` (and at least ``min_interval_s``
after the last wind replan) it gives the mission's problem in the new wind (the learner's
``problem_for``: the "accel" model within the new wind's envelope, the "thrust" model with the
wind in its rows), which ``replanning.Replanner`` replans the rest of the mission in (the one
replanning path). Each wind replan is recorded (``facts``: when, the estimate, what the
vehicle's WIND message said then)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..estimation.wind import FlightWind, WindEstimate

__all__ = ["MIN_INTERVAL_S", "WINDOW_S", "WindWatch"]

WINDOW_S = 15.0
"""The in-flight estimate's window (s of vehicle time): 150 attitude samples at 10 Hz, several
of the plan's manoeuvres; a step of the steady wind is fully in it after as long."""
MIN_INTERVAL_S = 5.0
"""Least mission time between two wind replans (s): a gust that moves the window's mean back
and forth does not replan every tick."""


class WindWatch:
    """``sample(k, estimate)`` each tick, ``due(k)`` when the replanner could request a replan
    (a ``PlanProblem`` in the new wind, or None); ``learner`` is the flight's
    ``wind_step.WindLearner`` (its drag law, its plan's wind, ``problem_for``)."""

    def __init__(
        self,
        learner,
        session,
        *,
        threshold_mps: float,
        dt_s: float,
        window_s: float = WINDOW_S,
        min_interval_s: float = MIN_INTERVAL_S,
    ):
        from .wind_step import drag_law_for

        if not (threshold_mps > 0):
            raise ValueError(f"threshold_mps={threshold_mps!r}: expected a number > 0")
        self.learner, self.session = learner, session
        self.threshold_mps, self.dt_s = float(threshold_mps), float(dt_s)
        self.window_s, self.min_interval_s = float(window_s), float(min_interval_s)
        self.wind = FlightWind(drag_law_for(learner.mission), window_s=window_s)
        self.requests: list[dict] = []
        self._last_att = None
        self._last_k: int | None = None
        self._seeded = False  # the hover's samples in the long mean

    def sample(self, k: int, estimate) -> None:
        att = self.session.view.attitude
        if att is None or att is self._last_att or estimate is None or estimate.status != "ok":
            return
        self._last_att = att
        t = att.t_s if att.t_s is not None else self.session.steps.t_s
        self.wind.add(t, att.roll_rad, att.pitch_rad, att.yaw_rad, estimate.v_ne_mps)

    def estimate(self) -> WindEstimate | None:
        return self.wind.estimate()

    def due(self, k: int, estimate, from_slot: int):
        """A problem in the new wind for a replan from ``from_slot`` (the vehicle now at
        ``estimate``), or None."""
        if self.wind.span_s() < 0.9 * self.window_s:
            return None
        if self._last_k is not None and (k - self._last_k) * self.dt_s < self.min_interval_s:
            return None
        e = self.wind.estimate()
        if e is None:
            return None
        if not self._seeded and self.learner.hover is not None:
            self.wind.seed(self.learner.hover.samples())
            self._seeded = True
        planned = np.asarray(self.learner.planned_wind_ne_mps, float)
        moved = float(np.hypot(*(np.asarray(e.wind_ne_mps) - planned)))
        if moved <= self.threshold_mps:
            return None
        from ..planning import PlanError

        self._last_k = k
        said = self.session.view.wind_ned_mps
        entry = {
            "t_mission_s": round(k * self.dt_s, 2),
            "estimated": e.as_dict(),
            "planned_for_ne_mps": [round(float(x), 4) for x in planned],
            "moved_mps": round(moved, 4),
            "wind_message_ne_mps": None
            if said is None
            else [round(float(x), 4) for x in np.asarray(said)[:2]],
        }
        p_ne = np.asarray(estimate.p_ne_m, float)

        def reaches(problem) -> bool:  # the remainder's speed check, from here
            return problem.within_speed_reach(p_ne, problem.n_slots - from_slot)

        # a lull is not planned as calmer air: the gust allowance also covers how far the
        # window's mean is below the mean since the hover
        long = self.wind.long_mean_ne_mps()
        deficit = 0.0 if long is None else max(0.0, float(np.hypot(*long)) - e.speed_mps)
        e_plan = dataclasses.replace(e, gust_mps=e.gust_mps + deficit)
        entry["long_mean_ne_mps"] = None if long is None else [round(float(x), 4) for x in long]
        entry["gust_allowance_mps"] = round(e_plan.gust_mps, 4)
        try:
            problem = self.learner.problem_for(e_plan, reaches)
        except PlanError as err:
            entry["outcome"] = f"no problem in that wind ({err})"
            self.requests.append(entry)
            return None
        self.learner.planned_wind_ne_mps = e.wind_ne_mps
        entry["outcome"] = (
            f"replanning in it: vmax {problem.vmax_mps:.2f} m/s, accel_max "
            f"{problem.accel_max_mps2:.2f} m/s^2"
        )
        self.requests.append(entry)
        self.session.event(
            f"wind moved: {e.speed_mps:.2f} m/s from {e.from_deg:.0f} deg in flight, "
            f"{moved:.2f} m/s from the plan's: {entry['outcome']}"
        )
        return problem

    def facts(self) -> dict:
        """summary.json's ``wind.in_flight``."""
        e = self.wind.estimate()
        return {
            "threshold_mps": self.threshold_mps,
            "window_s": self.window_s,
            "wind_replans": len(self.requests),
            "replans": self.requests,
            "last_estimate": None if e is None else e.as_dict(),
        }
