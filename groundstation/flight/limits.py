"""The vehicle's limits that shape its velocity control against the mission's, pure; one check
per autopilot (``arducopter_refusals``, ``px4_refusals``), chosen by ``flight.autopilots``.

ArduCopter in GUIDED velocity control (mode_guided.cpp, ``pva_control_start``) shapes the
horizontal command with WPNAV_ACCEL and PSC_JERK_XY and tilts at most ANGLE_MAX; it takes off at
WPNAV_SPEED_UP; without a fresh setpoint for GUID_TIMEOUT it brakes to a stop. A mission that
asks for more is refused with one line naming the mission key and the vehicle's limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G_MPS2 = 9.80665

# What the ground station reads (PARAM_REQUEST_READ); absent ones are not checked.
ARDUCOPTER_LIMIT_PARAMS = (
    "WPNAV_ACCEL",  # cm/s^2, horizontal acceleration of GUIDED velocity control
    "ANGLE_MAX",  # cdeg, tilt limit: acceleration <= g tan(ANGLE_MAX)
    "PSC_JERK_XY",  # m/s^3, horizontal jerk (recorded; the plan's jerk is not bounded yet)
    "GUID_TIMEOUT",  # s, setpoint timeout
    "WPNAV_SPEED_UP",  # cm/s, climb
    "WPNAV_SPEED_DN",  # cm/s, descent
    "LAND_SPEED",  # cm/s, final descent (sizes the touch-down timeout)
)


@dataclass(frozen=True, kw_only=True)
class Envelope:
    """The mission's demands, each with the key that sets it."""

    accel_mps2: tuple[str, float]  # e.g. ("vehicle.accel_max_mps2", 8.0)
    # True for planner.model = "thrust": the bound is on the specific force |a + k_drag (v - w)|,
    # which the tilt limit caps (g tan(ANGLE_MAX)); WPNAV_ACCEL caps the kinematic acceleration of
    # ArduCopter's GUIDED shaping, which those rows do not bound (there, plan with "accel").
    accel_is_specific_force: bool = False
    climb_mps: tuple[str, float]
    dt_s: tuple[str, float]
    # the largest horizontal speed the ground station commands (vehicle.command_limit_mps);
    # None: not checked
    speed_mps: tuple[str, float] | None = None


def arducopter_refusals(env: Envelope, params: dict[str, float]) -> list[str]:
    """One line per ArduCopter limit the mission exceeds (empty: flyable)."""
    out = []
    key, accel = env.accel_mps2
    wpnav_binds = not env.accel_is_specific_force
    if wpnav_binds and "WPNAV_ACCEL" in params and accel > params["WPNAV_ACCEL"] / 100.0 + 1e-9:
        p = params["WPNAV_ACCEL"]
        out.append(
            f"{key} = {accel:g}: above the vehicle's WPNAV_ACCEL = {p:g} cm/s^2 "
            f"({p / 100:g} m/s^2); lower it or set autopilot_params.WPNAV_ACCEL"
        )
    if "ANGLE_MAX" in params:
        p = params["ANGLE_MAX"]
        tilt_accel = G_MPS2 * math.tan(math.radians(p / 100.0))
        if accel > tilt_accel + 1e-9:
            out.append(
                f"{key} = {accel:g}: above g tan(ANGLE_MAX) = {tilt_accel:.2f} m/s^2 at the "
                f"vehicle's ANGLE_MAX = {p:g} cdeg; lower it or set autopilot_params.ANGLE_MAX"
            )
    key, climb = env.climb_mps
    if "WPNAV_SPEED_UP" in params and climb > params["WPNAV_SPEED_UP"] / 100.0 + 1e-9:
        p = params["WPNAV_SPEED_UP"]
        out.append(
            f"{key} = {climb:g}: above the vehicle's WPNAV_SPEED_UP = {p:g} cm/s ({p / 100:g} m/s)"
        )
    key, dt = env.dt_s
    if "GUID_TIMEOUT" in params and 3 * dt > params["GUID_TIMEOUT"]:
        out.append(
            f"{key} = {dt:g}: the vehicle's GUID_TIMEOUT = {params['GUID_TIMEOUT']:g} s needs "
            "setpoints at least three times as often"
        )
    return out


LIMIT_PARAMS = ARDUCOPTER_LIMIT_PARAMS
refusals = arducopter_refusals


