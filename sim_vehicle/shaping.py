"""ArduCopter's shaping of horizontal velocity commands (pure), behind SIM_GUID_SHAPE.

ArduCopter hands every horizontal velocity command to AC_PosControl, which moves a target
velocity towards it with a square-root controller of gain PSC_JERK_XY / WPNAV_ACCEL, the
acceleration limited to WPNAV_ACCEL and its rate to PSC_JERK_XY (shape_vel_accel_xy in
libraries/AP_Math/control.cpp). The vehicle then tracks the target. Identified against ArduPilot
SITL in docs/vehicle.md; the ground station's model of the same law is
groundstation/control/arducopter.py (kept separate: the two packages do not import each other).
"""

from __future__ import annotations

import math
from typing import NamedTuple


class ShapedVelocity(NamedTuple):
    """The shaper's state: the target velocity (north, east; m/s) and its acceleration (m/s^2)."""

    v_ne_mps: tuple[float, float] = (0.0, 0.0)
    a_ne_mps2: tuple[float, float] = (0.0, 0.0)


def _sqrt_shaped(error: float, gain_per_s: float, limit: float, dt_s: float) -> float:
    linear = limit / gain_per_s**2
    if error > linear:
        out = math.sqrt(2.0 * limit * (error - 0.5 * linear))
    else:
        out = error * gain_per_s
    return min(out, error / dt_s)


def _limit2(x0: float, x1: float, radius: float) -> tuple[float, float]:
    n = math.hypot(x0, x1)
    if n > radius:
        k = radius / n
        return x0 * k, x1 * k
    return x0, x1


def shape_horizontal(
    shaped: ShapedVelocity,
    v_cmd_ne_mps: tuple[float, float],
    accel_max_mps2: float,
    jerk_max_mps3: float,
    dt_s: float,
) -> ShapedVelocity:
    """One step of dt_s: the target velocity moved towards the command (north, east; m/s)."""
    (vt0, vt1), (at0, at1) = shaped
    e0, e1 = v_cmd_ne_mps[0] - vt0, v_cmd_ne_mps[1] - vt1
    n = math.hypot(e0, e1)
    d0 = d1 = 0.0
    if n > 0.0:
        k = _sqrt_shaped(n, jerk_max_mps3 / accel_max_mps2, jerk_max_mps3, dt_s) / n
        d0, d1 = e0 * k, e1 * k
    d0, d1 = _limit2(d0, d1, accel_max_mps2)
    x0, x1 = _limit2(d0 - at0, d1 - at1, jerk_max_mps3 * dt_s)
    a0, a1 = at0 + x0, at1 + x1
    return ShapedVelocity((vt0 + a0 * dt_s, vt1 + a1 * dt_s), (a0, a1))
