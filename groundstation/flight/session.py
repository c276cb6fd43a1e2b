"""The link, paced on the vehicle's clock, with the latest telemetry and keep-alive heartbeats.

The wall clock is injected (``clock``: a monotonic seconds function): it bounds waits for ACKs,
SIM_STEP and heartbeats; everything else runs on the vehicle's time (``t_s``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..frames import LocalFrame
from ..link import codec
from .config import FlightConfig, StreamRequest
from .seams import Estimator, FlightAborted, FlightStatus, Link, Pacing, Sink

Clock = Callable[[], float]


@dataclass
class VehicleView:
    """The latest of each kind of telemetry, in SI (mission frame where converted)."""

    heartbeat: codec.Heartbeat | None = None
    home: codec.Home | None = None
    gps: codec.GpsFix | None = None
    global_pos: codec.GlobalPosition | None = None
    landed: codec.LandedState | None = None
    sys_status: codec.SysStatus | None = None
    ekf: codec.EkfStatus | None = None
    truth_ned_m: np.ndarray | None = None
    truth_v_ned_mps: np.ndarray | None = None
    wind_ned_mps: np.ndarray | None = None
    status_texts: list[str] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    last_seen_s: dict[str, float] = field(default_factory=dict)  # record type -> vehicle time

    @property
    def mode(self) -> str | None:
        return None if self.heartbeat is None else self.heartbeat.mode_name

    @property
    def rel_alt_m(self) -> float | None:
        return None if self.global_pos is None else self.global_pos.rel_alt_m


@dataclass
class FlightLog:
    """What the flight itself must remember; every figure comes from the recording instead."""

    t0_s: float | None = None  # vehicle time at mission start (end of take-off)
    landed: bool = False
    disarmed: bool = False
    events: list[str] = field(default_factory=list)
    streams: dict[str, str] = field(default_factory=dict)  # message -> how it was obtained
    ready_s: float | None = None  # vehicle time since first heard when it was ready to arm
    vehicle_limits: dict[str, float] = field(default_factory=dict)  # as read from the vehicle
    params_before: dict[str, float] = field(default_factory=dict)  # what to restore
    lockstep_steps: int = 0  # SIM_STEPs acknowledged (lockstep): the vehicle's executed steps
    lockstep_retries: int = 0  # SIM_STEPs sent again (same seq) after no ACK in time


# The record type that each requested stream produces (for the silence watch).
_RECORD_OF: dict[codec.MsgId, type] = {
    codec.MsgId.GLOBAL_POSITION_INT: codec.GlobalPosition,
    codec.MsgId.GPS_RAW_INT: codec.GpsFix,
    codec.MsgId.SYS_STATUS: codec.SysStatus,
    codec.MsgId.EXTENDED_SYS_STATE: codec.LandedState,
    codec.MsgId.HOME_POSITION: codec.Home,
    codec.MsgId.EKF_STATUS_REPORT: codec.EkfStatus,
}


_TRUTH = (codec.TrueState, codec.TrueWind)


def group_rate_hz(group, requests) -> float:
    """The fastest rate (Hz) any of ``requests`` in data stream ``group`` needs."""
    return max(1.0 / r.interval_s for r in requests if codec.STREAM_GROUP.get(r.msg_id) == group)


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
        self.link, self.cfg, self.frame = link, cfg, frame
        self.sink, self.estimator, self.log = sink, estimator, log
        self.clock = clock
        self.view = VehicleView()
        self.t_s = 0.0  # the vehicle's clock as far as we know it
        self.t_first_s: float | None = None  # the vehicle's clock when we first heard it
        self._acks: dict[int, codec.CommandAck] = {}
        self._hb_sim_s = -math.inf
        self._hb_wall_s = -math.inf
        self._interrupts = 0
        self._interrupts_seen = 0
        self._full_truth = False  # a SIM_STATE (with altitude and velocity) has arrived
        self._watched: list[StreamRequest] = []  # required streams re-requested while silent
        self.group_fallback: set = set()  # msg ids obtained by REQUEST_DATA_STREAM (pre-flight)
        self._last_request_s: dict[int, float] = {}
        self._step_seq = 0  # the last SIM_STEP sequence number sent (1, 2, ...)
        self._timesync_sent: dict[int, float] = {}  # ts1 (ns) -> wall time when sent
        self._rtts_wall_s: list[float] = []  # recent TIMESYNC round trips (wall)
        self._rtt_probed = False
        self._heard_wall_s = -math.inf  # wall time anything last came from the vehicle
        self._step_target_s: float | None = None  # lockstep: the clock a SIM_STEP waits for
        self._step: tuple | None = None  # a started advance: (dt_s, target_s, sent wall or None)
        self._delays_s: list[float] = []  # recent command delays (TIMESYNC), newest last
        self.command_delay_s = 0.0  # vehicle time from a command's stamp to its effect
        # lockstep: the recording of what a step's wait received is deferred until the next
        # SIM_STEP is out (drain_sink), so that the sink works while the vehicle steps
        self._defer_sink = False
        self._sink_pending: list[tuple] = []  # (sink method name, args), in call order

    # ---------------------------------------------------------------- receive
    def pump(self, timeout_s: float = 0.0) -> None:
        recs = self.link.poll(timeout_s)
        if any(not isinstance(r, _TRUTH) for r in recs):  # the simulator's truth is no sign
            self._heard_wall_s = self.clock()  # of a live link (sim_vehicle: never lost)
        for rec in recs:
            self._handle(rec)
        if self.link.latest_t_s is not None:
            if self.t_first_s is None:
                self.t_first_s = self.link.latest_t_s
            if self.cfg.pacing is not Pacing.LOCKSTEP:
                self.t_s = max(self.t_s, self.link.latest_t_s)
        self._keepalive()
        self._rewatch()

    @property
    def sim_elapsed_s(self) -> float:
        """Vehicle time flown through since we first heard it (it may have booted long before)."""
        return 0.0 if self.t_first_s is None else self.t_s - self.t_first_s

    def event(self, text: str) -> None:
        self._to_sink("on_event", self.t_s, text)

    def _to_sink(self, method: str, *args) -> None:
        """Call the sink now, or (while a lockstep step's wait defers it) after the next SIM_STEP
        has gone out; either way in the order of the calls."""
        if self._defer_sink:
            self._sink_pending.append((method, args))
        else:
            if self._sink_pending:
                self.drain_sink()
            getattr(self.sink, method)(*args)

    def drain_sink(self) -> None:
        """Hand the sink what was deferred (``finish_advance``), in order. ``start_advance`` does
        it right after its SIM_STEP; the mission loop once more when it ends."""
        pending, self._sink_pending = self._sink_pending, []
        for method, args in pending:
            getattr(self.sink, method)(*args)

    def _handle(self, rec) -> None:
        v = self.view
        t = self.link.latest_t_s if self.link.latest_t_s is not None else self.t_s
        if isinstance(rec, codec.TimeSync):
            self._on_timesync(rec)
            return
        if isinstance(rec, codec.CommandAck):
            if rec.command == codec.Cmd.SIM_STEP and rec.result_param2 not in (0, self._step_seq):
                return  # the ACK of an earlier step (a duplicate, or a retry's second ACK)
            self._acks[rec.command] = rec
            return
        v.last_seen_s[type(rec).__name__] = self.t_s
        p_ned = None
        if isinstance(rec, codec.Heartbeat):
            if v.heartbeat is None or (rec.armed, rec.custom_mode) != (
                v.heartbeat.armed,
                v.heartbeat.custom_mode,
            ):
                self._to_sink(
                    "on_event", t, f"mode {rec.mode_name}, {'armed' if rec.armed else 'disarmed'}"
                )
            v.heartbeat = rec
        elif isinstance(rec, codec.GlobalPosition):
            v.global_pos = rec
            p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
        elif isinstance(rec, codec.GpsFix):
            v.gps = rec
            p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
        elif isinstance(rec, codec.TrueState):
            alt = rec.alt_msl_m
            if math.isfinite(alt):
                self._full_truth = True
            elif self._full_truth:
                return  # SIMSTATE beside SIM_STATE (ArduPilot SITL sends both): keep the full one
            else:  # SIMSTATE alone has no altitude: the vehicle's own
                alt = v.global_pos.alt_msl_m if v.global_pos is not None else self.frame.alt_m
            v.truth_ned_m = p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, alt)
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
        elif isinstance(rec, codec.SysStatus):
            v.sys_status = rec
        elif isinstance(rec, codec.EkfStatus):
            v.ekf = rec
        elif isinstance(rec, codec.ParamValue):
            v.params[rec.name] = rec.value
        self.estimator.on_record(rec, p_ned)
        self._to_sink("on_record", t, rec, p_ned)

    def _keepalive(self) -> None:
        now = self.clock()
        if self.t_s - self._hb_sim_s >= 1.0 or now - self._hb_wall_s >= 1.0:
            # in copies over a lossy link, as setpoints: the vehicle's GCS failsafe counts
            # heartbeats only (ArduCopter: FS_GCS_TIMEOUT, 5 s, without one)
            for _ in range(self.setpoint_copies()):
                self.link.send_heartbeat()
            self._hb_sim_s, self._hb_wall_s = self.t_s, now
            self._send_timesync()
        if self.cfg.pacing is not Pacing.LOCKSTEP and self.link.last_heartbeat_wall_s is not None:
            # alive while anything at all comes: over a lossy link 1 Hz heartbeats alone miss
            # 3 s in a row too often (40 % loss: 6 % of the time)
            heard = max(self.link.last_heartbeat_wall_s, self._heard_wall_s)
            if now - heard > self.cfg.heartbeat_timeout_wall_s:
                raise FlightAborted(
                    FlightStatus.VEHICLE_LOST,
                    f"no heartbeat (nor any message) from the vehicle for {self.cfg.heartbeat_timeout_wall_s} s",
                )

    def after_link_loss(self) -> str:
        """After VEHICLE_LOST by heartbeat silence: listen (sending nothing) until the vehicle's
        heartbeat returns or ``link_loss_watch_wall_s``; say what it was doing then (its own
        failsafe: ArduCopter's FS_GCS_ENABLE acts after FS_GCS_TIMEOUT, 5 s by default)."""
        lost_wall = self.link.last_heartbeat_wall_s
        n_texts = len(self.view.status_texts)
        end = self.clock() + self.cfg.link_loss_watch_wall_s / max(self.cfg.speedup, 1e-9)
        while self.clock() < end:
            for rec in self.link.poll(0.05):
                self._handle(rec)
            if self.link.last_heartbeat_wall_s != lost_wall and self.view.heartbeat is not None:
                hb = self.view.heartbeat
                gap = self.link.last_heartbeat_wall_s - (lost_wall or 0.0)
                state = "CRITICAL (failsafe)" if hb.system_status == 5 else "not in failsafe"
                texts = self.view.status_texts[n_texts:]
                said = f", said {texts[-1]!r}" if texts else ""
                return (
                    f"the link came back after {gap:.1f} s (wall): the vehicle was in "
                    f"{hb.mode_name}, {'armed' if hb.armed else 'disarmed'}, {state}{said}"
                )
        return (
            f"the link did not come back within {self.cfg.link_loss_watch_wall_s:g} s: "
            "the vehicle is left to its own failsafe"
        )

    # ---------------------------------------------------------------- latency
    def _send_timesync(self) -> None:
        """TIMESYNC with ts1 = our idea of the vehicle's clock now (``t_s``): the vehicle answers
        with its clock when it handled it (tc1), so tc1 - ts1 is how much later than its stamp
        a command we send now takes effect (uplink latency in lockstep; in real time also the
        age of the telemetry our clock follows). Links without TIMESYNC: delay stays 0."""
        send = getattr(self.link, "send_timesync", None)
        if send is None:
            return
        # lockstep, sent while a SIM_STEP is executed: the vehicle handles it after the step
        now_s = self.t_s if self._step_target_s is None else self._step_target_s
        ts1 = max(1, round(now_s * 1e9))
        if len(self._timesync_sent) > 32:
            self._timesync_sent.clear()
        self._timesync_sent[ts1] = self.clock()
        send(ts1)

    def _on_timesync(self, rec: codec.TimeSync) -> None:
        sent_wall = None if rec.tc1_ns == 0 else self._timesync_sent.pop(rec.ts1_ns, None)
        if sent_wall is None:
            return  # the vehicle's own request, or not an answer to ours
        self._rtts_wall_s = [*self._rtts_wall_s[-4:], self.clock() - sent_wall]
        delay = (rec.tc1_ns - rec.ts1_ns) * 1e-9
        if not (0.0 <= delay <= self.cfg.max_command_delay_s):
            return
        self._delays_s = [*self._delays_s[-4:], delay]
        d = float(np.median(self._delays_s))
        self.command_delay_s = d if d >= self.cfg.min_command_delay_s else 0.0

    # ---------------------------------------------------------------- streams
    def watch_streams(self, streams: list[StreamRequest]) -> None:
        """From now on, re-request each of ``streams`` while it stays silent."""
        self._watched = list(streams)
        for s in streams:
            self._last_request_s[s.msg_id] = self.t_s

    def request_stream(self, s: StreamRequest) -> None:
        """Ask again for a stream: SET_MESSAGE_INTERVAL, and its data stream group only where the
        vehicle refused the interval (pre-flight's fallback). A group request resets the rate of
        EVERY message in the group (measured on ArduCopter SITL and sim_vehicle), so it asks at
        the fastest rate any watched message of that group needs."""
        self.link.request_message_interval(s.msg_id, s.interval_s)
        group = codec.STREAM_GROUP.get(s.msg_id)
        if group is not None and s.msg_id in self.group_fallback:
            self.link.request_data_stream(group, group_rate_hz(group, [*self._watched, s]))
        self._last_request_s[s.msg_id] = self.t_s

    def _rewatch(self) -> None:
        for s in self._watched:
            rec_type = _RECORD_OF.get(s.msg_id)
            if rec_type is None:
                continue
            seen = self.view.last_seen_s.get(rec_type.__name__, -math.inf)
            quiet = self.cfg.stream_silence_s + 2 * s.interval_s
            last_req = self._last_request_s.get(s.msg_id, -math.inf)
            if self.t_s - seen > quiet and self.t_s - last_req > quiet:
                self.event(f"stream {s.msg_id.name} silent: requested again")
                self.request_stream(s)

    # ---------------------------------------------------------------- time
    def ack_timeout_s(self) -> float:
        """Wall time to wait for one COMMAND_ACK: ``ack_timeout_wall_s``, or 2.5 round trips
        (TIMESYNC, median of the last 5) on a slower link, so that a late ACK is not taken
        for the answer to the next try or the next command of the same id."""
        if not self._rtts_wall_s and not self._rtt_probed:
            self._probe_rtt()
        if not self._rtts_wall_s:
            return self.cfg.ack_timeout_wall_s
        return max(self.cfg.ack_timeout_wall_s, 2.5 * float(np.median(self._rtts_wall_s)))

    def _probe_rtt(self) -> None:
        """Before the first command: one TIMESYNC round trip (bounded by connect timeout / 4),
        so that the first ACK waits already fit the link (none on links without TIMESYNC)."""
        self._rtt_probed = True
        if getattr(self.link, "send_timesync", None) is None:
            return
        self._send_timesync()
        end = self.clock() + self.cfg.connect_timeout_wall_s / 4
        while not self._rtts_wall_s and self.clock() < end:
            for rec in self.link.poll(0.01):
                self._handle(rec)

    def send_setpoint(self, t_s: float, v_ned_mps) -> int:
        """One velocity setpoint, sent ``setpoint_copies()`` times; returns the copies sent.
        In lockstep the frames wait for the step's SIM_STEP (``start_advance``) and go out with
        it in one datagram: one send and one wake-up of the vehicle per step instead of two
        (the vehicle handles them in the same order; over an impaired link it splits them)."""
        n = self.setpoint_copies()
        hold = getattr(self.link, "hold_sends", None)
        if hold is not None and self.cfg.pacing is Pacing.LOCKSTEP:
            hold()
        for _ in range(n):
            self.link.send_velocity(t_s, v_ned_mps)
        return n

    def _release_sends(self) -> None:
        release = getattr(self.link, "release_sends", None)
        if release is not None:
            release()

    def setpoint_copies(self) -> int:
        """How many copies of each setpoint to send so that, at the datagram loss the vehicle's
        own sequence numbers show (downlink; the uplink is taken to be as lossy), all are lost
        at most ``setpoint_loss_goal`` of the time: p^n <= goal, n <= ``max_setpoint_copies``.
        A lost setpoint is worse than a late one: the vehicle keeps the previous target while
        the estimator's model flies the new one, and its velocity innovations get gated."""
        p = self.observed_loss()
        if p <= 0:
            return 1
        n = math.ceil(math.log(self.cfg.setpoint_loss_goal) / math.log(p))
        return max(1, min(n, self.cfg.max_setpoint_copies))

    def observed_loss(self) -> float:
        """The share of the vehicle's messages missing from its sequence numbers (0 until 50
        have been accounted for)."""
        st = self.link.stats
        seen = st.lost + st.received_total
        return 0.0 if st.lost <= 0 or seen < 50 else min(st.lost / seen, 0.95)

    def command_tries(self) -> int:
        """Tries per command: 3 (MAVSDK's convention) on a clean link; over a lossy one enough
        that a command and its ACK (both lost with the observed loss p) all fail at most
        ``command_fail_goal`` of the time, up to ``max_command_tries``."""
        p = self.observed_loss()
        q = 1.0 - (1.0 - p) ** 2  # a round trip fails
        if q <= 0:
            return 3
        n = math.ceil(math.log(self.cfg.command_fail_goal) / math.log(q))
        return max(3, min(n, self.cfg.max_command_tries))

    def request_interrupt(self) -> None:
        """From a signal handler: stop at the next step (see ``check_interrupt``)."""
        self._interrupts += 1

    def check_interrupt(self) -> None:
        if self._interrupts > self._interrupts_seen:
            self._interrupts_seen = self._interrupts
            raise FlightAborted(FlightStatus.INTERRUPTED, "interrupted by the user")

    def advance(self, dt_s: float) -> None:
        """Let the vehicle's clock run ``dt_s`` further, handling all telemetry meanwhile."""
        self.start_advance(dt_s)
        self.finish_advance()

    def start_advance(self, dt_s: float) -> None:
        """The first half of ``advance``: in lockstep, send the SIM_STEP. The vehicle steps
        while the caller does work that neither reads the link nor needs the step's telemetry
        (the recording, the replanner's hook); ``finish_advance`` then waits for it. Pipelined,
        the two processes overlap, and the same messages are handled in the same order."""
        if self._step is not None:  # left unfinished by an abort: its clock still counts
            self.finish_advance()
        try:
            self.check_interrupt()
        except FlightAborted:  # a held setpoint still goes out, as it did before the step
            self._release_sends()
            raise
        target = self.t_s + dt_s
        now = None
        if self.cfg.pacing is Pacing.LOCKSTEP:
            # SIM_STEP and its ACK are the simulator's clock: over a lossy link either may be
            # lost. The same step (same seq) is sent again every step_retry_wall_s; the vehicle
            # executes a seq once and re-ACKs repeats, so a lost ACK never steps it twice.
            self._acks.pop(codec.Cmd.SIM_STEP, None)
            self._step_seq += 1
            try:
                self.link.sim_step(dt_s, self._step_seq)
            finally:  # with the setpoint held before it, in one datagram
                self._release_sends()
            now = self.clock()
            self._step_target_s = target
            self.drain_sink()  # the last wait's records: recorded while the vehicle steps
        self._step = (dt_s, target, now)

    def finish_advance(self) -> None:
        """The second half of ``advance``: wait for the step (lockstep: its ACK, resending the
        same seq every ``step_retry_wall_s`` from the send; the ``step_timeout_wall_s`` counts
        from here, so the caller's own work between the halves is not the vehicle's silence)."""
        if self._step is None:
            raise RuntimeError("finish_advance: no step started")
        (dt_s, target, sent_wall), self._step = self._step, None
        if self.cfg.pacing is Pacing.LOCKSTEP:
            self._defer_sink = True  # recorded after the next SIM_STEP (drain_sink)
            try:
                self._finish_lockstep(dt_s, target, sent_wall)
            except BaseException:  # nothing received is lost to the recording
                self._defer_sink = False
                self.drain_sink()
                raise
            self._defer_sink = False
        else:
            # Wait for telemetry stamped at or after the target; never longer than the period
            # (scaled) plus slack, so a quiet link cannot stall the loop.
            deadline = self.clock() + 2.0 * dt_s / self.cfg.speedup + 0.05
            while (
                self.link.latest_t_s is None or self.link.latest_t_s < target - 1e-6
            ) and self.clock() < deadline:
                self.pump(0.005)
            self.t_s = max(
                self.t_s,
                target if self.link.latest_t_s is None else max(target, self.link.latest_t_s),
            )

    def _finish_lockstep(self, dt_s: float, target: float, sent_wall: float) -> None:
        now = self.clock()
        deadline = now + self.cfg.step_timeout_wall_s
        resend_at = sent_wall + self.cfg.step_retry_wall_s
        # what arrived while the caller worked is read before any resend is due
        self.pump(0.0)
        while codec.Cmd.SIM_STEP not in self._acks:
            now = self.clock()
            if now > deadline:
                self._step_target_s = None
                raise FlightAborted(
                    FlightStatus.VEHICLE_LOST,
                    "the vehicle did not acknowledge SIM_STEP within "
                    f"{self.cfg.step_timeout_wall_s} s",
                )
            if now >= resend_at:
                self.link.sim_step(dt_s, self._step_seq)
                self.log.lockstep_retries += 1
                resend_at = now + self.cfg.step_retry_wall_s
            self.pump(min(0.05, self.cfg.step_retry_wall_s))
        self._step_target_s = None
        ack = self._acks.pop(codec.Cmd.SIM_STEP)
        self.log.lockstep_steps += 1
        if ack.result != codec.AckResult.ACCEPTED:
            raise FlightAborted(
                FlightStatus.COMMAND_REJECTED,
                f"SIM_STEP rejected: {ack.result_name}"
                " (is the vehicle running with --clock lockstep?)",
            )
        self.t_s = target
        self.pump(0.0)

    def wait_until(
        self,
        cond: Callable[[], bool],
        *,
        sim_timeout_s: float,
        what: str | Callable[[], str],
        step_s: float = 0.1,
        say: Callable[[str], None] | None = None,
    ) -> None:
        """Advance until ``cond()``; TIMEOUT after ``sim_timeout_s`` of vehicle time. With ``say``,
        a progress line "waiting for WHAT: N s" every ``progress_every_s``."""
        t_start = self.t_s
        t_end = t_start + sim_timeout_s
        next_say = t_start + self.cfg.progress_every_s
        while not cond():
            text = what() if callable(what) else what
            if self.t_s > t_end:
                raise FlightAborted(
                    FlightStatus.TIMEOUT,
                    f"timed out after {sim_timeout_s:.0f} s waiting for {text}",
                )
            if say is not None and self.t_s >= next_say:
                say(f"waiting for {text}: {self.t_s - t_start:.0f} s")
                next_say += self.cfg.progress_every_s
            self.advance(step_s)

    def command_result(self, send: Callable[[], None], command_id: int) -> codec.CommandAck | None:
        """Send once, wait for the final ACK (IN_PROGRESS extends the wait); None if none came."""
        self._acks.pop(command_id, None)
        send()
        wait_s = self.ack_timeout_s()
        deadline = self.clock() + wait_s
        while self.clock() < deadline:
            self.pump(0.01)
            ack = self._acks.pop(command_id, None)
            if ack is not None:
                if ack.result == codec.AckResult.IN_PROGRESS:
                    deadline = self.clock() + wait_s * 4
                    continue
                return ack
        return None

    def _soon(self, cond: Callable[[], bool], wall_s: float) -> bool:
        """``cond()`` within ``wall_s`` of wall time (pumping, not advancing the clock)."""
        end = self.clock() + wall_s
        while not cond():
            if self.clock() >= end:
                return False
            self.pump(0.02)
        return True

    def command(
        self,
        what: str,
        send: Callable[[], None],
        command_id: int,
        *,
        done: Callable[[], bool] | None = None,
    ) -> None:
        """Send a command and wait for its ACK (``command_tries``); anything but ACCEPTED
        aborts, except a retry's rejection when ``done()`` shows the command took effect (a
        command that cannot be repeated, e.g. a take-off, whose first ACK was lost)."""
        tries = self.command_tries()
        for i in range(tries):
            ack = self.command_result(send, command_id)
            if ack is None:
                continue
            if ack.result == codec.AckResult.ACCEPTED:
                self.log.events.append(f"{what}: accepted")
                return
            if i > 0 and done is not None and self._soon(done, self.ack_timeout_s() * 3):
                self.log.events.append(f"{what}: done (a retry was {ack.result_name})")
                return
            hint = f" ({self.view.status_texts[-1]})" if self.view.status_texts else ""
            raise FlightAborted(FlightStatus.COMMAND_REJECTED, f"{what}: {ack.result_name}{hint}")
        raise FlightAborted(
            FlightStatus.VEHICLE_LOST, f"{what}: no COMMAND_ACK after {tries} tries"
        )
