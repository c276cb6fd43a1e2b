"""The pre-flight wind step (``planner.wind = "learned"``): learn the steady wind in a hover at
the start, then plan the flown trajectory in it.

After the take-off the vehicle holds its position by itself (GUIDED with no setpoint: ArduCopter
and sim_vehicle alike). For ``HOVER_S`` of vehicle time the step samples its ATTITUDE (asked for
at ``ATTITUDE_INTERVAL_S`` during the hover only) and the estimate's ground velocity, skipping the
first ``SETTLE_S`` (the end of the climb); ``estimation.wind.HoverWind`` turns each sample into a
wind through the frame's drag law (``drag_law_for``) and averages them. A wind above
``MIN_WIND_MPS`` (and above 3 standard errors), or gusts above it, is planned in: the "accel" model within the wind
envelope (``planning.dynamics.wind_envelope``, the tilt limit read from ANGLE_MAX), the "thrust"
model with the wind in its force rows. The new plan replaces the reference before the mission
starts, is recorded as a plan from slot 0 (``Sink.on_plan``) and becomes the replanner's problem.
The plan keeps the hover's gusts in hand (``WindEstimate.gust_mps``, ``planning.dynamics.
GUST_MARGIN``); margins that leave the end out of reach are given up in turn (``MARGINS``). A wind
the plan cannot meet in time even so keeps the first plan, and says so. With wind replans on
(``planner.wind_replan_mps``), ATTITUDE keeps streaming after the hover for ``wind_watch.WindWatch``.

The truth, where the vehicle has it: its SIM_WIND_SPD / SIM_WIND_DIR parameters (ArduCopter SITL
and sim_vehicle; a real vehicle has none). ``WindLearner.facts`` is what summary.json reports.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ..drag import DragLaw
from ..estimation.wind import HoverWind, WindEstimate
from ..link import codec
from ..planning.dynamics import AIRSPEED_MARGIN, GUST_MARGIN
from .params import read_params
from .session import Session

Say = Callable[[str], None]

HOVER_S = 20.0
"""Vehicle time of the hover (s): 170 attitude samples after the settling at 10 Hz."""
SETTLE_S = 3.0
"""The first seconds of the hover, not sampled: the vehicle finishes its climb and its position
loop takes up the wind."""
ATTITUDE_INTERVAL_S = 0.1
MIN_WIND_MPS = 0.5
"""A learned wind below this (or within 3 standard errors of still air) keeps the first plan."""
DEFAULT_TILT_MAX_DEG = 30.0  # ArduCopter's ANGLE_MAX default 3000 cdeg, when not read
MARGINS = ((GUST_MARGIN, AIRSPEED_MARGIN), (0.0, AIRSPEED_MARGIN), (0.0, 1.0))
"""(gust allowance, air-speed margin) tried in turn (``planning.dynamics``): a wind whose
margins leave the end out of reach is planned with less of them, to the vehicle's top air speed."""
TRUTH_PARAMS = ("SIM_WIND_SPD", "SIM_WIND_DIR")
PROFILE_PARAMS = ("SIM_WIND_T", "SIM_WIND_T_ALT")  # ArduPilot SITL only


def drag_law_for(mission) -> DragLaw:
    """The frame's drag law: ArduCopter SITL's quad for the "arducopter" flavour (and a vehicle
    flown with it, ``--connect``), sim_vehicle's linear ``vehicle.drag_per_s`` otherwise."""
    from ..planning.dynamics import ARDUCOPTER_SITL_DRAG

    if mission.vehicle.flavour == "arducopter":
        return ARDUCOPTER_SITL_DRAG
    return DragLaw(linear_per_s=mission.vehicle.drag_per_s)


