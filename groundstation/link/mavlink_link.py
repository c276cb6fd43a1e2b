"""The ground station's MAVLink 2 link: the only module that imports pymavlink.

A thin adapter over ``pymavlink.mavutil``: it sends commands and setpoints, and turns whatever arrives
into SI records (``codec.decode``), tracking the vehicle's clock (the latest ``time_boot_ms``) and
the link's statistics. Waiting, sequencing and failsafes belong to the flight loop, not here.

Addresses are pymavlink's: ``udpin:127.0.0.1:0`` (listen on an ephemeral port: the vehicle sends to
us), ``udpin:0.0.0.0:14550`` (a vehicle or MAVProxy sending to the usual GCS port),
``udpout:HOST:PORT``, ``tcp:HOST:PORT`` (ArduPilot SITL's 5760).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2 framing; must precede the pymavlink import

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from . import codec  # noqa: E402
from .stats import LinkStats  # noqa: E402

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190


class LinkError(OSError):
    """The link cannot be opened (bad address, port in use, ...)."""


class MavlinkLink:
    """One MAVLink 2 connection to one vehicle (the first autopilot whose heartbeat we hear)."""

    def __init__(self, address: str, *, vehicle_sysid: int | None = None):
        try:
            self._conn = mavutil.mavlink_connection(
                address,
                source_system=GCS_SYSTEM_ID,
                source_component=GCS_COMPONENT_ID,
                dialect="ardupilotmega",
                autoreconnect=True,
            )
        except (OSError, ValueError) as e:
            raise LinkError(f"--connect {address!r}: cannot open the link ({e})") from None
        self.address = address
        self.vehicle_sysid = vehicle_sysid
        self.vehicle_compid = 1
        self.latest_t_s: float | None = None
        self.stats = LinkStats()
        self.last_heartbeat_wall_s: float | None = None

    # ---------------------------------------------------------------- receive
    @property
    def local_port(self) -> int | None:
        port = getattr(self._conn, "port", None)
        try:
            return int(port.getsockname()[1])
        except (AttributeError, OSError):
            return None

    def poll(self, timeout_s: float = 0.0) -> list[codec.Telemetry]:
        """Everything that has arrived, decoded; waits up to ``timeout_s`` for the first message."""
        out: list[codec.Telemetry] = []
        deadline = time.monotonic() + timeout_s
        while True:
            msg = self._conn.recv_match(blocking=False)
            if msg is None:
                if out or time.monotonic() >= deadline:
                    return out
                self._conn.select(min(0.005, max(deadline - time.monotonic(), 0.0)))
                continue
            rec = self._accept(msg)
            if rec is not None:
                out.append(rec)

    def _accept(self, msg) -> codec.Telemetry | None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.stats.bad_frames += 1
            return None
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT" and self.vehicle_sysid is None:
            if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
                return None  # another ground station
            self.vehicle_sysid, self.vehicle_compid = src, msg.get_srcComponent()
        if src != self.vehicle_sysid:
            return None
        self.stats.received[kind] += 1
        self.stats.received_ids[msg.get_msgId()] += 1
        self.stats.lost = int(getattr(self._conn, "mav_loss", 0))
        t_boot_ms = getattr(msg, "time_boot_ms", None)
        boot_s = None
        if t_boot_ms is not None:
            boot_s = codec.unwrap_boot_ms(int(t_boot_ms), self.latest_t_s)
            self.latest_t_s = boot_s
        if kind == "HEARTBEAT":
            if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
                return None
            self.last_heartbeat_wall_s = time.monotonic()
        return codec.decode(msg, self.latest_t_s, boot_s=boot_s)

    # ---------------------------------------------------------------- send
    def _target(self) -> tuple[int, int]:
        return (self.vehicle_sysid or 1, self.vehicle_compid or 1)

    def send_heartbeat(self) -> None:
        self._conn.mav.heartbeat_send(
            mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE
        )
        self.stats.sent["HEARTBEAT"] += 1

    def command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self._conn.mav.command_long_send(*self._target(), command, confirmation, *p)
        self.stats.sent["COMMAND_LONG"] += 1

    def request_message_interval(self, msg_id: int, interval_s: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``msg_id`` every ``interval_s`` (-1 stops it)."""
        interval_us = -1.0 if interval_s < 0 else interval_s * 1e6
        self.command_long(codec.Cmd.SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def request_data_stream(self, stream_id: int, rate_hz: float) -> None:
        """REQUEST_DATA_STREAM (what MAVProxy's --streamrate sends): a whole group at a rate;
        ``rate_hz`` 0 stops the group."""
        on = rate_hz > 0
        self._conn.mav.request_data_stream_send(
            *self._target(), stream_id, max(1, round(rate_hz)) if on else 0, 1 if on else 0
        )
        self.stats.sent["REQUEST_DATA_STREAM"] += 1

    def request_home(self) -> None:
        self.command_long(codec.Cmd.GET_HOME_POSITION)

    def param_read(self, name: str) -> None:
        self._conn.mav.param_request_read_send(*self._target(), name.encode("ascii"), -1)
        self.stats.sent["PARAM_REQUEST_READ"] += 1

    def param_set(self, name: str, value: float) -> None:
        self._conn.mav.param_set_send(
            *self._target(), name.encode("ascii"), float(value), codec.MAV_PARAM_TYPE_REAL32
        )
        self.stats.sent["PARAM_SET"] += 1

    def set_mode(self, name: str) -> None:
        """DO_SET_MODE with ArduCopter's custom mode number."""
        self.command_long(
            codec.Cmd.DO_SET_MODE,
            codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            codec.COPTER_MODES[name],
        )

    def arm(self, arm: bool = True, *, force: bool = False) -> None:
        magic = (codec.FORCE_ARM_MAGIC if arm else codec.FORCE_DISARM_MAGIC) if force else 0
        self.command_long(codec.Cmd.COMPONENT_ARM_DISARM, 1 if arm else 0, magic)

    def takeoff(self, altitude_m: float) -> None:
        self.command_long(codec.Cmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m)

    def land(self) -> None:
        self.command_long(codec.Cmd.NAV_LAND)

    def sim_step(self, dt_s: float, seq: int = 0) -> None:
        """Lockstep only: ask the simulated vehicle to advance its clock by ``dt_s``. ``seq``
        (param2, >= 1) numbers the step: a repeat of the last one executed is re-ACKed (seq in
        COMMAND_ACK.result_param2) without stepping again, so a lost ACK can be retried."""
        self.command_long(codec.SIM_STEP_COMMAND, dt_s, seq)

    def send_timesync(self, ts1_ns: int) -> None:
        """A TIMESYNC request (tc1 = 0): the vehicle answers with its clock and echoes ts1."""
        self._conn.mav.timesync_send(0, int(ts1_ns))
        self.stats.sent["TIMESYNC"] += 1

    def send_velocity(self, t_s: float, v_ned_mps) -> None:
        """A velocity-only SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED frame, yaw ignored)."""
        self._conn.mav.set_position_target_local_ned_send(
            target_system=self._target()[0],
            target_component=self._target()[1],
            **codec.velocity_setpoint_fields(t_s, v_ned_mps),
        )
        self.stats.sent["SET_POSITION_TARGET_LOCAL_NED"] += 1

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass
