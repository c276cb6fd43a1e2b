"""PX4's parameter names and defaults for what the PX4 flavour uses, over the internal table.

A client of the PX4 flavour reads and sets PX4's names (PARAM_REQUEST_LIST lists these and the
simulator's own SIM_* wind, GPS and link parameters); each PX4 value sets the internal parameter
the cores read (``derive``), so the dynamics and the autopilot need no PX4 names. Defaults are
PX4's (PX4-Autopilot v1.16 parameter metadata, src/modules/mc_pos_control/*.c,
src/modules/commander/commander_params.c, src/modules/navigator/mission_params.c, SIH's
src/modules/simulation/simulator_sih/sih_params.c), checked on the real SITL
(tools/px4_sequence.py reads them). Loss timeouts are in *simulated* seconds: the SITL's rcS
multiplies COM_OF_LOSS_T by its speed-up so that its wall-time timer counts sim time, which the
simulator does directly.

The horizontal velocity response is PX4's velocity loop (px4_response.py: MPC_XY_VEL_P_ACC,
MPC_XY_VEL_I_ACC, MPC_TILTMAX_AIR, MPC_XY_VEL_MAX, the identified lag SIM_PX4_ATT_TC) on the
dynamics with SIH's linear drag (SIH_KDV on SIH's 1 kg): the top speed is the drag at the tilt
limit, g tan(45 deg) / 1 = 9.8 m/s.
"""

from __future__ import annotations

from collections.abc import Mapping

from sim_vehicle.params import PARAM_SPECS, ParamSpec, ParamView, param

# fmt: off
PX4_SPECS: tuple[ParamSpec, ...] = (
    param("MPC_XY_VEL_MAX",   12.0, False, 0.0,  20.0,   "m/s",     "maximum horizontal velocity"),
    param("MPC_XY_CRUISE",    5.0,  False, 3.0,  20.0,   "m/s",     "horizontal speed of AUTO navigation"),
    param("MPC_ACC_HOR",      3.0,  False, 2.0,  15.0,   "m/s^2",   "acceleration of AUTO navigation"),
    param("MPC_JERK_AUTO",    4.0,  False, 1.0,  80.0,   "m/s^3",   "jerk of AUTO navigation"),
    param("MPC_TILTMAX_AIR",  45.0, False, 20.0, 89.0,   "deg",     "maximum tilt in the air"),
    param("MPC_Z_V_AUTO_UP",  3.0,  False, 0.5,  8.0,    "m/s",     "AUTO climb rate"),
    param("MPC_Z_V_AUTO_DN",  1.5,  False, 0.5,  4.0,    "m/s",     "AUTO descent rate"),
    param("MPC_TKO_SPEED",    1.5,  False, 1.0,  5.0,    "m/s",     "take-off climb rate"),
    param("MPC_TKO_RAMP_T",   3.0,  False, 0.0,  10.0,   "s",       "take-off climb-rate ramp time"),
    param("MPC_LAND_SPEED",   0.7,  False, 0.3,  2.0,    "m/s",     "landing descent rate below MPC_LAND_ALT2"),
    param("MPC_LAND_ALT1",    10.0, False, 0.0,  122.0,  "m",       "slow down landing descent below this"),
    param("MPC_LAND_ALT2",    5.0,  False, 0.0,  122.0,  "m",       "land at MPC_LAND_SPEED below this"),
    param("MPC_XY_P",         0.95, False, 0.0,  2.0,    "1/s",     "horizontal position loop gain"),
    param("MPC_Z_P",          1.0,  False, 0.0,  1.5,    "1/s",     "vertical position loop gain"),
    param("MPC_XY_VEL_P_ACC", 1.8,  False, 1.2,  5.0,    "1/s",     "horizontal velocity loop P gain"),
    param("MPC_XY_VEL_I_ACC", 0.4,  False, 0.0,  60.0,   "1/s^2",   "horizontal velocity loop I gain"),
    param("MPC_Z_VEL_P_ACC",  4.0,  False, 2.0,  15.0,   "1/s",     "vertical velocity loop P gain"),
    param("MIS_TAKEOFF_ALT",  2.5,  False, 0.0,  1000.0, "m",       "take-off altitude when param7 is NaN"),
    param("COM_OF_LOSS_T",    1.0,  False, 0.0,  60.0,   "s",       "offboard setpoint loss timeout (sim time)"),
    param("COM_OBL_RC_ACT",   0,    True,  0,    5,      "",        "offboard loss action: 0/1/2 position hold (POSCTL), 3 RTL, 4 LAND, 5 Hold"),
    param("COM_DISARM_PRFLT", 10.0, False, 0.0,  127.0,  "s",       "disarm if not taken off (0: never)"),
    param("COM_DISARM_LAND",  2.0,  False, 0.0,  20.0,   "s",       "disarm this long after landing"),
    param("SIH_KDV",          1.0,  False, 0.0,  5.0,    "N/(m/s)", "SIH linear drag on its 1 kg quadrotor"),
    param("SIM_PX4_ATT_TC",   0.43, False, 0.0,  5.0,    "s",       "lag of the horizontal acceleration behind PX4's velocity loop (identified; ours)"),
)
# fmt: on

