"""The vehicle's limits that shape its velocity control against the mission's, pure: one table
per autopilot (``ARDUCOPTER``, ``PX4``: which parameter is which limit, in which unit) and one
check (``refusals``), chosen by ``flight.autopilots``.

ArduCopter in GUIDED velocity control (mode_guided.cpp, ``pva_control_start``) shapes the
horizontal command with WPNAV_ACCEL and PSC_JERK_XY and tilts at most ANGLE_MAX; it takes off at
WPNAV_SPEED_UP; without a fresh setpoint for GUID_TIMEOUT it brakes to a stop. A mission that
asks for more is refused with one line naming the mission key and the vehicle's limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..drag import G_MPS2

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


@dataclass(frozen=True, kw_only=True)
class Param:
    """One limit parameter as the autopilot stores it: its name, its unit, the SI unit and the
    factor to it (ArduCopter: cm/s -> m/s is 0.01), and the default where it is not read."""

    name: str
    unit: str
    si_unit: str
    to_si: float = 1.0
    default: float | None = None

    def si(self, params: dict[str, float]) -> float | None:
        v = params.get(self.name, self.default)
        return None if v is None else v * self.to_si

    def shown(self, params: dict[str, float]) -> str:
        p = params[self.name]
        si = f" ({p * self.to_si:g} {self.si_unit})" if self.to_si != 1.0 else ""
        return f"the vehicle's {self.name} = {p:g} {self.unit}{si}"


@dataclass(frozen=True, kw_only=True)
class Limits:
    """One autopilot's limits that shape its velocity control: what binds the mission (the tilt,
    a kinematic acceleration, a horizontal speed, the climb, the setpoint timeout) and its
    descent speeds (above 10 m and below, for the touch-down timeout). ``None``: nothing binds."""

    read: tuple[str, ...]  # what the ground station reads (PARAM_REQUEST_READ)
    tilt: Param  # the tilt limit: acceleration <= g tan(tilt)
    accel: Param | None  # the kinematic acceleration limit of the velocity control
    speed: Param | None  # the horizontal speed the setpoint is clipped to
    climb: Param
    setpoint_timeout: Param
    descent_high: Param
    descent_low: Param


def refusals(env: Envelope, params: dict[str, float], lim: Limits) -> list[str]:
    """One line per limit of ``lim`` the mission exceeds (empty: flyable); a limit not read
    (absent from ``params``) is not checked."""
    out = []
    key, accel = env.accel_mps2
    a = lim.accel
    if a is not None and not env.accel_is_specific_force and a.name in params:
        if accel > a.si(params) + 1e-9:
            out.append(
                f"{key} = {accel:g}: above {a.shown(params)}; lower it or set "
                f"autopilot_params.{a.name}"
            )
    t = lim.tilt
    if t.name in params:
        tilt_accel = G_MPS2 * math.tan(math.radians(t.si(params)))
        if accel > tilt_accel + 1e-9:
            out.append(
                f"{key} = {accel:g}: above g tan({t.name}) = {tilt_accel:.2f} m/s^2 at "
                f"{t.shown(params)}; lower it or set autopilot_params.{t.name}"
            )
    v = lim.speed
    if v is not None and env.speed_mps is not None and v.name in params:
        key, speed = env.speed_mps
        if speed > v.si(params) + 1e-9:
            out.append(
                f"{key} = {speed:g}: above {v.shown(params)}; lower it or set "
                f"autopilot_params.{v.name}"
            )
    key, climb = env.climb_mps
    c = lim.climb
    if c.name in params and climb > c.si(params) + 1e-9:
        out.append(f"{key} = {climb:g}: above {c.shown(params)}")
    key, dt = env.dt_s
    st = lim.setpoint_timeout
    if st.name in params and 3 * dt > st.si(params):
        out.append(
            f"{key} = {dt:g}: {st.shown(params)} needs setpoints at least three times as often"
        )
    return out


def touchdown_timeout_s(altitude_m: float, params: dict[str, float], lim: Limits) -> float:
    """Vehicle seconds a LAND may take from ``altitude_m``: the high descent speed above 10 m,
    the low one below (the autopilot's defaults where not read), doubled, plus 30 s."""
    high = lim.descent_high.si(params)
    low = lim.descent_low.si(params)
    t = max(altitude_m - 10.0, 0.0) / max(high, 0.1) + min(altitude_m, 10.0) / max(low, 0.1)
    return 2.0 * t + 30.0


ARDUCOPTER = Limits(
    read=ARDUCOPTER_LIMIT_PARAMS,
    tilt=Param(name="ANGLE_MAX", unit="cdeg", si_unit="deg", to_si=0.01),
    accel=Param(name="WPNAV_ACCEL", unit="cm/s^2", si_unit="m/s^2", to_si=0.01),
    speed=None,
    climb=Param(name="WPNAV_SPEED_UP", unit="cm/s", si_unit="m/s", to_si=0.01),
    setpoint_timeout=Param(name="GUID_TIMEOUT", unit="s", si_unit="s"),
    descent_high=Param(
        name="WPNAV_SPEED_DN", unit="cm/s", si_unit="m/s", to_si=0.01, default=150.0
    ),
    descent_low=Param(name="LAND_SPEED", unit="cm/s", si_unit="m/s", to_si=0.01, default=50.0),
)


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


PX4 = Limits(
    read=PX4_LIMIT_PARAMS,
    tilt=Param(name="MPC_TILTMAX_AIR", unit="deg", si_unit="deg"),
    accel=None,
    speed=Param(name="MPC_XY_VEL_MAX", unit="m/s", si_unit="m/s"),
    climb=Param(name="MPC_Z_VEL_MAX_UP", unit="m/s", si_unit="m/s"),
    setpoint_timeout=Param(name="COM_OF_LOSS_T", unit="s", si_unit="s"),
    descent_high=Param(name="MPC_Z_V_AUTO_DN", unit="m/s", si_unit="m/s", default=1.5),
    descent_low=Param(name="MPC_LAND_SPEED", unit="m/s", si_unit="m/s", default=0.7),
)
