"""The mission loop: link -> estimator -> controller -> link, with everything to the recording sink.

The loop runs on the VEHICLE's clock: each control period it waits for the vehicle's time to advance
by ``dt_s`` (lockstep: it grants that time with SIM_STEP and waits for the ACK; real time or
speed-up: it waits for telemetry stamped that much later). So the same code flies a lockstep
simulation in seconds, a free-running one, or a real autopilot.

Sequence: heartbeat -> home and 3D fix -> GUIDED -> arm -> take off to the mission altitude -> stream
velocity setpoints along the reference for the mission's duration -> LAND -> disarm. A lost vehicle
(no heartbeat / no step ACK), a rejected command or a pilot taking the vehicle out of GUIDED aborts
with a defined status; Ctrl-C lands the vehicle before leaving. Nothing here raises mid-air.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

import numpy as np

from .frames import LocalFrame
from .link import codec


class Pacing(Enum):
    LOCKSTEP = "lockstep"
    REALTIME = "realtime"
    SPEEDUP = "speedup"


class FlightStatus(Enum):
    COMPLETED = "completed"
    VEHICLE_LOST = "vehicle_lost"
    COMMAND_REJECTED = "command_rejected"
    MODE_CHANGED = "mode_changed"
    TIMEOUT = "timeout"
    INTERRUPTED = "interrupted"
    ESTIMATOR_DEGRADED = "estimator_degraded"
    INTERNAL_ERROR = "internal_error"


class FlightAborted(RuntimeError):
    def __init__(self, status: FlightStatus, reason: str):
        super().__init__(reason)
        self.status = status
        self.reason = reason


# ------------------------------------------------------------------------------------------ seams
@dataclass(frozen=True, kw_only=True)
class StateEstimate:
    """What the controller sees (mission NED frame, horizontal)."""

    t_s: float
    p_ned_m: np.ndarray  # (2,)
    v_ned_mps: np.ndarray  # (2,)
    drift_ned_mps: np.ndarray  # (2,) wind-induced drift the vehicle's velocity loop leaves
    down_m: float
    covariance: np.ndarray | None = None  # of [p_n, p_e, v_n, v_e, d_n, d_e] where estimated
    status: str = "ok"  # "ok" or "degraded" (fixes stopped: the loop holds, then lands)
    nis: float = float("nan")  # normalised innovation squared of the last fused fix


class Estimator(Protocol):
    def on_record(self, rec: codec.Telemetry, p_ned_m: np.ndarray | None) -> None: ...
    def on_command(self, t_s: float, v_ned_mps: np.ndarray) -> None: ...
    def on_autopilot(self, t_s: float) -> None: ...  # the autopilot flies itself from t_s (LAND)
    def estimate(self, t_s: float) -> StateEstimate | None: ...


@dataclass(frozen=True, kw_only=True)
class ControlOutput:
    v_ned_mps: np.ndarray  # (2,) horizontal velocity command
    predicted_m: np.ndarray | None = None  # (n, 2) predicted positions, if the controller has them
    status: str = "ok"
    solve_s: float = 0.0


class Controller(Protocol):
    def command(self, k: int, estimate: StateEstimate) -> ControlOutput: ...
    def sent(self, v_ned_mps: np.ndarray) -> None: ...  # what was actually sent (clipped, held)


@dataclass(frozen=True, kw_only=True)
class TickRecord:
    """Everything the loop knew and decided at one control tick (mission NED frame, SI)."""

    k: int
    t_s: float  # vehicle clock
    t_mission_s: float  # since the start of the mission (end of take-off)
    in_mission: bool  # False while settling on the end point after the mission's duration
    ref: np.ndarray  # (4,) reference [p_n, p_e, v_n, v_e]
    estimate: StateEstimate | None
    control: ControlOutput | None
    v_cmd_ned_mps: np.ndarray  # (3,) the setpoint sent
    altitude_m: float
    truth_ned_m: np.ndarray | None  # latest SIM_STATE (metrics only)
    truth_v_ned_mps: np.ndarray | None
    wind_ned_mps: np.ndarray | None  # latest true wind (WIND), metrics only
    link_received: int  # messages received from the vehicle so far
    link_sent: int  # messages sent so far
    link_lost: int  # gaps in the vehicle's sequence numbers so far
    wall_s: float  # time.monotonic() at the tick (for the loop's own timing)


class Sink(Protocol):
    """Where the flight goes (the Rerun recording): it decides entity paths and batching."""

    def on_record(self, t_s: float, rec: codec.Telemetry, p_ned_m: np.ndarray | None) -> None: ...
    def on_tick(self, tick: TickRecord) -> None: ...
    def on_event(self, t_s: float, text: str) -> None: ...


class Link(Protocol):  # what flight needs of link.mavlink_link.MavlinkLink
    latest_t_s: float | None
    last_heartbeat_wall_s: float | None

    def poll(self, timeout_s: float = 0.0) -> list: ...
    def send_heartbeat(self) -> None: ...
    def set_mode(self, name: str) -> None: ...
    def arm(self, arm: bool = True, *, force: bool = False) -> None: ...
    def takeoff(self, altitude_m: float) -> None: ...
    def land(self) -> None: ...
    def sim_step(self, dt_s: float) -> None: ...
    def send_velocity(self, t_s: float, v_ned_mps) -> None: ...
    def command_long(self, command: int, *params: float) -> None: ...


# ------------------------------------------------------------------------------------------ config
@dataclass(frozen=True, kw_only=True)
class FlightConfig:
    pacing: Pacing
    speedup: float = 1.0
    dt_s: float = 0.1
    altitude_m: float = 100.0
    climb_mps: float = 5.0
    vmax_mps: float = 30.0
    altitude_gain_per_s: float = 0.8
    heartbeat_timeout_s: float = (
        3.0  # wall seconds without a vehicle heartbeat (MAVLink convention)
    )
    step_timeout_s: float = 2.0  # lockstep: wall seconds to wait for a SIM_STEP ACK
    ack_timeout_s: float = 0.5  # per try, MAVSDK's convention; 3 tries
    connect_timeout_s: float = 20.0
    degraded_hold_s: float = 5.0  # hold this long without a usable estimate, then land
    settle_tol_m: float = 2.0  # after the mission: hold the end until this close (estimate) ...
    settle_timeout_s: float = 30.0  # ... or this long


@dataclass
class VehicleView:
    """The latest of each kind of telemetry, in SI (mission frame where converted)."""

    heartbeat: codec.Heartbeat | None = None
    home: codec.Home | None = None
    gps: codec.GpsFix | None = None
    global_pos: codec.GlobalPosition | None = None
    landed: codec.LandedState | None = None
    truth_ned_m: np.ndarray | None = None
    truth_v_ned_mps: np.ndarray | None = None
    wind_ned_mps: np.ndarray | None = None
    status_texts: list[str] = field(default_factory=list)


@dataclass
class FlightLog:
    """What the flight itself must remember; every figure comes from the recording instead."""

    t0_s: float | None = None  # vehicle time at mission start (end of take-off)
    landed: bool = False
    disarmed: bool = False
    events: list[str] = field(default_factory=list)


# ------------------------------------------------------------------------------------------ session
class Session:
    """The link, paced on the vehicle's clock, with the latest telemetry and keep-alive heartbeats."""

    def __init__(
        self,
        link: Link,
        cfg: FlightConfig,
        frame: LocalFrame,
        sink: Sink,
        estimator: Estimator,
        log: FlightLog,
    ):
        self.link, self.cfg, self.frame = link, cfg, frame
        self.sink, self.estimator, self.log = sink, estimator, log
        self.view = VehicleView()
        self.t_s = 0.0  # the vehicle's clock as far as we know it
        self.t_first_s: float | None = None  # the vehicle's clock when we first heard it
        self._acks: dict[int, codec.CommandAck] = {}
        self._hb_sim_s = -math.inf
        self._hb_wall_s = -math.inf
        self._interrupts = 0
        self._interrupts_seen = 0

    # ---------------------------------------------------------------- receive
    def pump(self, timeout_s: float = 0.0) -> None:
        for rec in self.link.poll(timeout_s):
            self._handle(rec)
        if self.link.latest_t_s is not None:
            if self.t_first_s is None:
                self.t_first_s = self.link.latest_t_s
            if self.cfg.pacing is not Pacing.LOCKSTEP:
                self.t_s = max(self.t_s, self.link.latest_t_s)
        self._keepalive()

    @property
    def sim_elapsed_s(self) -> float:
        """Vehicle time flown through since we first heard it (it may have booted long before)."""
        return 0.0 if self.t_first_s is None else self.t_s - self.t_first_s

    def _handle(self, rec) -> None:
        v = self.view
        t = self.link.latest_t_s if self.link.latest_t_s is not None else self.t_s
        if isinstance(rec, codec.CommandAck):
            self._acks[rec.command] = rec
            return
        p_ned = None
        if isinstance(rec, codec.Heartbeat):
            if v.heartbeat is None or (rec.armed, rec.custom_mode) != (
                v.heartbeat.armed,
                v.heartbeat.custom_mode,
            ):
                self.sink.on_event(
                    t, f"mode {rec.mode_name}, {'armed' if rec.armed else 'disarmed'}"
                )
            v.heartbeat = rec
        elif isinstance(rec, codec.GlobalPosition):
            v.global_pos = rec
            p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
        elif isinstance(rec, codec.GpsFix):
            v.gps = rec
            p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
        elif isinstance(rec, codec.TrueState):
            v.truth_ned_m = p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
            v.truth_v_ned_mps = rec.v_ned_mps
        elif isinstance(rec, codec.TrueWind):
            v.wind_ned_mps = rec.wind_ned_mps
        elif isinstance(rec, codec.Home):
            v.home = rec
            p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
        elif isinstance(rec, codec.LandedState):
            v.landed = rec
        elif isinstance(rec, codec.StatusText):
            v.status_texts.append(rec.text)
        self.estimator.on_record(rec, p_ned)
        self.sink.on_record(t, rec, p_ned)

    def _keepalive(self) -> None:
        now = time.monotonic()
        if self.t_s - self._hb_sim_s >= 1.0 or now - self._hb_wall_s >= 1.0:
            self.link.send_heartbeat()
            self._hb_sim_s, self._hb_wall_s = self.t_s, now
        if self.cfg.pacing is not Pacing.LOCKSTEP and self.link.last_heartbeat_wall_s is not None:
            if now - self.link.last_heartbeat_wall_s > self.cfg.heartbeat_timeout_s:
                raise FlightAborted(
                    FlightStatus.VEHICLE_LOST,
                    f"no heartbeat from the vehicle for {self.cfg.heartbeat_timeout_s} s",
                )

    # ---------------------------------------------------------------- time
    def request_interrupt(self) -> None:
        """From a signal handler: stop at the next step (see ``check_interrupt``)."""
        self._interrupts += 1

    def check_interrupt(self) -> None:
        if self._interrupts > self._interrupts_seen:
            self._interrupts_seen = self._interrupts
            raise FlightAborted(FlightStatus.INTERRUPTED, "interrupted by the user")

    def advance(self, dt_s: float) -> None:
        """Let the vehicle's clock run ``dt_s`` further, handling all telemetry meanwhile."""
        self.check_interrupt()
        target = self.t_s + dt_s
        if self.cfg.pacing is Pacing.LOCKSTEP:
            self._acks.pop(codec.SIM_STEP_COMMAND, None)
            self.link.sim_step(dt_s)
            deadline = time.monotonic() + self.cfg.step_timeout_s
            while codec.SIM_STEP_COMMAND not in self._acks:
                if time.monotonic() > deadline:
                    raise FlightAborted(
                        FlightStatus.VEHICLE_LOST,
                        f"the vehicle did not acknowledge SIM_STEP within {self.cfg.step_timeout_s} s",
                    )
                self.pump(0.05)
            ack = self._acks.pop(codec.SIM_STEP_COMMAND)
            if ack.result != 0:
                raise FlightAborted(
                    FlightStatus.COMMAND_REJECTED,
                    f"SIM_STEP rejected: {ack.result_name}"
                    " (is the vehicle running with --clock lockstep?)",
                )
            self.t_s = target
            self.pump(0.0)
        else:
            # Wait for telemetry stamped at or after the target; never longer than the period
            # (scaled) plus slack, so a quiet link cannot stall the loop.
            deadline = time.monotonic() + 2.0 * dt_s / self.cfg.speedup + 0.05
            while (
                self.link.latest_t_s is None or self.link.latest_t_s < target - 1e-6
            ) and time.monotonic() < deadline:
                self.pump(0.005)
            self.t_s = max(
                self.t_s,
                target if self.link.latest_t_s is None else max(target, self.link.latest_t_s),
            )

    def wait_until(
        self, cond: Callable[[], bool], *, sim_timeout_s: float, what: str, step_s: float = 0.1
    ) -> None:
        t_end = self.t_s + sim_timeout_s
        while not cond():
            if self.t_s > t_end:
                raise FlightAborted(
                    FlightStatus.TIMEOUT,
                    f"timed out after {sim_timeout_s:.0f} s waiting for {what}",
                )
            self.advance(step_s)

    def command(self, what: str, send: Callable[[], None], command_id: int) -> None:
        """Send a command and wait for its ACK (3 tries); anything but ACCEPTED aborts."""
        for _ in range(3):
            self._acks.pop(command_id, None)
            send()
            deadline = time.monotonic() + self.cfg.ack_timeout_s
            while time.monotonic() < deadline:
                self.pump(0.01)
                ack = self._acks.pop(command_id, None)
                if ack is not None:
                    if ack.result == 0:
                        self.log.events.append(f"{what}: accepted")
                        return
                    if ack.result == 5:  # IN_PROGRESS: wait for the final ACK
                        deadline = time.monotonic() + self.cfg.ack_timeout_s * 4
                        continue
                    hint = f" ({self.view.status_texts[-1]})" if self.view.status_texts else ""
                    raise FlightAborted(
                        FlightStatus.COMMAND_REJECTED, f"{what}: {ack.result_name}{hint}"
                    )
        raise FlightAborted(FlightStatus.VEHICLE_LOST, f"{what}: no COMMAND_ACK after 3 tries")