class WindLearner:
    """The step (``__call__(session, say)``) and what it learnt (``facts``). ``problem``: the
    first plan's ``PlanProblem``; ``apply(problem, result)``: fly a new plan (a ``PlanResult``)
    from the mission start on; ``plan``: the planner (``planning.plan``)."""

    def __init__(
        self,
        mission,
        problem,
        *,
        apply: Callable[[object, object], None],
        plan: Callable | None = None,
        hover_s: float = HOVER_S,
        settle_s: float = SETTLE_S,
    ):
        self.mission, self.problem, self.apply = mission, problem, apply
        self.plan, self.hover_s, self.settle_s = plan, hover_s, settle_s
        self.estimate: WindEstimate | None = None
        self.truth_ne_mps: tuple[float, float] | None = None
        self.outcome = "not run"
        self.wind_message_ne_mps: tuple[float, float] | None = None
        self._angle_max_cdeg = 100 * DEFAULT_TILT_MAX_DEG
        self.first_problem = problem  # the mission's own (still air): every wind's plan from it
        self.planned_wind_ne_mps: tuple[float, float] = (0.0, 0.0)  # what the plan flies for
        self.keep_attitude = False  # ATTITUDE kept streaming after the hover (a WindWatch)
        self.watch = None  # wind_watch.WindWatch, set by the wiring
        self.hover: HoverWind | None = None  # the hover's samples, once it ran

    # ------------------------------------------------------------------------- the step
    def __call__(self, session: Session, say: Say) -> None:
        hover = self.hover = HoverWind(drag_law_for(self.mission))
        self._angle_max_cdeg = session.log.vehicle_limits.get(
            "ANGLE_MAX", 100 * DEFAULT_TILT_MAX_DEG
        )
        steps, view = session.steps, session.view
        session.streams.ask(codec.MsgId.ATTITUDE, ATTITUDE_INTERVAL_S)
        t0, last, said = steps.t_s, None, []
        try:
            while steps.t_s - t0 < self.hover_s:
                steps.advance(ATTITUDE_INTERVAL_S)
                att = view.attitude
                if att is None or att is last or steps.t_s - t0 < self.settle_s:
                    continue
                last = att
                est = session.estimator.estimate(steps.t_s)
                if est is not None and est.status == "ok":
                    hover.add_attitude(att.roll_rad, att.pitch_rad, att.yaw_rad, est.v_ne_mps)
                if view.wind_ned_mps is not None:
                    said.append(np.asarray(view.wind_ned_mps[:2], float))
        finally:
            if not self.keep_attitude:  # else the in-flight estimate uses it (WindWatch)
                session.streams.unask(codec.MsgId.ATTITUDE)
        self.estimate = hover.estimate()
        self.wind_message_ne_mps = None if not said else tuple(np.mean(said, axis=0).tolist())
        self.truth_ne_mps = _truth(session)
        text = self._learnt_text()
        say(text)
        session.event(text)
        self.outcome = self._plan_in_wind(session, say)
        session.event(f"wind: {self.outcome}")
        session.log.events.append(f"{text}; {self.outcome}")

    def _learnt_text(self) -> str:
        e = self.estimate
        if e is None:
            return "wind: no hover attitude (ATTITUDE not streamed): planned in still air"
        text = (
            f"wind learnt: {e.speed_mps:.2f} m/s from {e.from_deg:.0f} deg "
            f"(+-{math.hypot(*e.sigma_ne_mps):.2f} m/s, {e.n_samples} samples)"
        )
        if self.truth_ne_mps is not None:
            truth = WindEstimate(self.truth_ne_mps, (0.0, 0.0), 0, "truth")
            err = math.dist(e.wind_ne_mps, self.truth_ne_mps)
            text += f"; true {truth.speed_mps:.2f} m/s from {truth.from_deg:.0f} deg, error {err:.2f} m/s"
        return text

    def _plan_in_wind(self, session: Session, say: Say) -> str:
        e = self.estimate
        if e is None:
            return "the first plan kept"
        calm = e.speed_mps < max(MIN_WIND_MPS, 3.0 * math.hypot(*e.sigma_ne_mps))
        if calm and GUST_MARGIN * e.gust_mps < MIN_WIND_MPS:
            return f"below {MIN_WIND_MPS:g} m/s (or its error), no gusts: the first plan kept"
        if calm:  # no steady wind to speak of, but gusts: planned in still air with them
            e = dataclasses.replace(e, wind_ne_mps=(0.0, 0.0))
        from ..planning import PlanError

        try:
            problem = self.problem_for(e)
            t = time.perf_counter()
            res = self._solve(session, problem)
        except PlanError as err:
            return f"no plan in that wind ({err}): the first plan kept"
        self.problem = problem
        self.planned_wind_ne_mps = e.wind_ne_mps
        self.apply(problem, res)
        out = (
            f"planned in it: vmax {problem.vmax_mps:.2f} m/s, accel_max "
            f"{problem.accel_max_mps2:.2f} m/s^2, average secrecy {res.avg_secrecy_bps_hz:.4f} "
            f"bps/Hz ({time.perf_counter() - t:.2f} s)"
        )
        say(f"wind: {out}")
        return out

    def _solve(self, session: Session, problem):
        """The planner's result (raises ``PlanError``). Lockstep: solved here, the vehicle waits
        (deterministic). Real time: solved in a forked process (casadi holds the GIL through a
        solve, which would starve the link for as long), while the vehicle hovers by itself and
        the link is served (its telemetry and the ground station's heartbeats never back up)."""
        if session.steps.lockstep:
            return self._planner()(problem, clock=time.perf_counter)
        from ..planning import PlanError

        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
            fut = pool.submit(_plan_or_error, self._planner(), problem)
            while not fut.done():
                session.steps.advance(ATTITUDE_INTERVAL_S)
            res, error = fut.result()
        if error is not None:
            raise PlanError(error)
        return res

    def problem_for(self, e: WindEstimate, reaches=None):
        """The mission's problem in the wind ``e``: its wind replaced and, for the "accel"
        model, its bounds lowered to the wind's envelope (from the still-air problem, so a
        wind that drops raises them again), with the first of ``MARGINS`` whose problem exists
        and, given ``reaches(problem)``, reaches the end in time: the gust allowance is given
        up first, then the air-speed margin. Raises ``PlanError`` (the last margins' own)."""
        from ..planning import PlanError
        from ..planning.dynamics import problem_in_wind

        error: PlanError | None = None
        for gust_margin, airspeed_margin in MARGINS:
            try:
                problem = problem_in_wind(
                    self.first_problem,
                    e.wind_ne_mps,
                    self._envelope(e, gust_margin, airspeed_margin),
                    gust_mps=e.gust_mps,
                    gust_margin=gust_margin,
                )
            except PlanError as err:
                error = err
                continue
            if reaches is None or reaches(problem):
                return problem
            error = PlanError(f"the end is out of reach at vmax {problem.vmax_mps:.2f} m/s")
        raise error

    def _envelope(self, e: WindEstimate, gust_margin: float, airspeed_margin: float):
        if self.first_problem.model != "accel":
            return None  # the "thrust" model's rows carry the drag against the wind
        from ..planning.dynamics import wind_envelope

        return wind_envelope(
            vmax_mps=self.first_problem.vmax_mps,
            accel_max_mps2=self.first_problem.accel_max_mps2,
            wind_ne_mps=e.wind_ne_mps,
            drag=drag_law_for(self.mission),
            tilt_max_rad=math.radians(self._angle_max_cdeg / 100.0),
            gust_mps=e.gust_mps,
            gust_margin=gust_margin,
            airspeed_margin=airspeed_margin,
        )

    def _planner(self):
        if self.plan is not None:
            return self.plan
        from ..planning import plan

        return plan

    def facts(self) -> dict:
        """summary.json's ``wind``: the estimate, the truth and their difference, the outcome."""
        e, truth = self.estimate, self.truth_ne_mps
        out: dict = {"planner_wind": "learned", "outcome": self.outcome}
        out["estimated"] = None if e is None else e.as_dict()
        if truth is None:
            out["true"], out["true_unavailable"] = None, "the vehicle has no SIM_WIND_SPD/DIR"
        else:
            out["true"] = WindEstimate(truth, (0.0, 0.0), 0, "SIM_WIND_SPD/DIR").as_dict()
        out["error_mps"] = (
            None if e is None or truth is None else round(math.dist(e.wind_ne_mps, truth), 4)
        )
        # what the vehicle's WIND message said over the hover: sim_vehicle's is the wind it flies
        # in (gusts included), ArduPilot's its own EKF's estimate
        w = self.wind_message_ne_mps
        out["wind_message_mean_ne_mps"] = None if w is None else [round(x, 4) for x in w]
        if self.watch is not None:
            out["in_flight"] = self.watch.facts()
        return out


