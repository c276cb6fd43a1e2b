"""The vehicle's limits that shape GUIDED velocity control against the mission's, pure.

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
LIMIT_PARAMS = (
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


def refusals(env: Envelope, params: dict[str, float]) -> list[str]:
    """One line per limit the mission exceeds (empty: flyable)."""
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


def touchdown_timeout_s(altitude_m: float, params: dict[str, float]) -> float:
    """Vehicle seconds LAND may take from ``altitude_m``: WPNAV_SPEED_DN above 10 m, LAND_SPEED
    below (ArduCopter's defaults 1.5 and 0.5 m/s where not read), doubled, plus 30 s."""
    high = params.get("WPNAV_SPEED_DN", 150.0) / 100.0
    low = params.get("LAND_SPEED", 50.0) / 100.0
    t = max(altitude_m - 10.0, 0.0) / max(high, 0.1) + min(altitude_m, 10.0) / max(low, 0.1)
    return 2.0 * t + 30.0
