"""The fly command's wiring: which estimator, controller and sink a mission names; the vehicle
child process, the link, the session; signals; which outcomes land the vehicle. The one place
that knows every part (``build_flight`` puts them together).

Registries are keyed by the mission's names (``estimation.method``, ``control.controller``) so a
new implementation is one entry here, nothing in the loop.
"""

from __future__ import annotations

import contextlib
import math
import signal
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from .flight import (
    Controller,
    Estimator,
    FlightAborted,
    FlightConfig,
    FlightLog,
    FlightStatus,
    Pacing,
    Session,
    fly_mission,
    land_now,
    restore_params,
)
from .flight.records import FlightRecords, RecordingPair
from .frames import LocalFrame
from .mission import Mission
from .vehicle_child import ChildVehicle, VehicleProcess, mission_frame, new_run_dir

Say = Callable[[str], None]

# The registries import their parts when they build them: the child vehicle starts (and boots
# meanwhile) before the numerical cores are imported (scipy, osqp: seconds on a loaded machine).


def _ekf(m: Mission, frame: LocalFrame) -> Estimator:
    from .adapters import EkfEstimator, ekf_config_for

    return EkfEstimator(frame, ekf_config_for(m))


def _raw_gps(m: Mission, frame: LocalFrame) -> Estimator:
    from .adapters import GpsPassthrough

    return GpsPassthrough()


def _mpc(m: Mission, reference, pacing: Pacing) -> Controller:
    from .adapters import MpcTracker, mpc_config_for

    config = mpc_config_for(m, deterministic=pacing is Pacing.LOCKSTEP)
    return MpcTracker(reference, config, offset_free=m.control.offset_free)


def _pid(m: Mission, reference, pacing: Pacing) -> Controller:
    from .adapters import ProportionalTracker

    return ProportionalTracker(reference, kp_per_s=m.control.kp_per_s)


# estimation.method -> (mission, frame) -> Estimator
ESTIMATORS: dict[str, Callable[[Mission, LocalFrame], Estimator]] = {"ekf": _ekf, "raw": _raw_gps}

# control.controller -> (mission, reference, pacing) -> Controller
CONTROLLERS: dict[str, Callable[[Mission, object, Pacing], Controller]] = {"mpc": _mpc, "pid": _pid}


def replanner_for(m: Mission, plan, controller: Controller, session: Session, pacing: Pacing):
    """The flight's replanner (``planner.replan = "on"``, or the wind replans of a learned wind:
    ``wind_replans``), or None. Lockstep waits for each result at its splice tick
    (deterministic); real time splices it when it is ready."""
    if not (m.planner.replan or wind_replans(m)):
        return None
    from .flight.replanning import Replanner
    from .planning import problem_from_mission

    def event(text: str) -> None:
        session.event(text)
        if len(session.log.events) < 200:
            session.log.events.append(f"t={session.t_s:.1f} s: {text}")

    return Replanner(
        problem_from_mission(m),
        plan.position_m,
        plan.power_w,
        controller=controller,
        dt_s=m.control.dt_s,
        interpolation=m.control.interpolation,
        period_s=m.planner.replan_period_s if m.planner.replan else math.inf,
        wait=pacing is Pacing.LOCKSTEP,
        event=event,
        on_plan=lambda j, q, w: session.sink.on_plan(session.t_s, j, q, w),
        clock=time.perf_counter,
        catch_up_accel_mps2=max(m.vehicle.accel_max_mps2, TILT_ACCEL_MPS2),
    )


def wind_replans(m: Mission) -> bool:
    """The learned wind is estimated in flight and the rest replanned when it moves."""
    return m.planner.wind == "learned" and math.isfinite(m.planner.wind_replan_mps)


def _rerun_sink(path: Path, name: str, *, viewer: bool, say: Say):
    from .telemetry.rerun_sink import RerunSink

    return RerunSink(path, recording_name=name, viewer=viewer, say=say)


