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


def hold_at_limit(
    prev: ShapedVelocity,
    new: ShapedVelocity,
    p_target_ne_m: tuple[float, float],
    p_ne_m: tuple[float, float],
    v_ne_mps: tuple[float, float],
    limit_ne: tuple[float, float],
    kp_pos_per_s: float,
    dt_s: float,
    error_max_m: float = math.inf,
) -> tuple[ShapedVelocity, tuple[float, float]]:
    """ArduCopter's GUIDED velocity control keeps a position target moving with the shaped
    velocity, and while the vehicle is at its tilt limit neither moves further where that would
    grow the error along the limit (update_pos_vel_accel_xy / update_vel_accel_xy in
    libraries/AP_Math/control.cpp, called by AC_PosControl::input_vel_accel_NE).

    prev / new: the shaper's state before and after this step (`shape_horizontal`);
    p_target_ne_m: the position target; p_ne_m, v_ne_mps: the vehicle's; limit_ne: the limited
    acceleration demand (zeros when not limited). Returns the shaper's state (its velocity held
    where limited) and the new position target; the velocity target the loop follows is
    v + kp_pos_per_s (p_target - p). The target stays within error_max_m of the vehicle (AC_P_2D
    limits its error and moves the target back, libraries/AC_PID/AC_P_2D.cpp)."""
    (vt0, vt1), (at0, at1) = prev
    l0, l1 = limit_ne
    limited = l0 != 0.0 or l1 != 0.0
    pe0, pe1 = p_target_ne_m[0] - p_ne_m[0], p_target_ne_m[1] - p_ne_m[1]
    dp0, dp1 = vt0 * dt_s + 0.5 * at0 * dt_s * dt_s, vt1 * dt_s + 0.5 * at1 * dt_s * dt_s
    if limited and dp0 * l0 + dp1 * l1 > 0.0 and pe0 * l0 + pe1 * l1 > 0.0:
        dp0 = dp1 = 0.0
    ve0 = vt0 + kp_pos_per_s * pe0 - v_ne_mps[0]
    ve1 = vt1 + kp_pos_per_s * pe1 - v_ne_mps[1]
    (nv0, nv1), a = new
    dv0, dv1 = nv0 - vt0, nv1 - vt1
    if (
        limited
        and dv0 * l0 + dv1 * l1 > 0.0
        and ve0 * l0 + ve1 * l1 > 0.0
        and vt0 * l0 + vt1 * l1 >= 0.0
    ):
        nv0, nv1 = vt0, vt1
    pe0, pe1 = pe0 + dp0, pe1 + dp1
    n = math.hypot(pe0, pe1)
    if n > error_max_m:
        pe0, pe1 = pe0 * error_max_m / n, pe1 * error_max_m / n
    return ShapedVelocity((nv0, nv1), a), (p_ne_m[0] + pe0, p_ne_m[1] + pe1)


def position_error_max_m(speed_max_mps: float, accel_max_mps2: float, kp_per_s: float) -> float:
    """The largest position error of ArduCopter's horizontal position P controller: the error at
    which its square-root controller of gain kp_per_s, acceleration accel_max_mps2, asks for
    speed_max_mps (inv_sqrt_controller, libraries/AP_Math/control.cpp; the limits GUIDED sets
    with set_correction_speed_accel_NE: WPNAV_SPEED, WPNAV_ACCEL)."""
    if kp_per_s <= 0.0:
        return speed_max_mps * speed_max_mps / (2.0 * accel_max_mps2)
    if speed_max_mps <= accel_max_mps2 / kp_per_s:
        return speed_max_mps / kp_per_s
    return speed_max_mps**2 / (2.0 * accel_max_mps2) + accel_max_mps2 / (2.0 * kp_per_s**2)
