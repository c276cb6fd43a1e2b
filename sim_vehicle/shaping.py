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


def _limit2(x0: float, x1: float, radius: float) -> tuple[float, float]:
    n = math.hypot(x0, x1)
    if n > radius:
        k = radius / n
        return x0 * k, x1 * k
    return x0, x1


def shape_horizontal(
    v_target: np.ndarray,
    a_target: np.ndarray,
    v_cmd: np.ndarray,
    accel_max_mps2: float,
    jerk_max_mps3: float,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step: (target velocity (2,), target acceleration (2,)) towards v_cmd (2,)."""
    vt0, vt1 = np.asarray(v_target, float).tolist()[:2]
    at0, at1 = np.asarray(a_target, float).tolist()[:2]
    c0, c1 = np.asarray(v_cmd, float).tolist()[:2]
    vt0, vt1, at0, at1 = shape_horizontal_floats(
        vt0, vt1, at0, at1, c0, c1, accel_max_mps2, jerk_max_mps3, dt_s
    )
    return np.array((vt0, vt1)), np.array((at0, at1))


def shape_horizontal_floats(
    vt_n: float,
    vt_e: float,
    at_n: float,
    at_e: float,
    cmd_n: float,
    cmd_e: float,
    accel_max_mps2: float,
    jerk_max_mps3: float,
    dt_s: float,
) -> tuple[float, float, float, float]:
    """``shape_horizontal`` on floats: (target velocity n, e, target acceleration n, e) after one
    step towards the command (n, e); component by component, the same operations in the same
    order as the vector form (tests/sim_vehicle/test_vtick_tick.py checks it digit for digit)."""
    e0, e1 = cmd_n - vt_n, cmd_e - vt_e
    n = math.hypot(e0, e1)
    d0 = d1 = 0.0
    if n > 0.0:
        k = _sqrt_shaped(n, jerk_max_mps3 / accel_max_mps2, jerk_max_mps3, dt_s) / n
        d0, d1 = e0 * k, e1 * k
    d0, d1 = _limit2(d0, d1, accel_max_mps2)
    x0, x1 = _limit2(d0 - at_n, d1 - at_e, jerk_max_mps3 * dt_s)
    a0, a1 = at_n + x0, at_e + x1
    return vt_n + a0 * dt_s, vt_e + a1 * dt_s, a0, a1
