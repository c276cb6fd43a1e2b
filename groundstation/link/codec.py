"""Every MAVLink scaling in one place: wire messages <-> SI telemetry records.

Decoding takes a pymavlink message object (duck-typed: ``get_type()`` and its fields) and returns a
frozen record in SI units (deg for geodetic angles, m, m/s, s). Times are the vehicle's clock in
seconds since its boot (``t_s``); ``time_boot_ms`` and ``time_usec`` never leave this module.
The named numbers (message ids, commands, results, flags) are the dialect's own constants;
``mavlink_link`` is the module that sends and receives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

# ArduCopter flight modes (custom_mode numbers) and their names.
COPTER_MODES: dict[str, int] = {
    "STABILIZE": mavlink2.COPTER_MODE_STABILIZE,
    "GUIDED": mavlink2.COPTER_MODE_GUIDED,
    "LOITER": mavlink2.COPTER_MODE_LOITER,
    "RTL": mavlink2.COPTER_MODE_RTL,
    "LAND": mavlink2.COPTER_MODE_LAND,
    "BRAKE": mavlink2.COPTER_MODE_BRAKE,
}
COPTER_MODE_NAMES = {v: k for k, v in COPTER_MODES.items()}

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
MAV_FRAME_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED
# Velocity only: ignore position, acceleration, yaw and yaw rate (3527).
TYPE_MASK_VELOCITY_ONLY = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
MAV_LANDED_STATE_ON_GROUND = mavlink2.MAV_LANDED_STATE_ON_GROUND
MAV_LANDED_STATE_IN_AIR = mavlink2.MAV_LANDED_STATE_IN_AIR
FORCE_ARM_MAGIC = 2989  # COMPONENT_ARM_DISARM param2: arm despite failing checks (ArduPilot)
FORCE_DISARM_MAGIC = 21196  # ... disarm even in the air
SIM_STEP_COMMAND = mavlink2.MAV_CMD_USER_1  # lockstep: "advance simulated time by param1 s"


class Cmd(IntEnum):
    """MAV_CMD numbers the ground station sends."""

    NAV_LAND = mavlink2.MAV_CMD_NAV_LAND
    NAV_TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
    DO_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
    COMPONENT_ARM_DISARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    GET_HOME_POSITION = mavlink2.MAV_CMD_GET_HOME_POSITION
    SET_MESSAGE_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    REQUEST_MESSAGE = mavlink2.MAV_CMD_REQUEST_MESSAGE
    SIM_STEP = SIM_STEP_COMMAND


class AckResult(IntEnum):
    """MAV_RESULT of a COMMAND_ACK."""

    ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = mavlink2.MAV_RESULT_DENIED
    UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
    FAILED = mavlink2.MAV_RESULT_FAILED
    IN_PROGRESS = mavlink2.MAV_RESULT_IN_PROGRESS
    COMMAND_LONG_ONLY = mavlink2.MAV_RESULT_COMMAND_LONG_ONLY
    COMMAND_INT_ONLY = mavlink2.MAV_RESULT_COMMAND_INT_ONLY


ACK_RESULTS = {r.value: r.name for r in AckResult}


class MsgId(IntEnum):
    """Message ids the ground station asks the vehicle to stream (common / ardupilotmega)."""

    HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
    SYS_STATUS = mavlink2.MAVLINK_MSG_ID_SYS_STATUS
    GPS_RAW_INT = mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT
    ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
    LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    GLOBAL_POSITION_INT = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    SIM_STATE = mavlink2.MAVLINK_MSG_ID_SIM_STATE
    SIMSTATE = mavlink2.MAVLINK_MSG_ID_SIMSTATE  # ArduPilot SITL's truth
    WIND = mavlink2.MAVLINK_MSG_ID_WIND
    EKF_STATUS_REPORT = mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT
    HOME_POSITION = mavlink2.MAVLINK_MSG_ID_HOME_POSITION
    EXTENDED_SYS_STATE = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE


class DataStream(IntEnum):
    """MAV_DATA_STREAM groups for REQUEST_DATA_STREAM (the fallback; ArduPilot's grouping)."""

    ALL = mavlink2.MAV_DATA_STREAM_ALL
    EXTENDED_STATUS = mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS  # SYS_STATUS, GPS_RAW_INT, ...
    POSITION = mavlink2.MAV_DATA_STREAM_POSITION  # GLOBAL_POSITION_INT, LOCAL_POSITION_NED
    EXTRA1 = mavlink2.MAV_DATA_STREAM_EXTRA1  # ATTITUDE, SIMSTATE
    EXTRA2 = mavlink2.MAV_DATA_STREAM_EXTRA2
    EXTRA3 = mavlink2.MAV_DATA_STREAM_EXTRA3  # WIND, EKF_STATUS_REPORT, ...


# The group each stream belongs to on ArduPilot (REQUEST_DATA_STREAM fallback).
STREAM_GROUP: dict[MsgId, DataStream] = {
    MsgId.SYS_STATUS: DataStream.EXTENDED_STATUS,
    MsgId.GPS_RAW_INT: DataStream.EXTENDED_STATUS,
    MsgId.EXTENDED_SYS_STATE: DataStream.EXTENDED_STATUS,
    MsgId.GLOBAL_POSITION_INT: DataStream.POSITION,
    MsgId.LOCAL_POSITION_NED: DataStream.POSITION,
    MsgId.ATTITUDE: DataStream.EXTRA1,
    MsgId.SIMSTATE: DataStream.EXTRA1,
    MsgId.SIM_STATE: DataStream.EXTRA1,
    MsgId.WIND: DataStream.EXTRA3,
    MsgId.EKF_STATUS_REPORT: DataStream.EXTRA3,
    MsgId.HOME_POSITION: DataStream.EXTRA3,
}

# SYS_STATUS onboard_control_sensors_* bits the ground station reads.
MAV_SYS_STATUS_SENSOR_GPS = mavlink2.MAV_SYS_STATUS_SENSOR_GPS
MAV_SYS_STATUS_PREARM_CHECK = mavlink2.MAV_SYS_STATUS_PREARM_CHECK

# EKF_STATUS_REPORT flags (ardupilotmega EKF_STATUS_FLAGS).
EKF_ATTITUDE = mavlink2.EKF_ATTITUDE
EKF_VELOCITY_HORIZ = mavlink2.EKF_VELOCITY_HORIZ
EKF_VELOCITY_VERT = mavlink2.EKF_VELOCITY_VERT
EKF_POS_HORIZ_ABS = mavlink2.EKF_POS_HORIZ_ABS
EKF_POS_VERT_ABS = mavlink2.EKF_POS_VERT_ABS
EKF_CONST_POS_MODE = mavlink2.EKF_CONST_POS_MODE
EKF_UNINITIALIZED = mavlink2.EKF_UNINITIALIZED
EKF_GPS_GLITCHING = mavlink2.EKF_GPS_GLITCHING
# What "the EKF uses GPS" means for a GUIDED velocity flight: attitude, velocities and an absolute
# horizontal and vertical position, not in constant-position mode (no GPS yet), no glitch.
EKF_FLIGHT_READY = (
    EKF_ATTITUDE | EKF_VELOCITY_HORIZ | EKF_VELOCITY_VERT | EKF_POS_HORIZ_ABS | EKF_POS_VERT_ABS
)

# MAV_PARAM_TYPE: REAL32 is what every numeric parameter may be sent as (ArduPilot casts).
MAV_PARAM_TYPE_REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32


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
class Attitude:
    """ATTITUDE: roll, pitch, yaw (rad, ZYX Euler in NED), at the vehicle's ``t_s``."""

    t_s: float | None
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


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
    result_param2: int = 0  # SIM_STEP: the step's sequence number, echoed

    @property
    def result_name(self) -> str:
        return ACK_RESULTS.get(self.result, str(self.result))


@dataclass(frozen=True, kw_only=True)
class TimeSync:
    """A TIMESYNC: a reply (``tc1_ns`` != 0) carries the vehicle's clock when it answered and
    echoes our ``ts1_ns``; a request from the vehicle has ``tc1_ns`` 0."""

    tc1_ns: int
    ts1_ns: int


@dataclass(frozen=True, kw_only=True)
class StatusText:
    severity: int
    text: str


@dataclass(frozen=True, kw_only=True)
class SysStatus:
    """SYS_STATUS: which sensors are present, enabled and healthy (MAV_SYS_STATUS_SENSOR bits)."""

    t_s: float | None
    present: int
    enabled: int
    health: int

    @property
    def prearm_reported(self) -> bool:
        return bool(self.present & MAV_SYS_STATUS_PREARM_CHECK)

    @property
    def prearm_ok(self) -> bool:
        """The vehicle's own pre-arm checks pass (True if it does not report them)."""
        return not self.prearm_reported or bool(self.health & MAV_SYS_STATUS_PREARM_CHECK)


@dataclass(frozen=True, kw_only=True)
class EkfStatus:
    """EKF_STATUS_REPORT (ArduPilot): the onboard estimator's solution flags."""

    t_s: float | None
    flags: int

    @property
    def uses_gps(self) -> bool:
        f = self.flags
        return f & EKF_FLIGHT_READY == EKF_FLIGHT_READY and not f & (
            EKF_CONST_POS_MODE | EKF_UNINITIALIZED | EKF_GPS_GLITCHING
        )


@dataclass(frozen=True, kw_only=True)
class ParamValue:
    name: str
    value: float
    index: int
    count: int


Telemetry = (
    Heartbeat
    | GlobalPosition
    | LocalPosition
    | GpsFix
    | TrueState
    | TrueWind
    | Attitude
    | Home
    | LandedState
    | CommandAck
    | StatusText
    | SysStatus
    | EkfStatus
    | ParamValue
    | TimeSync
)

BOOT_MS_WRAP = 1 << 32  # time_boot_ms is a uint32: it wraps after 49.7 days


def unwrap_boot_ms(raw_ms: int, previous_s: float | None) -> float:
    """``time_boot_ms`` -> seconds since boot, continuous across the uint32 wrap-around: the
    result is the value congruent to ``raw_ms`` (mod 2^32 ms) nearest to ``previous_s``."""
    if previous_s is None:
        return raw_ms * 1e-3
    prev_ms = round(previous_s * 1e3)
    wraps = (prev_ms - raw_ms + BOOT_MS_WRAP // 2) // BOOT_MS_WRAP
    return (raw_ms + max(wraps, 0) * BOOT_MS_WRAP) * 1e-3


def _opt(value: int, invalid: int, scale: float) -> float | None:
    return None if value == invalid else value * scale


def decode(msg, latest_t_s: float | None, *, boot_s: float | None = None) -> Telemetry | None:
    """A pymavlink message -> an SI record, or None for messages the ground station does not use.

    ``latest_t_s`` stamps messages without a time of their own; ``boot_s`` is this message's
    ``time_boot_ms`` already unwrapped (``unwrap_boot_ms``), else ``time_boot_ms`` as sent.
    One dictionary look-up picks the decoder (every telemetry message passes here)."""
    kind = msg.get_type()
    if boot_s is None and hasattr(msg, "time_boot_ms"):
        boot_s = msg.time_boot_ms * 1e-3
    f = _DECODERS.get(kind)
    return None if f is None else f(msg, latest_t_s, boot_s)


def _decode_heartbeat(msg, latest_t_s, boot_s):
    return Heartbeat(
        t_s=latest_t_s,
        armed=bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
        custom_mode=int(msg.custom_mode),
        base_mode=int(msg.base_mode),
        system_status=int(msg.system_status),
        autopilot=int(msg.autopilot),
        vehicle_type=int(msg.type),
    )


def _decode_global_position_int(msg, latest_t_s, boot_s):
    return GlobalPosition(
        t_s=boot_s,
        lat_deg=msg.lat * 1e-7,
        lon_deg=msg.lon * 1e-7,
        alt_msl_m=msg.alt * 1e-3,
        rel_alt_m=msg.relative_alt * 1e-3,
        v_ned_mps=np.array([msg.vx, msg.vy, msg.vz], float) * 1e-2,
        heading_deg=msg.hdg * 1e-2 if msg.hdg != 65535 else math.nan,
    )


def _decode_local_position_ned(msg, latest_t_s, boot_s):
    return LocalPosition(
        t_s=boot_s,
        p_ned_m=np.array([msg.x, msg.y, msg.z], float),
        v_ned_mps=np.array([msg.vx, msg.vy, msg.vz], float),
    )


def _decode_gps_raw_int(msg, latest_t_s, boot_s):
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


def _decode_sim_state(msg, latest_t_s, boot_s):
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


def _decode_simstate(msg, latest_t_s, boot_s):
    # ArduPilot SITL's truth: lat/lng in degE7, no altitude and no velocity (NaN here; the
    # flight loop takes the altitude from GLOBAL_POSITION_INT).
    return TrueState(
        t_s=latest_t_s,
        lat_deg=msg.lat * 1e-7,
        lon_deg=msg.lng * 1e-7,
        alt_msl_m=math.nan,
        v_ned_mps=np.full(3, math.nan),
    )


def _decode_sys_status(msg, latest_t_s, boot_s):
    return SysStatus(
        t_s=latest_t_s,
        present=int(msg.onboard_control_sensors_present),
        enabled=int(msg.onboard_control_sensors_enabled),
        health=int(msg.onboard_control_sensors_health),
    )


def _decode_ekf_status_report(msg, latest_t_s, boot_s):
    return EkfStatus(t_s=latest_t_s, flags=int(msg.flags))


def _decode_param_value(msg, latest_t_s, boot_s):
    name = msg.param_id
    if isinstance(name, bytes):
        name = name.decode("ascii", "replace")
    return ParamValue(
        name=name.rstrip("\x00"),
        value=float(msg.param_value),
        index=int(msg.param_index),
        count=int(msg.param_count),
    )


def _decode_wind(msg, latest_t_s, boot_s):
    # direction: where the wind comes FROM, deg; the air moves towards direction + 180.
    towards = math.radians(msg.direction + 180.0)
    return TrueWind(
        t_s=latest_t_s,
        wind_ned_mps=np.array(
            [msg.speed * math.cos(towards), msg.speed * math.sin(towards), -msg.speed_z]
        ),
    )


def _decode_attitude(msg, latest_t_s, boot_s):
    return Attitude(
        t_s=latest_t_s, roll_rad=float(msg.roll), pitch_rad=float(msg.pitch), yaw_rad=float(msg.yaw)
    )


def _decode_home_position(msg, latest_t_s, boot_s):
    return Home(
        lat_deg=msg.latitude * 1e-7, lon_deg=msg.longitude * 1e-7, alt_msl_m=msg.altitude * 1e-3
    )


def _decode_extended_sys_state(msg, latest_t_s, boot_s):
    return LandedState(t_s=latest_t_s, landed_state=int(msg.landed_state))


def _decode_command_ack(msg, latest_t_s, boot_s):
    return CommandAck(
        command=int(msg.command),
        result=int(msg.result),
        result_param2=int(getattr(msg, "result_param2", 0) or 0),
    )


def _decode_statustext(msg, latest_t_s, boot_s):
    return StatusText(severity=int(msg.severity), text=str(msg.text))


def _decode_timesync(msg, latest_t_s, boot_s):
    return TimeSync(tc1_ns=int(msg.tc1), ts1_ns=int(msg.ts1))


_DECODERS = {
    "HEARTBEAT": _decode_heartbeat,
    "GLOBAL_POSITION_INT": _decode_global_position_int,
    "LOCAL_POSITION_NED": _decode_local_position_ned,
    "GPS_RAW_INT": _decode_gps_raw_int,
    "SIM_STATE": _decode_sim_state,
    "SIMSTATE": _decode_simstate,
    "SYS_STATUS": _decode_sys_status,
    "EKF_STATUS_REPORT": _decode_ekf_status_report,
    "PARAM_VALUE": _decode_param_value,
    "WIND": _decode_wind,
    "ATTITUDE": _decode_attitude,
    "HOME_POSITION": _decode_home_position,
    "EXTENDED_SYS_STATE": _decode_extended_sys_state,
    "COMMAND_ACK": _decode_command_ack,
    "STATUSTEXT": _decode_statustext,
    "TIMESYNC": _decode_timesync,
}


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