# ------------------------------------------------------------------------------------------ mission
def _rel_alt_m(view: VehicleView) -> float | None:
    return None if view.global_pos is None else view.global_pos.rel_alt_m


def _mode(view: VehicleView) -> str | None:
    return None if view.heartbeat is None else view.heartbeat.mode_name


def fly_mission(
    session: Session,
    controller: Controller,
    reference_m: Callable[[int], np.ndarray],
    n_ticks: int,
    *,
    say: Callable[[str], None] = print,
) -> None:
    """Fly the whole sequence; raises FlightAborted with a status on anything but success."""
    s, cfg, log = session, session.cfg, session.log
    deadline = time.monotonic() + cfg.connect_timeout_s
    while s.view.heartbeat is None:
        if time.monotonic() > deadline:
            raise FlightAborted(
                FlightStatus.VEHICLE_LOST,
                f"no vehicle heartbeat within {cfg.connect_timeout_s:.0f} s",
            )
        s.check_interrupt()
        s.pump(0.2)
    say(f"vehicle: {_mode(s.view)}, {'armed' if s.view.heartbeat.armed else 'disarmed'}")
    s.link.command_long(410)  # MAV_CMD_GET_HOME_POSITION, in case it is not streamed
    s.wait_until(
        lambda: (
            s.view.home is not None
            and s.view.gps is not None
            and s.view.gps.fix_type >= 3
            and s.view.global_pos is not None
        ),
        sim_timeout_s=30,
        what="home and a 3D GPS fix",
    )
    s.command("mode GUIDED", lambda: s.link.set_mode("GUIDED"), 176)
    s.wait_until(
        lambda: _mode(s.view) == "GUIDED", sim_timeout_s=3.5, what="GUIDED in the heartbeat"
    )
    s.command("arm", lambda: s.link.arm(True), 400)
    s.wait_until(lambda: s.view.heartbeat.armed, sim_timeout_s=3.5, what="armed in the heartbeat")
    s.command(f"take off to {cfg.altitude_m:.0f} m", lambda: s.link.takeoff(cfg.altitude_m), 22)
    say(f"taking off to {cfg.altitude_m:.0f} m")
    s.wait_until(
        lambda: (_rel_alt_m(s.view) or 0.0) >= cfg.altitude_m - 1.5,
        sim_timeout_s=cfg.altitude_m / cfg.climb_mps * 4 + 20,
        what="take-off altitude",
    )
    say(f"flying the mission: {n_ticks * cfg.dt_s:.0f} s")
    log.t0_s = s.t_s
    k = 0
    degraded_since: float | None = None
    while k < n_ticks or not _arrived(s, reference_m(k), cfg, k - n_ticks):
        if _mode(s.view) != "GUIDED":
            raise FlightAborted(
                FlightStatus.MODE_CHANGED, f"the vehicle left GUIDED (now {_mode(s.view)})"
            )
        t = s.t_s
        est = s.estimator.estimate(t)
        ref = reference_m(k)
        if est is None or est.status == "degraded":
            # No trustworthy estimate: stop and hold (zero velocity); land if it lasts.
            degraded_since = t if degraded_since is None else degraded_since
            if t - degraded_since > cfg.degraded_hold_s:
                raise FlightAborted(
                    FlightStatus.ESTIMATOR_DEGRADED,
                    f"no usable position estimate for {cfg.degraded_hold_s:.0f} s",
                )
            if est is not None and len(log.events) < 200 and t == degraded_since:
                log.events.append(f"t={t:.1f} s: estimator degraded, holding")
            v_xy, out = np.zeros(2), None
        else:
            degraded_since = None
            out = controller.command(k, est)
            v_xy = np.asarray(out.v_ned_mps, float)
        speed = float(np.hypot(*v_xy))
        if speed > cfg.vmax_mps:
            v_xy = v_xy * (cfg.vmax_mps / speed)
        down = -cfg.altitude_m if est is None else est.down_m
        v_down = float(
            np.clip(
                cfg.altitude_gain_per_s * (-cfg.altitude_m - down), -cfg.climb_mps, cfg.climb_mps
            )
        )
        v_cmd = np.array([v_xy[0], v_xy[1], v_down])
        s.link.send_velocity(t, v_cmd)
        s.estimator.on_command(t, v_cmd)
        controller.sent(v_cmd)
        _log_tick(s, k, n_ticks, t, ref, est, out, v_cmd)
        s.advance(cfg.dt_s)
        k += 1
    say("mission flown: landing")
    land_and_disarm(s)


