"""PX4's wire conventions the ground station needs, from pymavlink's own tables, and the listener
for PX4 SITL's simulated truth.

- Custom modes: ``custom_mode = main_mode << 16 | sub_mode << 24`` (PX4's px4_custom_mode.h);
  the encodings are pymavlink's ``mavutil.px4_map`` and the names its ``interpret_px4_mode``
  ("OFFBOARD", "LOITER" for AUTO.LOITER (Hold), "TAKEOFF", "LAND", "POSCTL", ...).
- Truth: PX4's SIH simulator sends HIL_STATE_QUATERNION (position, velocity) to udp
  127.0.0.1:19410+N on its display link (../shared/px4-sitl/README.md), the only place its truth
  leaves the process; ``TruthListener`` receives it as ``codec.TrueState`` records.
"""

from __future__ import annotations

import os
import socket

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from . import codec  # noqa: E402

MAV_AUTOPILOT_PX4 = mavlink2.MAV_AUTOPILOT_PX4
SIH_DISPLAY_PORT_BASE = 19410  # + instance N; instance N has MAV_SYS_ID = N + 1
MAIN_MODE_OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
# What PX4's API link streams unasked at 10 Hz or more that the ground station never reads
# (../shared/px4-sitl/README.md, item 3): stopped at connect, before anything else.
UNUSED_FAST_STREAMS = tuple(
    getattr(mavlink2, f"MAVLINK_MSG_ID_{name}")
    for name in (
        "ATTITUDE",
        "ATTITUDE_QUATERNION",
        "HIGHRES_IMU",
        "LOCAL_POSITION_NED",
        "ODOMETRY",
        "ALTITUDE",
        "ATTITUDE_TARGET",
        "DISTANCE_SENSOR",
        "POSITION_TARGET_LOCAL_NED",
        "SERVO_OUTPUT_RAW",
        "VFR_HUD",
    )
)


def mode_name(custom_mode: int) -> str:
    """PX4's name of a heartbeat's custom mode (pymavlink's ``interpret_px4_mode``)."""
    return mavutil.interpret_px4_mode(0, int(custom_mode))


def mode_numbers(name: str) -> tuple[int, int]:
    """(main mode, sub mode) of a PX4 mode name (pymavlink's ``px4_map``), for
    MAV_CMD_DO_SET_MODE's param2 and param3."""
    _, main, sub = mavutil.px4_map[name]
    return int(main), int(sub)


def custom_mode(name: str) -> int:
    """The heartbeat's custom_mode of a PX4 mode name."""
    main, sub = mode_numbers(name)
    return main << 16 | sub << 24


def truth_port(vehicle_sysid: int) -> int:
    """The SIH display port of the PX4 SITL instance whose MAV_SYS_ID is ``vehicle_sysid``."""
    return SIH_DISPLAY_PORT_BASE + max(int(vehicle_sysid) - 1, 0)


def decode_truth(msg) -> codec.TrueState | None:
    """HIL_STATE_QUATERNION (degE7, mm, cm/s) -> the simulator's truth in SI."""
    if msg.get_type() != "HIL_STATE_QUATERNION":
        return None
    return codec.TrueState(
        t_s=None,
        lat_deg=msg.lat * 1e-7,
        lon_deg=msg.lon * 1e-7,
        alt_msl_m=msg.alt * 1e-3,
        v_ned_mps=np.array([msg.vx, msg.vy, msg.vz], float) * 1e-2,
    )


class TruthListener:
    """Listens on ``127.0.0.1:port`` for PX4 SIH's display link; ``poll()`` returns the truth
    records that arrived (never blocks). Sends nothing: the display link sends from boot on."""

    def __init__(self, port: int, host: str = "127.0.0.1"):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(None)
        self.received = 0

    def poll(self) -> list[codec.TrueState]:
        out: list[codec.TrueState] = []
        while True:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a bad datagram is not the flight's end
                msgs = []
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
            for m in msgs:
                rec = decode_truth(m)
                if rec is not None:
                    self.received += 1
                    out.append(rec)

    def close(self) -> None:
        self.sock.close()
