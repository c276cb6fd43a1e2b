"""PX4's OFFBOARD velocity response, as the MPC and the EKF predict it (``control.model = "px4"``).

In OFFBOARD a velocity setpoint goes straight to PX4's multicopter position controller (no
MPC_ACC_HOR / MPC_JERK_* shaping: those shape AUTO and POSCTL; src/modules/mc_pos_control/
MulticopterPositionControl.cpp, PositionControl/PositionControl.cpp): a velocity PID
(MPC_XY_VEL_P_ACC 1.8, I 0.4, D 0.2) whose acceleration demand becomes a tilt, limited by
MPC_TILTMAX_AIR. SIH's quadrotor adds linear drag (SIH_KDV = 1 N/(m/s) on 1 kg). Step tests on
the real PX4 SITL (``tools/px4_steps.py``; table in docs/vehicle.md, "PX4's velocity response")
show a first-order response with dead time: its time constant gives the lag model's gain, and
the part of the step the integrator has not yet caught up with after the step's few seconds is
the drag term (the EKF's drift state and the offset-free MPC take the rest).

Pure constants and a function; no I/O.
"""

from __future__ import annotations

import math

# Fitted by tools/px4_steps.py on PX4 SITL (SIH quadx, -s 10) on the 0 -> 2 m/s north step of two
# runs (tau 0.94 / 0.92 s, dead time 0.03 / 0.08 s, 1.75 / 1.81 m/s after 8 s; docs/vehicle.md,
# "PX4's velocity response"); the README's 5 m/s step gives the same ratio (4.4 m/s after 10 s).
FITTED_TAU_S = 0.93  # first-order time constant of the ground velocity
FITTED_DELAY_S = 0.05  # dead time from the setpoint to the first response
FITTED_STEADY_RATIO = 0.89  # v / v_setpoint 8 s after a step (the integrator still catching up)
# The tilt limit's acceleration g tan(MPC_TILTMAX_AIR = 45 deg) less SIH's drag at speed: at most
# 3.4 m/s^2 measured at 5 m/s (../shared/px4-sitl/README.md, item 9).
PX4_ACCEL_AT_SPEED_MPS2 = 3.4
# The EKF's unmodelled horizontal acceleration (white, per axis) for this model: the first-order
# fit leaves out PX4's PID (its integrator and derivative), the attitude loop's lag and the tilt
# limit, so that without it the filter trusts its prediction over SIH's fixes and gates them
# (at speed and after every change of command: NIS 10-70 on 5 dof) until it holds for want of
# an estimate. With it every fix of a missions/px4.toml flight is accepted (docs/vehicle.md,
# "PX4's velocity response"); the same value as control.model = "arducopter" uses.
EKF_ACCEL_NOISE_MPS2_RTHZ = 1.0


def mpc_overrides(accel_max_mps2: float) -> dict[str, float | str]:
    """MpcConfig fields for control.model = "px4": the "lag" prediction model
    dv/dt = Kp (u - v) - k v with Kp + k = 1 / tau and Kp / (Kp + k) the steady ratio, and the
    demand bound |Kp (u - v)| <= 1.5 x the acceleration limit (as for "lag", docs/control.md)."""
    if not (math.isfinite(accel_max_mps2) and accel_max_mps2 > 0):
        raise ValueError(f"accel_max_mps2={accel_max_mps2!r}: expected a finite number > 0")
    total = 1.0 / FITTED_TAU_S
    return {
        "model": "lag",
        "velocity_gain_per_s": total * FITTED_STEADY_RATIO,
        "drag_per_s": total * (1.0 - FITTED_STEADY_RATIO),
        "demand_max_mps2": 1.5 * accel_max_mps2,
    }