def touchdown_timeout_s(altitude_m: float, params: dict[str, float]) -> float:
    """Vehicle seconds LAND may take from ``altitude_m``: WPNAV_SPEED_DN above 10 m, LAND_SPEED
    below (ArduCopter's defaults 1.5 and 0.5 m/s where not read), doubled, plus 30 s."""
    high = params.get("WPNAV_SPEED_DN", 150.0) / 100.0
    low = params.get("LAND_SPEED", 50.0) / 100.0
    t = max(altitude_m - 10.0, 0.0) / max(high, 0.1) + min(altitude_m, 10.0) / max(low, 0.1)
    return 2.0 * t + 30.0


# PX4 (multicopter position control, src/modules/mc_pos_control/multicopter_position_control_params.c;
# offboard loss in src/modules/commander/commander_params.c). In OFFBOARD velocity control the
# setpoint goes straight to the position controller: MPC_ACC_HOR and MPC_JERK_AUTO shape AUTO and
# POSCTL, not OFFBOARD (../shared/px4-sitl/README.md, item 9: measured unshaped), so they are read
# and recorded but bind nothing; the tilt limit and MPC_XY_VEL_MAX do bind.
PX4_LIMIT_PARAMS = (
    "MPC_XY_VEL_MAX",  # m/s, horizontal velocity limit (the setpoint is clipped to it)
    "MPC_TILTMAX_AIR",  # deg, tilt limit: acceleration <= g tan(MPC_TILTMAX_AIR)
    "MPC_ACC_HOR",  # m/s^2, AUTO/POSCTL horizontal acceleration (recorded)
    "MPC_JERK_AUTO",  # m/s^3, AUTO jerk (recorded)
    "MPC_Z_VEL_MAX_UP",  # m/s, climb limit
    "MPC_Z_V_AUTO_UP",  # m/s, AUTO climb (take-off)
    "MPC_Z_V_AUTO_DN",  # m/s, AUTO descent (LAND above MPC_LAND_ALT2)
    "MPC_LAND_SPEED",  # m/s, final descent
    "COM_OF_LOSS_T",  # s, offboard setpoint loss timeout (rcS multiplies it by the speed-up)
)


def px4_refusals(env: Envelope, params: dict[str, float]) -> list[str]:
    """One line per PX4 limit the mission exceeds (empty: flyable)."""
    out = []
    key, accel = env.accel_mps2
    if "MPC_TILTMAX_AIR" in params:
        p = params["MPC_TILTMAX_AIR"]
        tilt_accel = G_MPS2 * math.tan(math.radians(p))
        if accel > tilt_accel + 1e-9:
            out.append(
                f"{key} = {accel:g}: above g tan(MPC_TILTMAX_AIR) = {tilt_accel:.2f} m/s^2 at the "
                f"vehicle's MPC_TILTMAX_AIR = {p:g} deg; lower it or set "
                "autopilot_params.MPC_TILTMAX_AIR"
            )
    if env.speed_mps is not None and "MPC_XY_VEL_MAX" in params:
        key, speed = env.speed_mps
        p = params["MPC_XY_VEL_MAX"]
        if speed > p + 1e-9:
            out.append(
                f"{key} = {speed:g}: above the vehicle's MPC_XY_VEL_MAX = {p:g} m/s; lower it or "
                "set autopilot_params.MPC_XY_VEL_MAX"
            )
    key, climb = env.climb_mps
    if "MPC_Z_VEL_MAX_UP" in params and climb > params["MPC_Z_VEL_MAX_UP"] + 1e-9:
        out.append(
            f"{key} = {climb:g}: above the vehicle's MPC_Z_VEL_MAX_UP = "
            f"{params['MPC_Z_VEL_MAX_UP']:g} m/s"
        )
    key, dt = env.dt_s
    if "COM_OF_LOSS_T" in params and 3 * dt > params["COM_OF_LOSS_T"]:
        out.append(
            f"{key} = {dt:g}: the vehicle's COM_OF_LOSS_T = {params['COM_OF_LOSS_T']:g} s needs "
            "setpoints at least three times as often"
        )
    return out


def px4_touchdown_timeout_s(altitude_m: float, params: dict[str, float]) -> float:
    """Vehicle seconds PX4's AUTO.LAND may take from ``altitude_m``: MPC_Z_V_AUTO_DN above 10 m
    (MPC_LAND_ALT1), MPC_LAND_SPEED below (PX4's defaults 1.5 and 0.7 m/s where not read),
    doubled, plus 30 s."""
    high = params.get("MPC_Z_V_AUTO_DN", 1.5)
    low = params.get("MPC_LAND_SPEED", 0.7)
    t = max(altitude_m - 10.0, 0.0) / max(high, 0.1) + min(altitude_m, 10.0) / max(low, 0.1)
    return 2.0 * t + 30.0