# sink name -> (path, recording name, viewer=, say=) -> Sink with log_scene() and close()
SINKS: dict[str, Callable[..., object]] = {"rerun": _rerun_sink}


def envelope_for(m: Mission):
    """The mission's demands on the vehicle, each with the key that sets it."""
    from .flight import Envelope

    accel = ("vehicle.accel_max_mps2", m.vehicle.accel_max_mps2)
    planner_accel = m.planner.accel_max_mps2  # the feasible planner's limit
    # inf: the paper's unlimited plan (the vehicle key is what binds then)
    specific_force = False
    if math.isfinite(planner_accel):
        specific_force = m.planner.model == "thrust"
        if specific_force or planner_accel > accel[1]:
            accel = ("planner.accel_max_mps2", planner_accel)
    return Envelope(
        accel_mps2=accel,
        accel_is_specific_force=specific_force,
        climb_mps=("vehicle.climb_mps", m.vehicle.climb_mps),
        dt_s=("control.dt_s", m.control.dt_s),
        speed_mps=("vehicle.command_limit_mps", m.vehicle.command_limit_mps),
    )


def flight_config(m: Mission, pacing: Pacing, speedup: float, *, remote: bool) -> FlightConfig:
    """``remote``: a vehicle we did not start (``--connect``), maybe behind a proxy such as
    MAVProxy, which on a loaded machine delays messages by seconds: wait longer for each ACK."""
    from .flight import default_streams

    return FlightConfig(
        ack_timeout_s=1.5 if remote else 0.5,
        quiet_other_streams=remote,
        autopilot_params=m.autopilot_params.values,
        envelope=envelope_for(m),
        start_ne_m=(float(m.scene.start_m[0]), float(m.scene.start_m[1])),
        pacing=pacing,
        speedup=speedup,
        dt_s=m.control.dt_s,
        altitude_m=m.mission.altitude_m,
        climb_mps=m.vehicle.climb_mps,
        vmax_mps=m.vehicle.command_limit_mps,
        degraded_hold_s=m.estimation.degraded_hold_s,
        streams=default_streams(gps_interval_s=1.0 / m.sensors.gps_rate_hz),
    )


TILT_ACCEL_MPS2 = 9.80665 * math.tan(math.radians(45.0))
"""g tan(ANGLE_MAX) at ArduCopter's (and sim_vehicle's) default ANGLE_MAX = 45 deg: the most a
vehicle chasing its reference accelerates; a replan must beat the old plan flown with it."""


