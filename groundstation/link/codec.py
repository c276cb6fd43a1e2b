"""Every MAVLink scaling in one place: wire messages <-> SI telemetry records.

Decoding takes a pymavlink message object (duck-typed: ``get_type()`` and its fields) and returns a
frozen record in SI units (deg for geodetic angles, m, m/s, s). Times are the vehicle's clock in
seconds since its boot (``t_s``); ``time_boot_ms`` and ``time_usec`` never leave this module.
This module does not import pymavlink: ``mavlink_link`` is the only importer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# ArduCopter flight modes (custom_mode numbers) and their names.
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "LAND": 9,
    "BRAKE": 17,
}
COPTER_MODE_NAMES = {v: k for k, v in COPTER_MODES.items()}

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_FRAME_LOCAL_NED = 1
# Velocity only: ignore position (bits 0-2), acceleration (6-8), yaw (10) and yaw rate (11).
TYPE_MASK_VELOCITY_ONLY = 0b1101_1100_0111  # 3527
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
SIM_STEP_COMMAND = 31010  # MAV_CMD_USER_1: lockstep "advance simulated time by param1 seconds"

ACK_RESULTS = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}


@dataclass(frozen=True, kw_only=True)
class Heartbeat:
    t_s: float | None  # heartbeats carry no time: the receiver's latest vehicle time
    armed: bool
    custom_mode: int
    base_mode: int
    system_status: int
    autopilot: int
    vehicle_type: int

    @property
    def mode_name(self) -> str:
        return COPTER_MODE_NAMES.get(self.custom_mode, f"MODE{self.custom_mode}")


@dataclass(frozen=True, kw_only=True)
class GlobalPosition:
    t_s: float
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    rel_alt_m: float
    v_ned_mps: np.ndarray
    heading_deg: float


@dataclass(frozen=True, kw_only=True)
class LocalPosition:
    t_s: float
    p_ned_m: np.ndarray  # relative to the vehicle's home / EKF origin
    v_ned_mps: np.ndarray


@dataclass(frozen=True, kw_only=True)
class GpsFix:
    t_s: float  # the fix's sample time
    fix_type: int
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    eph_m: float | None
    epv_m: float | None
    ground_speed_mps: float | None
    course_deg: float | None
    satellites: int | None

    @property
    def v_ned_mps(self) -> np.ndarray | None:
        """Horizontal velocity from speed and course (GPS_RAW_INT has no vertical velocity)."""
        if self.ground_speed_mps is None or self.course_deg is None:
            return None
        c = math.radians(self.course_deg)
        return np.array([self.ground_speed_mps * math.cos(c), self.ground_speed_mps * math.sin(c)])


@dataclass(frozen=True, kw_only=True)
class TrueState:
    """SIM_STATE: the simulator's truth, for metrics only (never for control)."""

    t_s: (
        float | None
    )  # SIM_STATE carries no time: stamped by the receiver with the latest vehicle time
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    v_ned_mps: np.ndarray


@dataclass(frozen=True, kw_only=True)
class TrueWind:
    t_s: float | None
    wind_ned_mps: np.ndarray  # the velocity of the air (towards), NED


