"""The mission: the pre-flight steps, then one setpoint per control period along the reference
(``policy.TickPolicy``), settling on the end point, LAND and disarm.

The loop runs on the VEHICLE's clock (``StepClock``): lockstep grants time with SIM_STEP,
real time or speed-up waits for telemetry stamped that much later. So the same code flies a
lockstep simulation in seconds, a free-running one, or a real autopilot. Nothing here raises
mid-air except FlightAborted, with a status (``types.FlightStatus``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ..link import codec
from . import preflight
from .limits import touchdown_timeout_s
from .params import restore_saved
from .policy import TickDecision, TickPolicy, settled
from .session import Session
from .types import Controller, FlightAborted, FlightStatus, StateEstimate, TickRecord

Say = Callable[[str], None]


def fly_mission(
    session: Session,
    controller: Controller,
    reference_m: Callable[[int], np.ndarray],
    n_ticks: int,
    *,
    say: Say = print,
    replanner=None,
    hooks=(),
) -> None:
    """Fly the whole sequence; raises FlightAborted with a status on anything but success.
    ``replanner`` (``replanning.Replanner``) and each of ``hooks`` (``on_tick(k, estimate,
    control)``, e.g. ``wind_change.WindChange``): called once per mission tick after the command."""
    try:
        _fly_mission(
            session, controller, reference_m, n_ticks, say=say, replanner=replanner, hooks=hooks
        )
    finally:  # what the last step's wait received, recorded
        session.outlet.drain()


def _fly_mission(session, controller, reference_m, n_ticks, *, say, replanner, hooks) -> None:
    cfg, log, steps, estimator = session.cfg, session.log, session.steps, session.estimator
    preflight.run(session, say)
    say(f"flying the mission: {n_ticks * cfg.dt_s:.0f} s")
    log.t0_s = steps.t_s
    session.event("mission start")
    policy = TickPolicy(cfg, flight_mode=session.autopilot.flight_mode)
    k = 0
    while k < n_ticks or not _arrived(session, reference_m(k), k - n_ticks):
        if k == n_ticks:
            session.event("mission end: settling on the end point")
        t = steps.t_s
        est = estimator.estimate(t)
        ref = reference_m(k)
        # Latency compensation: this command takes effect delay_s later (TIMESYNC), so the
        # controller plans from the state predicted to then, on the reference of then.
        delay_s = session.commands.command_delay_s
        k_ctl, est_ctl = k, est
        if delay_s > 0:
            k_ctl, est_ctl = k + round(delay_s / cfg.dt_s), estimator.estimate(t + delay_s)
            if est_ctl is not None and est is not None:  # staleness: judged now, not then
                est_ctl = dataclasses.replace(est_ctl, status=est.status)
        d = policy.decide(
            t_s=t,
            mode=session.view.mode,
            estimate=est_ctl,
            command=lambda e, k=k_ctl: controller.command(k, e),
        )
        if d.abort is not None:
            status, reason = d.abort
            if status is FlightStatus.MODE_CHANGED:  # the vehicle's failsafe, if it says so
                note = session.autopilot.failsafe_note(session)
                reason = f"{reason}; {note}" if note else reason
            raise FlightAborted(status, reason)
        if d.hold_started:
            session.event("hold: no usable estimate (zero velocity)")
            if est is not None and len(log.events) < 200:
                log.events.append(f"t={t:.1f} s: estimator degraded, holding")
        session.send_setpoint(t, d.v_cmd_ned_mps)  # in copies over a lossy link
        # the link's counters before the step
        tick = _tick_record(session, k, n_ticks, t, ref, est, d)
        # Pipelined: the vehicle steps while this tick is recorded and the replanner's hook
        # runs; nothing in between reads the link, so the same messages are handled in the
        # same order as with advance() at the end (docs/performance.md).
        try:
            steps.start(cfg.dt_s)  # raises only when interrupted (before the SIM_STEP)
        finally:  # ... and this tick is still told and recorded, as before
            estimator.on_command(t + delay_s, d.v_cmd_ned_mps)
            controller.sent(d.v_cmd_ned_mps)
            session.outlet.on_tick(tick)
        if replanner is not None and k < n_ticks:
            replanner.on_tick(k, est, d.control)
        for hook in hooks if k < n_ticks else ():
            hook.on_tick(k, est, d.control)
        steps.finish()
        # The tick follows the vehicle's clock: a loop that fell behind a free-running vehicle
        # skips ticks instead of flying an ever later reference (in lockstep: exactly k + 1).
        k = max(k + 1, round((steps.t_s - log.t0_s) / cfg.dt_s))
    say("mission flown: landing")
    session.event("landing")
    land_and_disarm(session)


def land_and_disarm(session: Session, *, wall_deadline: float | None = None) -> None:
    """LAND, wait for touch-down, disarm (or let the vehicle's auto-disarm do it), on the vehicle
    clock; ``wall_deadline`` (of the session's clock) bounds it in wall time too."""
    try:
        _land_and_disarm(session, wall_deadline=wall_deadline)
    finally:  # the last step's records
        session.outlet.drain()


def _land_and_disarm(session: Session, *, wall_deadline: float | None) -> None:
    cfg, log, steps, view = session.cfg, session.log, session.steps, session.view
    commands, link = session.commands, session.link

    def until(cond, sim_timeout_s: float, what: str) -> None:
        t_end = steps.t_s + sim_timeout_s
        while not cond():
            if steps.t_s > t_end or (wall_deadline is not None and session.clock() > wall_deadline):
                raise FlightAborted(FlightStatus.TIMEOUT, f"timed out waiting for {what}")
            steps.advance(0.5)

    session.autopilot.land(session)
    session.estimator.on_autopilot(steps.t_s)
    until(
        lambda: view.landed is not None and view.landed.on_ground,
        touchdown_timeout_s(cfg.altitude_m, log.vehicle_limits, session.autopilot.limits),
        "touch-down",
    )
    log.landed = True
    if view.heartbeat.armed:
        try:
            commands.command("disarm", lambda: link.arm(False), codec.Cmd.COMPONENT_ARM_DISARM)
        except FlightAborted as e:  # e.g. DENIED while the vehicle settles: it auto-disarms
            log.events.append(f"disarm: {e.reason}; waiting for the auto-disarm")
    until(lambda: not view.heartbeat.armed, 15, "disarmed")
    log.disarmed = True


def land_now(session: Session, *, wall_timeout_s: float, say: Say = print) -> bool:
    """Best effort after an abort: land and disarm within ``wall_timeout_s``. True if done."""
    try:
        land_and_disarm(session, wall_deadline=session.clock() + wall_timeout_s)
        return True
    except FlightAborted as e:
        say(f"could not land the vehicle: {e.reason}")
        return False


def restore_params(session: Session, *, say: Say = print) -> None:
    """Put back what ``[autopilot_params]`` changed (best effort: a failure is reported)."""
    if not session.log.params_before:
        return
    try:
        restore_saved(session, session.log.params_before)
        session.log.params_before = {}
    except FlightAborted as e:
        say(f"could not restore the vehicle's parameters: {e.reason}")


def _arrived(session: Session, end_ref, k_after: int) -> bool:
    cfg = session.cfg
    estimate = session.estimator.estimate(session.t_s)
    done, timed_out = settled(ticks_after=k_after, cfg=cfg, estimate=estimate, end_ref=end_ref)
    if timed_out:
        session.log.events.append(
            f"settle: not within {cfg.settle_tol_m} m of the end after {cfg.settle_timeout_s} s"
        )
    return done


def _tick_record(
    session: Session,
    k: int,
    n_ticks: int,
    t: float,
    ref,
    est: StateEstimate | None,
    d: TickDecision,
) -> TickRecord:
    log, v, stats = session.log, session.view, session.link.stats
    truth, truth_v = v.take_truth()
    return TickRecord(
        k=k,
        t_s=t,
        t_mission_s=t - (log.t0_s or t),
        in_mission=k < n_ticks,
        ref=np.asarray(ref, float),
        estimate=est,
        control=d.control,
        v_cmd_ned_mps=d.v_cmd_ned_mps,
        altitude_m=session.cfg.altitude_m,
        truth_ned_m=None if truth is None else truth.copy(),
        truth_v_ned_mps=truth_v,
        wind_ned_mps=v.wind_ned_mps,
        link_received=stats.received_total,
        link_sent=stats.sent_total,
        link_lost=stats.lost,
        wall_s=session.clock(),
        held=d.held,
    )
