"""Decoding SET_POSITION_TARGET_LOCAL_NED the way ArduCopter's GUIDED mode does. Pure.

type_mask bits: 0-2 position, 3-5 velocity, 6-8 acceleration, 9 FORCE_SET, 10 yaw, 11 yaw rate.
Any ignore bit in a group ignores the whole group. Frames: LOCAL_NED 1, LOCAL_OFFSET_NED 7,
BODY_NED 8, BODY_OFFSET_NED 9; in 8 and 9 the horizontal vectors are rotated by the vehicle yaw and
positions in 7, 8, 9 are offsets from the current position. z is down (NED) throughout.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from sim_vehicle.dynamics import Vec3

FRAME_LOCAL_NED = 1
FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_NED = 8
FRAME_BODY_OFFSET_NED = 9
SUPPORTED_FRAMES = (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED)

POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
FORCE_SET = 1 << 9
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11

ABSURD_VELOCITY_MPS = 1000.0
ABSURD_POSITION_M = 1.0e6
ABSURD_YAW_RATE_RADPS = 100.0


class SetpointKind(enum.Enum):
    VELOCITY = "velocity"
    POSITION = "position"
    POSVEL = "position+velocity"
    IGNORED = "ignored"  # no effect at all (e.g. force with acceleration)
    HOLD = "hold"  # invalid: stop and hold


@dataclass(frozen=True, kw_only=True)
class SetpointRequest:
    """The fields of a SET_POSITION_TARGET_LOCAL_NED message (SI, NED)."""

    frame: int
    type_mask: int
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    vz_mps: float = 0.0
    afx_mps2: float = 0.0
    afy_mps2: float = 0.0
    afz_mps2: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0

    @classmethod
    def from_message(cls, msg) -> SetpointRequest:
        """From a SET_POSITION_TARGET_LOCAL_NED (pymavlink's message: its fields are SI, NED)."""
        return cls(
            frame=msg.coordinate_frame,
            type_mask=msg.type_mask,
            x_m=msg.x,
            y_m=msg.y,
            z_m=msg.z,
            vx_mps=msg.vx,
            vy_mps=msg.vy,
            vz_mps=msg.vz,
            afx_mps2=msg.afx,
            afy_mps2=msg.afy,
            afz_mps2=msg.afz,
            yaw_rad=msg.yaw,
            yaw_rate_radps=msg.yaw_rate,
        )


@dataclass(frozen=True, kw_only=True)
class GuidedSetpoint:
    """A decoded target in local NED (from home): what GUIDED should fly.

    p_ned_m / v_ned_mps are None when not part of the target. yaw_rad absolute heading or None;
    yaw_rate_radps or None. reason explains HOLD / IGNORED.
    """

    kind: SetpointKind
    p_ned_m: Vec3 | None = None
    v_ned_mps: Vec3 | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None
    reason: str = ""


def _rot_body_to_ned(x: float, y: float, yaw_rad: float) -> tuple[float, float]:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * x - s * y, s * x + c * y


def _finite_below(values: tuple[float, ...], limit: float) -> bool:
    return all(math.isfinite(v) and abs(v) <= limit for v in values)


def decode_setpoint(req: SetpointRequest, *, p_ned_m: Vec3, yaw_rad: float) -> GuidedSetpoint:
    """Turn a request into a GuidedSetpoint given the vehicle's current position and yaw."""
    if req.frame not in SUPPORTED_FRAMES:
        return GuidedSetpoint(
            kind=SetpointKind.HOLD, reason=f"frame {req.frame} not supported (1, 7, 8, 9)"
        )
    m = int(req.type_mask)
    pos_ignore = bool(m & POS_IGNORE)
    vel_ignore = bool(m & VEL_IGNORE)
    acc_ignore = bool(m & ACC_IGNORE)
    if (m & FORCE_SET) and not acc_ignore:
        return GuidedSetpoint(kind=SetpointKind.IGNORED, reason="force setpoints not supported")
    body = req.frame in (FRAME_BODY_NED, FRAME_BODY_OFFSET_NED)
    offset = req.frame != FRAME_LOCAL_NED

    p = v = None
    if not pos_ignore:
        vals = (req.x_m, req.y_m, req.z_m)
        if not _finite_below(vals, ABSURD_POSITION_M):
            return GuidedSetpoint(kind=SetpointKind.HOLD, reason=f"bad position {vals}")
        x, y = (req.x_m, req.y_m)
        if body:
            x, y = _rot_body_to_ned(x, y, yaw_rad)
        p = (float(x), float(y), float(req.z_m))
        if offset:
            p = (p[0] + float(p_ned_m[0]), p[1] + float(p_ned_m[1]), p[2] + float(p_ned_m[2]))
    if not vel_ignore:
        vals = (req.vx_mps, req.vy_mps, req.vz_mps)
        if not _finite_below(vals, ABSURD_VELOCITY_MPS):
            return GuidedSetpoint(kind=SetpointKind.HOLD, reason=f"bad velocity {vals}")
        vx, vy = req.vx_mps, req.vy_mps
        if body:
            vx, vy = _rot_body_to_ned(vx, vy, yaw_rad)
        v = (float(vx), float(vy), float(req.vz_mps))

    yaw = yaw_rate = None
    if not (m & YAW_IGNORE):
        if not _finite_below((req.yaw_rad,), 4.0 * math.pi):
            return GuidedSetpoint(kind=SetpointKind.HOLD, reason=f"bad yaw {req.yaw_rad}")
        yaw = req.yaw_rad + (yaw_rad if body else 0.0)
    if not (m & YAW_RATE_IGNORE):
        if not _finite_below((req.yaw_rate_radps,), ABSURD_YAW_RATE_RADPS):
            return GuidedSetpoint(
                kind=SetpointKind.HOLD, reason=f"bad yaw rate {req.yaw_rate_radps}"
            )
        yaw_rate = req.yaw_rate_radps

    if p is not None and v is not None:
        kind = SetpointKind.POSVEL
    elif v is not None:
        kind = SetpointKind.VELOCITY
    elif p is not None and acc_ignore:
        kind = SetpointKind.POSITION
    elif p is None and v is None and not acc_ignore:
        return GuidedSetpoint(
            kind=SetpointKind.HOLD, reason="acceleration-only setpoints not supported"
        )
    else:
        return GuidedSetpoint(kind=SetpointKind.HOLD, reason=f"type_mask {m} has no target")
    return GuidedSetpoint(kind=kind, p_ned_m=p, v_ned_mps=v, yaw_rad=yaw, yaw_rate_radps=yaw_rate)