def _plan_or_error(planner, problem):
    """In the planning process: (result, None), or (None, the PlanError's message): a
    ``TooShortError`` does not survive pickling (its constructor takes two arguments)."""
    from ..planning import PlanError

    try:
        return planner(problem, clock=time.perf_counter), None
    except PlanError as e:
        return None, str(e)


def _truth(session: Session) -> tuple[float, float] | None:
    """The simulator's steady wind (north, east) m/s at the mission's altitude from its
    parameters, or None. ArduPilot SITL scales SIM_WIND_SPD with height below SIM_WIND_T_ALT
    when SIM_WIND_T = 0 ("square law": ``sqrt(h / SIM_WIND_T_ALT)``,
    libraries/SITL/SIM_Aircraft.cpp ``update_wind``); sim_vehicle has no profile."""
    values = read_params(session, (*TRUTH_PARAMS, *PROFILE_PARAMS))
    if not all(n in values for n in TRUTH_PARAMS):
        return None
    from ..planning.problem import wind_ne_mps

    speed = values["SIM_WIND_SPD"] * profile_factor(
        session.cfg.altitude_m, values.get("SIM_WIND_T"), values.get("SIM_WIND_T_ALT")
    )
    return wind_ne_mps(speed, values["SIM_WIND_DIR"])  # DIR: where it comes FROM


def profile_factor(altitude_m: float, wind_type: float | None, ref_alt_m: float | None) -> float:
    """ArduPilot SITL's steady wind at ``altitude_m`` over SIM_WIND_SPD (``_truth``)."""
    if wind_type is None or ref_alt_m is None or round(wind_type) != 0 or ref_alt_m <= 0:
        return 1.0
    return math.sqrt(max(altitude_m, 0.0) / ref_alt_m) if altitude_m < ref_alt_m else 1.0