def land_and_disarm(s: Session, *, wall_deadline: float | None = None) -> None:
    """LAND, wait for touch-down, disarm (or let the vehicle's auto-disarm do it), on the vehicle
    clock; ``wall_deadline`` (time.monotonic()) bounds it in wall time too."""
    cfg, log = s.cfg, s.log

    def until(cond, sim_timeout_s: float, what: str) -> None:
        t_end = s.t_s + sim_timeout_s
        while not cond():
            if s.t_s > t_end or (wall_deadline is not None and time.monotonic() > wall_deadline):
                raise FlightAborted(FlightStatus.TIMEOUT, f"timed out waiting for {what}")
            s.advance(0.5)

    s.command("LAND", s.link.land, 21)
    s.estimator.on_autopilot(s.t_s)
    until(
        lambda: s.view.landed is not None and s.view.landed.on_ground,
        cfg.altitude_m / 0.5 + 30,
        "touch-down",
    )
    log.landed = True
    if s.view.heartbeat.armed:
        try:
            s.command("disarm", lambda: s.link.arm(False), 400)
        except FlightAborted as e:  # e.g. DENIED while the vehicle settles: it auto-disarms
            log.events.append(f"disarm: {e.reason}; waiting for the auto-disarm")
    until(lambda: not s.view.heartbeat.armed, 15, "disarmed")
    log.disarmed = True


