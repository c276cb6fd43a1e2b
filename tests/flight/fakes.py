"""A FakeLink for the pure flight core: a scripted vehicle with a fake wall clock.

It implements ``groundstation.flight.Link`` with no process and no socket. The vehicle is a point
that flies the last velocity setpoint exactly (lockstep only: ``sim_step`` advances its clock and
queues that period's telemetry and the ACK). ``poll(timeout)`` advances the fake wall clock by the
timeout when nothing is queued, so wall-clock bounds (ACK, SIM_STEP, heartbeat) expire instantly.
Knobs (attributes) script the failures the tests need.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from groundstation.frames import LocalFrame
from groundstation.link import codec
from groundstation.link.stats import LinkStats

FRAME = LocalFrame(lat_deg=47.0, lon_deg=8.0, alt_m=400.0)
ACCEPTED = codec.AckResult.ACCEPTED


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class FakeLink:
    def __init__(self, clock: FakeClock, *, frame: LocalFrame = FRAME):
        self.clock, self.frame = clock, frame
        self.latest_t_s: float | None = None
        self.last_heartbeat_wall_s: float | None = None
        self.stats = LinkStats()
        self.t_s = 0.0
        self.mode, self.armed = "STABILIZE", False
        self.p_ned_m = np.zeros(3)
        self.v_cmd = np.zeros(3)
        self.climb_to_m: float | None = None
        self.sent: list[tuple[str, tuple]] = []  # every call, in order
        self.sent_at_s: list[float] = []  # ... and the vehicle time it came at
        self._queue: deque = deque()
        # ---- knobs
        self.heartbeats = True  # False: silent from the start (connect fails)
        self.silent = False  # True: nothing at all arrives any more (the vehicle is gone)
        self.ack: dict[int, int | None] = {}  # command -> result (None: never ACK); else ACCEPTED
        self.home_after_s = 0.0  # home (and GPS) available from this vehicle time
        self.home_never = False
        self.gps_fix_type = 3
        self.position_until_s = math.inf  # GLOBAL_POSITION_INT / GPS stop after this
        self.step_ack_until_s = math.inf  # SIM_STEP no longer ACKed after this (vehicle dies)
        self.lose_steps: set[int] = set()  # seqs whose first SIM_STEP is lost
        self.lose_step_sends: dict[int, int] = {}  # seq -> how many of its SIM_STEPs are lost
        self.lose_acks: set[int] = set()  # seqs whose first SIM_STEP ACK is lost
        self.last_step_seq = 0
        self.steps_executed = 0
        self.mode_change_at_s: tuple[float, str] | None = None  # the pilot switches mode
        self.ekf_flags: int | None = None  # send EKF_STATUS_REPORT with these flags
        self.ekf_ready_at_s = 0.0  # ... and with EKF_FLIGHT_READY from this time
        self.interval_result = ACCEPTED  # SET_MESSAGE_INTERVAL's answer (None: no ACK)
        self.streaming: set[int] = set(codec.MsgId)  # what it sends (REQUEST_DATA_STREAM adds)
        self.prearm_ok_at_s = 0.0
        self.status_on_reject = "PreArm: fake check failed"
        # ArduCopter's defaults for the limits the ground station reads
        self.params: dict[str, float] = {
            "WPNAV_ACCEL": 250.0, "ANGLE_MAX": 3000.0, "PSC_JERK_XY": 5.0, "GUID_TIMEOUT": 3.0,
            "WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0, "LAND_SPEED": 50.0,
        }  # fmt: skip
        self.param_set_refused: set[str] = set()  # PARAM_SET echoes the old value
        self.timesync_late_s = 0.0  # TIMESYNC answered this much later on the vehicle's clock

    # ---------------------------------------------------------------- Link: receive
    def poll(self, timeout_s: float = 0.0) -> list:
        if self.latest_t_s is None:  # a lockstep vehicle announces itself before the first step
            self._telemetry()
        if self.silent:
            self._queue.clear()
        if not self._queue:
            self.clock.t += timeout_s
            return []
        out = list(self._queue)
        self._queue.clear()
        for rec in out:
            if isinstance(rec, codec.Heartbeat):
                self.last_heartbeat_wall_s = self.clock.t
        self.stats.received["ALL"] += len(out)
        return out

    # ---------------------------------------------------------------- Link: send
    def _note(self, what: str, *args) -> None:
        self.sent.append((what, args))
        self.sent_at_s.append(self.t_s)
        self.stats.sent[what] += 1

    def _reply(self, command: int, default: int = ACCEPTED) -> int | None:
        result = self.ack.get(command, default)
        if result is not None:
            self._queue.append(codec.CommandAck(command=int(command), result=int(result)))
            if result != ACCEPTED and self.status_on_reject:
                self._queue.append(codec.StatusText(severity=3, text=self.status_on_reject))
        return result

    def send_heartbeat(self) -> None:
        self.stats.sent["HEARTBEAT"] += 1

    def set_mode(self, name: str) -> None:
        self._note("set_mode", name)
        if self._reply(codec.Cmd.DO_SET_MODE) == ACCEPTED:
            self.mode = name

    def arm(self, arm: bool = True, *, force: bool = False) -> None:
        self._note("arm", arm)
        if self._reply(codec.Cmd.COMPONENT_ARM_DISARM) == ACCEPTED:
            self.armed = arm

    def takeoff(self, altitude_m: float) -> None:
        self._note("takeoff", altitude_m)
        if self._reply(codec.Cmd.NAV_TAKEOFF) == ACCEPTED:
            self.climb_to_m = altitude_m

    def land(self) -> None:
        self._note("land")
        if self._reply(codec.Cmd.NAV_LAND) == ACCEPTED:
            self.mode = "LAND"

    def send_velocity(self, t_s: float, v_ned_mps) -> None:
        self._note("velocity", t_s, tuple(float(x) for x in v_ned_mps))
        self.v_cmd = np.asarray(v_ned_mps, float).copy()

    def request_message_interval(self, msg_id: int, interval_s: float) -> None:
        self._note("interval", int(msg_id), interval_s)
        result = self.interval_result
        if msg_id == codec.MsgId.EKF_STATUS_REPORT and self.ekf_flags is None:
            result = codec.AckResult.DENIED  # not a stream this vehicle has (as sim_vehicle)
        if result is not None:
            self._queue.append(
                codec.CommandAck(command=int(codec.Cmd.SET_MESSAGE_INTERVAL), result=int(result))
            )
            if result == ACCEPTED:
                self.streaming.add(int(msg_id))

    def request_data_stream(self, stream_id: int, rate_hz: float) -> None:
        self._note("data_stream", int(stream_id), rate_hz)
        self.streaming |= {int(m) for m, g in codec.STREAM_GROUP.items() if g == stream_id}

    def request_home(self) -> None:
        self._note("request_home")
        self._reply(codec.Cmd.GET_HOME_POSITION)
        if self._home_set():
            self._queue.append(self._home())

    def param_read(self, name: str) -> None:
        self._note("param_read", name)
        if name in self.params:
            self._queue.append(self._param(name))

    def param_set(self, name: str, value: float) -> None:
        self._note("param_set", name, value)
        if name in self.params:
            if name not in self.param_set_refused:
                self.params[name] = float(value)
            self._queue.append(self._param(name))

    def send_timesync(self, ts1_ns: int) -> None:
        """Answered at once with the vehicle's clock (as sim_vehicle: tc1 = its time), plus
        ``timesync_late_s`` (an uplink that delays what the ground station sends)."""
        self.stats.sent["TIMESYNC"] += 1
        tc1_ns = max(1, round((self.t_s + self.timesync_late_s) * 1e9))
        self._queue.append(codec.TimeSync(tc1_ns=tc1_ns, ts1_ns=ts1_ns))

    def hold_sends(self) -> None:
        """Nothing to batch: every call is one message, delivered at once."""

    def release_sends(self) -> None:
        """Nothing held (``hold_sends``)."""

    def sim_step(self, dt_s: float, seq: int = 0) -> None:
        """As sim_vehicle: a seq not newer than the last executed is re-ACKed, not stepped.
        ``lose_steps`` / ``lose_acks``: seqs whose first SIM_STEP / first ACK is lost;
        ``lose_step_sends``: how many of a seq's SIM_STEPs are lost."""
        self.stats.sent["SIM_STEP"] += 1
        if self.t_s >= self.step_ack_until_s:
            return  # dead: no telemetry, no ACK
        if seq in self.lose_steps:
            self.lose_steps.discard(seq)
            return
        if self.lose_step_sends.get(seq, 0) > 0:
            self.lose_step_sends[seq] -= 1
            return
        if not (seq > 0 and seq <= self.last_step_seq):
            self.t_s = round(self.t_s + dt_s, 9)
            self._physics(dt_s)
            self._telemetry()
            self.steps_executed += 1
            self.last_step_seq = max(self.last_step_seq, seq)
        if seq in self.lose_acks:
            self.lose_acks.discard(seq)
            return
        self._queue.append(
            codec.CommandAck(command=int(codec.Cmd.SIM_STEP), result=ACCEPTED, result_param2=seq)
        )

    # ---------------------------------------------------------------- the vehicle
    def _home_set(self) -> bool:
        return not self.home_never and self.t_s >= self.home_after_s

    def _home(self) -> codec.Home:
        lat, lon, alt = self.frame.to_geodetic(0.0, 0.0, 0.0)
        return codec.Home(lat_deg=lat, lon_deg=lon, alt_msl_m=alt)

    def _param(self, name: str) -> codec.ParamValue:
        names = sorted(self.params)
        return codec.ParamValue(
            name=name, value=self.params[name], index=names.index(name), count=len(names)
        )

    def _physics(self, dt_s: float) -> None:
        if self.mode_change_at_s is not None and self.t_s >= self.mode_change_at_s[0]:
            self.mode, self.mode_change_at_s = self.mode_change_at_s[1], None
        on_ground = self.p_ned_m[2] >= 0.0
        if self.mode == "LAND":
            self.p_ned_m[2] = min(0.0, self.p_ned_m[2] + 20.0 * dt_s)
            if self.p_ned_m[2] >= 0.0:
                self.armed = False  # touch-down, auto-disarm
            return
        if not self.armed:
            return
        if self.climb_to_m is not None:  # take-off: straight up at 10 m/s, then GUIDED setpoints
            self.p_ned_m[2] = max(-self.climb_to_m, self.p_ned_m[2] - 10.0 * dt_s)
            if -self.p_ned_m[2] >= self.climb_to_m:
                self.climb_to_m = None
            return
        if not on_ground and self.mode == "GUIDED":
            self.p_ned_m[:2] += self.v_cmd[:2] * dt_s
            self.p_ned_m[2] = min(0.0, self.p_ned_m[2] + self.v_cmd[2] * dt_s)

    def _telemetry(self) -> None:
        t, q = self.t_s, self._queue
        self.latest_t_s = t
        s = self.streaming
        if self.heartbeats:
            base = codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                codec.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
            )
            q.append(
                codec.Heartbeat(
                    t_s=t,
                    armed=self.armed,
                    custom_mode=codec.COPTER_MODES[self.mode],
                    base_mode=base,
                    system_status=3,
                    autopilot=3,
                    vehicle_type=2,
                )
            )
        lat, lon, alt = self.frame.to_geodetic(*self.p_ned_m)
        if t <= self.position_until_s and self._home_set():
            if codec.MsgId.GLOBAL_POSITION_INT in s:
                q.append(
                    codec.GlobalPosition(
                        t_s=t,
                        lat_deg=lat,
                        lon_deg=lon,
                        alt_msl_m=alt,
                        rel_alt_m=-float(self.p_ned_m[2]),
                        v_ned_mps=self.v_cmd.copy(),
                        heading_deg=0.0,
                    )
                )
            if codec.MsgId.GPS_RAW_INT in s:
                q.append(
                    codec.GpsFix(
                        t_s=t,
                        fix_type=self.gps_fix_type,
                        lat_deg=lat,
                        lon_deg=lon,
                        alt_msl_m=alt,
                        eph_m=1.0,
                        epv_m=1.5,
                        ground_speed_mps=0.0,
                        course_deg=0.0,
                        satellites=10,
                    )
                )
        if codec.MsgId.EXTENDED_SYS_STATE in s:
            q.append(
                codec.LandedState(
                    t_s=t,
                    landed_state=codec.MAV_LANDED_STATE_ON_GROUND
                    if self.p_ned_m[2] >= 0.0
                    else codec.MAV_LANDED_STATE_IN_AIR,
                )
            )
        if codec.MsgId.SYS_STATUS in s:
            pre = codec.MAV_SYS_STATUS_PREARM_CHECK
            ok = pre if t >= self.prearm_ok_at_s else 0
            q.append(codec.SysStatus(t_s=t, present=pre, enabled=pre, health=ok))
        if self.ekf_flags is not None and codec.MsgId.EKF_STATUS_REPORT in s:
            flags = codec.EKF_FLIGHT_READY if t >= self.ekf_ready_at_s else self.ekf_flags
            q.append(codec.EkfStatus(t_s=t, flags=flags))
        if self._home_set() and codec.MsgId.HOME_POSITION in s:
            q.append(self._home())
        if codec.MsgId.SIM_STATE in s:
            q.append(
                codec.TrueState(
                    t_s=t, lat_deg=lat, lon_deg=lon, alt_msl_m=alt, v_ned_mps=self.v_cmd.copy()
                )
            )
        if codec.MsgId.WIND in s:  # still air (as sim_vehicle's WIND stream, every step here)
            q.append(codec.TrueWind(t_s=t, wind_ned_mps=np.zeros(3)))

    def first_sent_at_s(self, kind: str) -> float:
        return self.sent_at_s[self.sent_kinds().index(kind)]

    def sent_kinds(self) -> list[str]:
        return [k for k, _ in self.sent]