@contextlib.contextmanager
def interrupts_to(session: Session):
    """SIGINT/SIGTERM only set a flag the loop acts on at its next step, at a safe point (never
    half-way through a recording flush), and lands the vehicle. A second one while landing
    leaves the vehicle to its own failsafe."""
    previous = {
        sig: signal.signal(sig, lambda *_: session.request_interrupt())
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@dataclass
class Outcome:
    status: FlightStatus
    reason: str
    wall_s: float


def fly_session(
    session: Session,
    controller: Controller,
    reference_m,
    n_ticks: int,
    *,
    run_dir: Path,
    say: Say,
    clock: Callable[[], float] = time.monotonic,
    replanner=None,
    hooks=(),
) -> Outcome:
    """Fly; on an abort whose status says so (``FlightStatus.lands_vehicle``) land the vehicle;
    a bug of ours is written to run_dir/error.txt after landing."""
    cfg = session.cfg
    land_wall_s = 30.0 if cfg.pacing is Pacing.LOCKSTEP else 150.0 / cfg.speedup
    status, reason = FlightStatus.COMPLETED, ""
    wall0 = clock()
    with interrupts_to(session):
        try:
            session.pump(0.0)
            fly_mission(
                session,
                controller,
                reference_m,
                n_ticks,
                say=say,
                replanner=replanner,
                hooks=hooks,
            )
        except FlightAborted as e:
            status, reason = e.status, e.reason
            say(f"flight aborted: {reason}")
            if status is FlightStatus.VEHICLE_LOST and "no heartbeat" in reason:
                reason = f"{reason}; {session.after_link_loss()}"  # what its failsafe did
                say(reason)
            session.event(f"abort: {status.value}: {reason}")
            if status is FlightStatus.INTERRUPTED:
                say("landing the vehicle (interrupt again to leave it to its failsafe)")
        except Exception as e:  # a bug of ours: land the vehicle first, then report it
            status, reason = FlightStatus.INTERNAL_ERROR, f"{type(e).__name__}: {e}"
            (run_dir / "error.txt").write_text(traceback.format_exc())
            say(
                f"internal error ({reason}); landing the vehicle. Traceback: {run_dir / 'error.txt'}"
            )
            with contextlib.suppress(Exception):
                session.event(f"abort: {status.value}: {reason}")
        finally:
            if replanner is not None:  # a replan still running is dropped
                replanner.close()
        if status.lands_vehicle:
            try:
                land_now(session, wall_timeout_s=land_wall_s, say=say)
            except FlightAborted as e:  # interrupted again: the vehicle's failsafe lands it
                say(f"not landed: {e.reason}")
            except Exception:  # noqa: BLE001 - already failing; the vehicle's failsafe lands it
                if status is not FlightStatus.INTERNAL_ERROR:
                    raise
        if status is not FlightStatus.VEHICLE_LOST:
            with contextlib.suppress(Exception):
                restore_params(session, say=say)
        if status is FlightStatus.COMPLETED:
            try:  # a Ctrl-C after the loop's last step (landed, disarmed): reported, not lost
                session.check_interrupt()
            except FlightAborted as e:
                status, reason = e.status, f"{e.reason} after the flight had landed"
                say(f"flight aborted: {reason}")
                with contextlib.suppress(Exception):
                    session.event(f"abort: {status.value}: {reason}")
    return Outcome(status, reason, clock() - wall0)


@dataclass
class Flight:
    """One flight's parts (``build_flight``) and, once flown, its outcome."""

    mission: Mission
    plan: object  # commands.fly.Plan: time_s, position_m, power_w, avg_secrecy_bps_hz, method
    cfg: FlightConfig
    session: Session
    controller: Controller
    link: object  # link.mavlink_link.MavlinkLink
    recording: object  # the Sink with log_scene() and close() (SINKS)
    records: FlightRecords
    run_dir: Path
    n_ticks: int
    vehicle: VehicleProcess | None
    replanner: object | None = None
    wind: object | None = None  # flight.wind_step.WindLearner (planner.wind = "learned")
    hooks: list = field(default_factory=list)  # per-tick hooks (flight.wind_change.WindChange)
    outcome: Outcome = field(
        default_factory=lambda: Outcome(
            FlightStatus.INTERNAL_ERROR, "the flight loop did not return", 0.0
        )
    )
    latency_hold: str = "off"  # cpu_latency.hold: "held", "off" or "unavailable: ..."

    @property
    def vehicle_exit_code(self) -> int | None:
        return None if self.vehicle is None else self.vehicle.exit_code

    def reference_state(self, k: int):
        """[p_n, p_e, v_n, v_e] of the controller's reference at tick k (held at the end); a
        replan splices a new reference in (flight.replanning)."""
        import numpy as np

        ref = self.controller.reference
        i = min(k, ref.n_samples - 1)
        return np.concatenate([ref.p_m[i], ref.v_mps[i]])


def build_flight(
    stack: contextlib.ExitStack,
    m: Mission,
    plan,
    *,
    pacing: Pacing,
    speedup: float,
    connect: str | None,
    child: ChildVehicle | None,
    connect_socket=None,
    signing_key: bytes | None,
    timestamp_file: Path | None,
    log_dir: Path,
    viewer: bool,
    say: Say,
) -> Flight:
    """Every part of a flight: estimator, controller, link (closed by ``stack``), recording,
    session, replanner. ``connect_socket``: the socket ``connect`` names, already bound
    (``link.udp.bind_listening_address``, before planning), or None; the child's is
    ``child.sock``: the link adopts either. Raises ValueError (a core's own check of the mission) or
    ``link.mavlink_link.LinkError`` (an OSError) in one line."""
    from .control.reference import resample_plan
    from .link.mavlink_link import MavlinkLink

    frame = mission_frame(m)
    c = m.control
    reference = resample_plan(plan.time_s, plan.position_m, c.dt_s, interpolation=c.interpolation)
    cfg = flight_config(m, pacing, speedup, remote=connect is not None)
    if child is not None and child.truth_port is not None:
        cfg = replace(cfg, truth_port=child.truth_port)
    estimator = ESTIMATORS[m.estimation.method](m, frame)
    controller = CONTROLLERS[c.controller](m, reference, pacing)
    if child is None:
        run_dir, vehicle, address = new_run_dir(log_dir, m.name), None, connect
        sock = connect_socket
        if sock is not None:
            from .link.udp import drain_stale

            drain_stale(sock)  # the planning's queue: stale, not the flight's first telemetry
    else:
        run_dir, vehicle, sock = child.run_dir, child.vehicle, child.sock
        address = f"udpin:127.0.0.1:{sock.getsockname()[1]}"
    link = MavlinkLink(
        address, signing_key=signing_key, udp_socket=sock, timestamp_file=timestamp_file
    )
    stack.callback(link.close)  # before the child is reaped (unwound first)
    if child is not None:
        child.flying = True  # the run directory is the flight's from now on
    recording = SINKS["rerun"](
        run_dir / "recording.rrd", f"{m.name} {run_dir.name}", viewer=viewer, say=say
    )
    records = FlightRecords(plan.time_s, plan.position_m, plan.power_w)
    session = Session(
        link,
        cfg,
        frame,
        RecordingPair(recording, records),
        estimator,
        FlightLog(),
        clock=time.monotonic,
    )
    flight = Flight(
        mission=m,
        plan=plan,
        cfg=cfg,
        session=session,
        controller=controller,
        link=link,
        recording=recording,
        records=records,
        run_dir=run_dir,
        n_ticks=round(m.mission.duration_s / c.dt_s),
        vehicle=vehicle,
    )
    flight.replanner = replanner_for(m, plan, controller, session, pacing)
    flight.wind = wind_learner_for(m, flight)
    if m.wind.change_at_s > 0 and child is not None:  # the simulated truth's wind step
        from .flight.wind_change import WindChange

        w = m.wind
        flight.hooks.append(
            WindChange(
                session,
                at_s=w.change_at_s,
                speed_mps=w.change_speed_mps,
                from_deg=w.change_from_deg,
                dt_s=c.dt_s,
            )
        )
    return flight


def wind_learner_for(m: Mission, flight: Flight):
    """``planner.wind = "learned"``: the pre-flight wind step (``flight.wind_step``), whose new
    plan replaces the reference, the recorded plan and the replanner's problem; else None."""
    if m.planner.wind != "learned":
        return None
    from .control.reference import resample_plan
    from .flight.wind_step import WindLearner
    from .planning import problem_from_mission

    session, c = flight.session, m.control

    def apply(problem, res) -> None:
        ref = resample_plan(res.time_s, res.position_m, c.dt_s, interpolation=c.interpolation)
        flight.controller.set_reference(ref)
        session.sink.on_plan(session.t_s, 0, res.position_m, res.power_w)
        if flight.replanner is not None:
            flight.replanner.set_plan(problem, res.position_m, res.power_w)

    learner = WindLearner(m, problem_from_mission(m), apply=apply)
    if wind_replans(m) and flight.replanner is not None:
        from .flight.wind_watch import WindWatch

        learner.keep_attitude = True
        learner.watch = WindWatch(
            learner, session, threshold_mps=m.planner.wind_replan_mps, dt_s=c.dt_s
        )
        flight.replanner.wind_watch = learner.watch
    session.extra_steps.append(("wind", learner))
    return learner