# The simulator's own parameters shown beside PX4's (wind, GPS, link, clock, limits PX4 lacks);
# the rest of the internal table is set through PX4's names or pinned below.
_SHARED = tuple(
    s
    for s in PARAM_SPECS
    if s.name.startswith(("SIM_WIND", "SIM_GUST", "SIM_GPS1", "SIM_LINK"))
    or s.name in ("SIM_SPEEDUP", "SIM_ACCZ_MAX", "SIM_YAWRATE_MAX")
)

# Internal values the PX4 flavour pins: OFFBOARD setpoints are not shaped; no ArduCopter
# GUID_TIMEOUT stop (the offboard-loss failsafe acts first); no data-link failsafe
# (NAV_DLL_ACT = 0 on the SITL).
# PX4's velocity loop runs in px4_response.py, which drives the dynamics' P loop (gain 1, no I
# term, no speed clamp of its own: MPC_XY_VEL_MAX is applied there).
PX4_FIXED: Mapping[str, float] = {
    "SIM_GUID_SHAPE": 0,
    "GUID_TIMEOUT": 60.0,
    "FS_GCS_ENABLE": 0,
    "PSC_VELXY_P": 1.0,
    "PSC_VELXY_I": 0.0,
    "SIM_VEL_MAX": 100.0,
}


def derive(name: str, value: float) -> Mapping[str, float]:
    """The internal parameters one PX4 value sets (unit conversions in this one place)."""
    if name == "MPC_XY_CRUISE":
        return {"WPNAV_SPEED": value * 100.0}
    if name == "MPC_ACC_HOR":
        return {"WPNAV_ACCEL": value * 100.0}
    if name == "MPC_JERK_AUTO":
        return {"PSC_JERK_XY": value}
    if name == "MPC_TILTMAX_AIR":
        return {"ANGLE_MAX": min(max(round(value * 100.0), 1000), 8000)}
    if name == "MPC_Z_V_AUTO_UP":
        return {"WPNAV_SPEED_UP": value * 100.0}
    if name == "MPC_Z_V_AUTO_DN":
        return {"WPNAV_SPEED_DN": value * 100.0, "LAND_SPEED_HIGH": value * 100.0}
    if name == "MPC_LAND_SPEED":
        return {"LAND_SPEED": value * 100.0}
    if name == "MPC_XY_P":
        return {"PSC_POSXY_P": value}
    if name == "MPC_Z_P":
        return {"PSC_POSZ_P": value}
    if name == "MPC_Z_VEL_P_ACC":
        return {"PSC_VELZ_P": value}
    if name == "COM_DISARM_PRFLT":
        return {"DISARM_DELAY": round(value)}
    if name == "SIH_KDV":
        return {"SIM_DRAG_COEF": value}
    return {}


PX4_VIEW = ParamView(specs=PX4_SPECS + _SHARED, derive=derive, fixed=PX4_FIXED)