@dataclass(frozen=True, kw_only=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_msl_m: float


@dataclass(frozen=True, kw_only=True)
class LandedState:
    t_s: float | None
    landed_state: int

    @property
    def on_ground(self) -> bool:
        return self.landed_state == MAV_LANDED_STATE_ON_GROUND


@dataclass(frozen=True, kw_only=True)
class CommandAck:
    command: int
    result: int

    @property
    def result_name(self) -> str:
        return ACK_RESULTS.get(self.result, str(self.result))


@dataclass(frozen=True, kw_only=True)
class StatusText:
    severity: int
    text: str


Telemetry = (
    Heartbeat
    | GlobalPosition
    | LocalPosition
    | GpsFix
    | TrueState
    | TrueWind
    | Home
    | LandedState
    | CommandAck
    | StatusText
)


def _opt(value: int, invalid: int, scale: float) -> float | None:
    return None if value == invalid else value * scale


def decode(msg, latest_t_s: float | None) -> Telemetry | None:
    """A pymavlink message -> an SI record, or None for messages the ground station does not use."""
    kind = msg.get_type()
    if kind == "HEARTBEAT":
        return Heartbeat(
            t_s=latest_t_s,
            armed=bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
            custom_mode=int(msg.custom_mode),
            base_mode=int(msg.base_mode),
            system_status=int(msg.system_status),
            autopilot=int(msg.autopilot),
            vehicle_type=int(msg.type),
        )
    if kind == "GLOBAL_POSITION_INT":
        return GlobalPosition(
            t_s=msg.time_boot_ms * 1e-3,
            lat_deg=msg.lat * 1e-7,
            lon_deg=msg.lon * 1e-7,
            alt_msl_m=msg.alt * 1e-3,
            rel_alt_m=msg.relative_alt * 1e-3,
            v_ned_mps=np.array([msg.vx, msg.vy, msg.vz], float) * 1e-2,
            heading_deg=msg.hdg * 1e-2 if msg.hdg != 65535 else math.nan,
        )
    if kind == "LOCAL_POSITION_NED":
        return LocalPosition(
            t_s=msg.time_boot_ms * 1e-3,
            p_ned_m=np.array([msg.x, msg.y, msg.z], float),
            v_ned_mps=np.array([msg.vx, msg.vy, msg.vz], float),
        )
    if kind == "GPS_RAW_INT":
        return GpsFix(
            t_s=msg.time_usec * 1e-6,
            fix_type=int(msg.fix_type),
            lat_deg=msg.lat * 1e-7,
            lon_deg=msg.lon * 1e-7,
            alt_msl_m=msg.alt * 1e-3,
            eph_m=_opt(msg.eph, 65535, 1e-2),
            epv_m=_opt(msg.epv, 65535, 1e-2),
            ground_speed_mps=_opt(msg.vel, 65535, 1e-2),
            course_deg=_opt(msg.cog, 65535, 1e-2),
            satellites=None if msg.satellites_visible == 255 else int(msg.satellites_visible),
        )
    if kind == "SIM_STATE":
        lat, lon = msg.lat, msg.lon
        if getattr(msg, "lat_int", 0) or getattr(msg, "lon_int", 0):
            lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        return TrueState(
            t_s=latest_t_s,
            lat_deg=float(lat),
            lon_deg=float(lon),
            alt_msl_m=float(msg.alt),
            v_ned_mps=np.array([msg.vn, msg.ve, msg.vd], float),
        )
    if kind == "WIND":
        # direction: where the wind comes FROM, deg; the air moves towards direction + 180.
        towards = math.radians(msg.direction + 180.0)
        return TrueWind(
            t_s=latest_t_s,
            wind_ned_mps=np.array(
                [msg.speed * math.cos(towards), msg.speed * math.sin(towards), -msg.speed_z]
            ),
        )
    if kind == "HOME_POSITION":
        return Home(
            lat_deg=msg.latitude * 1e-7, lon_deg=msg.longitude * 1e-7, alt_msl_m=msg.altitude * 1e-3
        )
    if kind == "EXTENDED_SYS_STATE":
        return LandedState(t_s=latest_t_s, landed_state=int(msg.landed_state))
    if kind == "COMMAND_ACK":
        return CommandAck(command=int(msg.command), result=int(msg.result))
    if kind == "STATUSTEXT":
        return StatusText(severity=int(msg.severity), text=str(msg.text))
    return None


def velocity_setpoint_fields(t_s: float, v_ned_mps) -> dict:
    """SET_POSITION_TARGET_LOCAL_NED fields for a velocity-only setpoint in LOCAL_NED."""
    vn, ve, vd = (float(x) for x in v_ned_mps)
    return dict(
        time_boot_ms=int(round(max(t_s, 0.0) * 1e3)) & 0xFFFFFFFF,
        coordinate_frame=MAV_FRAME_LOCAL_NED,
        type_mask=TYPE_MASK_VELOCITY_ONLY,
        x=0.0,
        y=0.0,
        z=0.0,
        vx=vn,
        vy=ve,
        vz=vd,
        afx=0.0,
        afy=0.0,
        afz=0.0,
        yaw=0.0,
        yaw_rate=0.0,
    )