def _arrived(s: Session, end_ref, cfg: FlightConfig, k_after: int) -> bool:
    """After the mission's duration: settle on the end point (by the estimate, never the truth)."""
    if k_after * cfg.dt_s >= cfg.settle_timeout_s:
        s.log.events.append(
            f"settle: not within {cfg.settle_tol_m} m of the end after {cfg.settle_timeout_s} s"
        )
        return True
    est = s.estimator.estimate(s.t_s)
    if est is None:
        return False
    close = float(np.hypot(*(est.p_ned_m - end_ref[:2]))) <= cfg.settle_tol_m
    return close and float(np.hypot(*est.v_ned_mps)) <= 1.0


def _log_tick(
    s: Session,
    k: int,
    n_ticks: int,
    t: float,
    ref,
    est: StateEstimate | None,
    out: ControlOutput | None,
    v_cmd: np.ndarray,
) -> None:
    log, v = s.log, s.view
    truth = v.truth_ned_m
    stats = getattr(s.link, "stats", None)
    s.sink.on_tick(
        TickRecord(
            k=k,
            t_s=t,
            t_mission_s=t - (log.t0_s or t),
            in_mission=k < n_ticks,
            ref=np.asarray(ref, float),
            estimate=est,
            control=out,
            v_cmd_ned_mps=v_cmd,
            altitude_m=s.cfg.altitude_m,
            truth_ned_m=None if truth is None else truth.copy(),
            truth_v_ned_mps=v.truth_v_ned_mps,
            wind_ned_mps=v.wind_ned_mps,
            link_received=0 if stats is None else stats.received_total,
            link_sent=0 if stats is None else sum(stats.sent.values()),
            link_lost=0 if stats is None else stats.lost,
            wall_s=time.monotonic(),
        )
    )


def land_now(
    session: Session, *, wall_timeout_s: float, say: Callable[[str], None] = print
) -> bool:
    """Best effort after an interruption: land and disarm within ``wall_timeout_s``. True if done."""
    try:
        land_and_disarm(session, wall_deadline=time.monotonic() + wall_timeout_s)
        return True
    except FlightAborted as e:
        say(f"could not land the vehicle: {e.reason}")
        return False