class ListSink:
    """Collects what the flight sends to the recording."""

    def __init__(self) -> None:
        self.records: list = []
        self.ticks: list = []
        self.events: list[tuple[float, str]] = []
        self.plans: list[tuple[float, int]] = []  # (vehicle time, from slot) of each replan

    def on_record(self, t_s, rec, p_ned_m) -> None:
        self.records.append(rec)

    def on_tick(self, tick) -> None:
        self.ticks.append(tick)

    def on_event(self, t_s, text) -> None:
        self.events.append((t_s, text))

    def on_plan(self, t_s, from_slot, position_m, power_w) -> None:
        self.plans.append((t_s, from_slot))

    def texts(self) -> list[str]:
        return [t for _, t in self.events]


class StraightReference:
    """North at a constant speed (the shape of control.reference.Reference the trackers read)."""

    def __init__(self, n: int, dt_s: float = 0.1, speed_mps: float = 5.0):
        self.n_samples = n
        t = np.arange(n) * dt_s
        self.p_m = np.stack([speed_mps * t, np.zeros(n)], axis=1)
        self.v_mps = np.tile([speed_mps, 0.0], (n, 1))

    def state(self, k: int) -> np.ndarray:
        i = min(k, self.n_samples - 1)
        return np.concatenate([self.p_m[i], self.v_mps[i]])
