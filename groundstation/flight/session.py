"""One flight's conversation with the vehicle, composed of parts with one job each.

- ``StepClock`` (``steps``): the vehicle's clock, lockstep SIM_STEPs or real-time pacing;
- ``CommandChannel`` (``commands``): commands and ACKs, tries and copies sized to the link's loss,
  the TIMESYNC round trip and command delay;
- ``StreamWatch`` (``streams``): silent streams requested again;
- ``TelemetryView`` (``telemetry``): the latest telemetry, told to the estimator and the recording.

The session itself is the receive loop that routes each message to its part (``pump``), the
keep-alive heartbeats, the vehicle's liveness and the user's interrupts. The wall clock is
injected (``clock``: a monotonic seconds function): it bounds waits for ACKs, SIM_STEP and
heartbeats; everything else runs on the vehicle's time (``t_s``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from ..frames import LocalFrame
from ..link import codec
from .autopilots.ardupilot import ARDUPILOT
from .autopilots.base import Autopilot
from .autopilots.modes import mode_name
from .command_channel import CommandChannel
from .config import FlightConfig
from .step_clock import StepClock
from .stream_watch import StreamWatch
from .telemetry_view import RecordingOutlet, TelemetryView, VehicleView
from .types import Estimator, FlightAborted, FlightStatus, Link, Pacing, Sink

Clock = Callable[[], float]


@dataclass
class FlightLog:
    """What the flight itself must remember for summary.json beyond its records."""

    t0_s: float | None = None  # vehicle time at mission start (end of take-off)
    landed: bool = False
    disarmed: bool = False
    events: list[str] = field(default_factory=list)
    streams: dict[str, str] = field(default_factory=dict)  # message -> how it was obtained
    ready_s: float | None = None  # vehicle time since first heard when it was ready to arm
    vehicle_limits: dict[str, float] = field(default_factory=dict)  # as read from the vehicle
    params_before: dict[str, float] = field(default_factory=dict)  # what to restore
    truth_source: str | None = None  # where the simulator's truth came from, if not the link
    truth_unavailable: str | None = None  # why there is no truth, where that is known


_TRUTH = (codec.TrueState, codec.TrueWind)


class Session:
    """One flight's conversation with the vehicle."""

    def __init__(
        self,
        link: Link,
        cfg: FlightConfig,
        frame: LocalFrame,
        sink: Sink,
        estimator: Estimator,
        log: FlightLog,
        *,
        clock: Clock,
    ):
        self.link, self.cfg, self.frame, self.log, self.clock = link, cfg, frame, log, clock
        self.estimator = estimator
        # pre-flight steps of this flight after preflight.STEPS: (name, step(session, say))
        self.extra_steps: list[tuple[str, Callable]] = []
        self.outlet = RecordingOutlet(sink)
        self.telemetry = TelemetryView(frame, estimator, self.outlet)
        self.steps = StepClock(
            link,
            cfg,
            clock=clock,
            pump=self.pump,
            outlet=self.outlet,
            before_step=self.check_interrupt,
            copies=lambda: self.commands.step_copies(),
        )
        self.commands = CommandChannel(
            link,
            cfg,
            clock=self.answer_now_s,
            vehicle_now_s=self.steps.vehicle_now_s,
            wait=self.await_answer,
            events=log.events,
            status_texts=self.telemetry.view.status_texts,
        )
        self.streams = StreamWatch(link, cfg)
        # the autopilot's way (flight.autopilots), chosen from its first heartbeat (preflight)
        self.autopilot: Autopilot = ARDUPILOT
        self.truth = None  # a second source of the simulator's truth (PX4: SIH display link)
        self._stream_setpoints = False
        self._sp_wall_s = self._sp_t_s = -math.inf
        self._sp_v: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._hb_sim_s = -math.inf
        self._hb_wall_s = -math.inf
        self._heard_wall_s = -math.inf  # wall time anything last came from the vehicle
        self._listened_wall_s = -math.inf  # wall time the last poll of the link ended
        self._listening_since_wall_s = -math.inf  # ... and listening resumed after a hold-up
        self._interrupts = 0
        self._interrupts_seen = 0

    @property
    def view(self) -> VehicleView:
        return self.telemetry.view

    @property
    def sink(self) -> Sink:
        return self.outlet.sink

    @property
    def t_s(self) -> float:
        """The vehicle's clock as far as we know it."""
        return self.steps.t_s

    # ---------------------------------------------------------------- the answer clock
    # Lockstep: a wait for an answer steps the vehicle this long at a time (one control period)
    ANSWER_STEP_S = 0.1

    def answer_now_s(self) -> float:
        """The clock an answer (an ACK, a PARAM_VALUE, a TIMESYNC) is awaited on: in lockstep the
        vehicle's, since a link's latency is vehicle time and a vehicle whose clock stands still
        never answers across it; otherwise the wall clock."""
        return self.steps.t_s if self.steps.lockstep else self.clock()

    def await_answer(self, dt_s: float) -> None:
        """Let up to ``dt_s`` pass on the answer clock, handling what arrives: in lockstep step the
        vehicle (at least ``ANSWER_STEP_S``: an answer is looked for after each whole step, so a
        lockstep flight stays deterministic), otherwise pump."""
        if self.steps.lockstep:
            self.steps.advance(max(dt_s, self.ANSWER_STEP_S))
        else:
            self.pump(dt_s)

    def event(self, text: str) -> None:
        """A flight event in the recording, at the vehicle's time now."""
        self.outlet.on_event(self.t_s, text)

    # ---------------------------------------------------------------- receive
    # A pump this long (wall) after the previous one's end: this process, or the whole machine,
    # was held up and did not listen; the vehicle's silence is counted again from here
    NOT_LISTENING_WALL_S = 1.0

    def pump(self, timeout_s: float = 0.0) -> None:
        """Read what the link has (waiting up to ``timeout_s``), route it, keep the link alive."""
        start = self.clock()
        if start - self._listened_wall_s > self.NOT_LISTENING_WALL_S:
            self._listening_since_wall_s = start
        recs = self.link.poll(timeout_s)
        self._listened_wall_s = self.clock()
        if any(not isinstance(r, _TRUTH) for r in recs):  # the simulator's truth is no sign
            self._heard_wall_s = self._listened_wall_s  # of a live link (sim_vehicle: never lost)
        for rec in recs:
            self._route(rec)
        if self.truth is not None:
            for rec in self.truth.poll():
                self._route(rec)
        if self.link.latest_t_s is not None:
            self.steps.on_heard(self.link.latest_t_s)
        self._keepalive()
        self.streams.check(self.t_s, self.view.last_seen_s, self.event)

    def _route(self, rec) -> None:
        if isinstance(rec, codec.TimeSync):
            self.commands.on_timesync(rec)
        elif isinstance(rec, codec.CommandAck):
            if rec.command == codec.Cmd.SIM_STEP:
                self.steps.on_ack(rec)
            else:
                self.commands.on_ack(rec)
        else:
            latest = self.link.latest_t_s
            t_rec = latest if latest is not None else self.t_s
            self.telemetry.on_record(rec, t_rec_s=t_rec, t_now_s=self.t_s)

    def _keepalive(self) -> None:
        now = self.clock()
        # every second of the vehicle's time, and in real time of the wall clock too (a vehicle
        # clock that stalls). Never by the wall clock in lockstep, where the vehicle's clock stands
        # still between steps anyway: over an impaired link a frame's fate is drawn by its message
        # id and count, so a heartbeat and a TIMESYNC sent when the machine happened to be slow
        # would shift the fates of all that follow, and TIMESYNC answers size the ACK waits
        if self._due(now, self._hb_sim_s, self._hb_wall_s, 1.0, 1.0):
            # in copies over a lossy link, as setpoints: the vehicle's GCS failsafe counts
            # heartbeats only (ArduCopter: FS_GCS_TIMEOUT, 5 s, without one)
            for _ in range(self.commands.setpoint_copies()):
                self.link.send_heartbeat()
            self._hb_sim_s, self._hb_wall_s = self.t_s, now
            self.commands.send_timesync()
        if self._stream_setpoints:
            self._keep_setpoints(now)
        if self.cfg.pacing is not Pacing.LOCKSTEP and self.link.last_heartbeat_wall_s is not None:
            # alive while anything at all comes: over a lossy link 1 Hz heartbeats alone miss
            # 3 s in a row too often (40 % loss: 6 % of the time). Silence is what this process
            # heard while it listened: from its last poll's end back to the latest message, or
            # to when it listened again after being held up (a machine that holds both
            # processes for seconds wakes this one first: the vehicle has not sent yet)
            heard = max(
                self.link.last_heartbeat_wall_s, self._heard_wall_s, self._listening_since_wall_s
            )
            if self._listened_wall_s - heard > self.cfg.heartbeat_timeout_wall_s:
                raise FlightAborted(
                    FlightStatus.VEHICLE_LOST,
                    f"no heartbeat (nor any message) from the vehicle for {self.cfg.heartbeat_timeout_wall_s} s",
                )

    # ---------------------------------------------------------------- setpoints
    # a wait with the setpoint stream on resends the last setpoint after this long without one
    SETPOINT_KEEPALIVE_WALL_S = 0.1
    SETPOINT_KEEPALIVE_S = 0.25  # ... or this long of vehicle time (4 Hz)

    def send_setpoint(self, t_s: float, v_ned_mps) -> None:
        """The loop's velocity setpoint (``CommandChannel.send_setpoint``), remembered for the
        setpoint stream."""
        self.commands.send_setpoint(t_s, v_ned_mps)
        self._sp_v = tuple(float(x) for x in v_ned_mps)
        self._sp_wall_s, self._sp_t_s = self.clock(), self.t_s

    def start_setpoint_stream(self) -> None:
        """From now on no wait goes without velocity setpoints: after ``SETPOINT_KEEPALIVE_S`` of
        vehicle time (or, in real time, ``SETPOINT_KEEPALIVE_WALL_S`` of wall time) without one,
        every pump sends the last one again (zero velocity before the loop's first). PX4 refuses
        OFFBOARD until setpoints stream, and leaves it COM_OF_LOSS_T after they stop (PX4 asks
        for more than 2 Hz)."""
        self._stream_setpoints = True

    def stop_setpoint_stream(self) -> None:
        self._stream_setpoints = False

    def _due(self, now: float, sim_s: float, wall_s: float, period_s: float, wall_period_s: float):
        """A keep-alive last sent at vehicle time ``sim_s`` (wall ``wall_s``) is due again: after
        ``period_s`` of the vehicle's time, or in real time ``wall_period_s`` of the wall's
        (``_keepalive`` says why never by the wall clock in lockstep)."""
        if self.t_s - sim_s >= period_s:
            return True
        return not self.steps.lockstep and now - wall_s >= wall_period_s

    def _keep_setpoints(self, now: float) -> None:
        keep_s, keep_wall_s = self.SETPOINT_KEEPALIVE_S, self.SETPOINT_KEEPALIVE_WALL_S
        if self._due(now, self._sp_t_s, self._sp_wall_s, keep_s, keep_wall_s):
            self.link.send_velocity(self.t_s, self._sp_v)
            self._sp_wall_s, self._sp_t_s = now, self.t_s

    def after_link_loss(self) -> str:
        """After VEHICLE_LOST by heartbeat silence: listen (sending nothing) until the vehicle's
        heartbeat returns or ``link_loss_watch_wall_s``; say what it was doing then (its own
        failsafe: ArduCopter's FS_GCS_ENABLE acts after FS_GCS_TIMEOUT, 5 s by default)."""
        lost_wall = self.link.last_heartbeat_wall_s
        n_texts = len(self.view.status_texts)
        end = self.clock() + self.cfg.link_loss_watch_wall_s / max(self.cfg.speedup, 1e-9)
        while self.clock() < end:
            for rec in self.link.poll(0.05):
                self._route(rec)
            if self.link.last_heartbeat_wall_s != lost_wall and self.view.heartbeat is not None:
                hb = self.view.heartbeat
                gap = self.link.last_heartbeat_wall_s - (lost_wall or 0.0)
                state = "CRITICAL (failsafe)" if hb.system_status == 5 else "not in failsafe"
                texts = self.view.status_texts[n_texts:]
                said = f", said {texts[-1]!r}" if texts else ""
                return (
                    f"the link came back after {gap:.1f} s (wall): the vehicle was in "
                    f"{mode_name(hb)}, {'armed' if hb.armed else 'disarmed'}, {state}{said}"
                )
        return (
            f"the link did not come back within {self.cfg.link_loss_watch_wall_s:g} s: "
            "the vehicle is left to its own failsafe"
        )

    # ---------------------------------------------------------------- interrupts
    def request_interrupt(self) -> None:
        """From a signal handler: stop at the next step (see ``check_interrupt``)."""
        self._interrupts += 1

    def check_interrupt(self) -> None:
        if self._interrupts > self._interrupts_seen:
            self._interrupts_seen = self._interrupts
            raise FlightAborted(FlightStatus.INTERRUPTED, "interrupted by the user")
