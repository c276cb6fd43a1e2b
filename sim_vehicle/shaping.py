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

import numpy as np


def _sqrt_shaped(error: float, gain_per_s: float, limit: float, dt_s: float) -> float:
    linear = limit / gain_per_s**2
    if error > linear:
        out = math.sqrt(2.0 * limit * (error - 0.5 * linear))
    else:
        out = error * gain_per_s
    return min(out, error / dt_s)


def _limit(x: np.ndarray, radius: float) -> np.ndarray:
    n = float(math.hypot(x[0], x[1]))
    return x * (radius / n) if n > radius else x


def shape_horizontal(
    v_target: np.ndarray,
    a_target: np.ndarray,
    v_cmd: np.ndarray,
    accel_max_mps2: float,
    jerk_max_mps3: float,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step: (target velocity (2,), target acceleration (2,)) towards v_cmd (2,)."""
    err = np.asarray(v_cmd, float) - v_target
    n = float(math.hypot(err[0], err[1]))
    a_des = np.zeros(2)
    if n > 0.0:
        a_des = err * (_sqrt_shaped(n, jerk_max_mps3 / accel_max_mps2, jerk_max_mps3, dt_s) / n)
    a_des = _limit(a_des, accel_max_mps2)
    a_new = a_target + _limit(a_des - a_target, jerk_max_mps3 * dt_s)
    return v_target + a_new * dt_s, a_new
