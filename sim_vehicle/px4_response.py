"""PX4's horizontal velocity response (multicopter position controller on SIH), identified. Pure.

In OFFBOARD a velocity setpoint goes straight to PX4's velocity PID (no MPC_ACC_HOR or
MPC_JERK_* shaping: those shape AUTO and POSCTL; src/modules/mc_pos_control/PositionControl/
PositionControl.cpp `_velocityControl`): acceleration setpoint = P e + I integral(e) on the
velocity error e, limited by the tilt MPC_TILTMAX_AIR (g tan tilt horizontally) with the
integrator held while limited, the setpoint itself limited to MPC_XY_VEL_MAX. The attitude and
thrust loops then realise that acceleration with a lag; SIH adds linear drag (SIH_KDV, the
dynamics' drag). The ArduCopter-like dynamics have no such lag, so this module runs PX4's loop
and hands the dynamics the velocity command that makes its P loop produce the lagged
acceleration exactly (v_cmd = v + a / Kp, with the dynamics' I gain 0).

Identified from the step test on the real SITL (tools/px4_sequence.py, tests/data/px4/: 5 m/s
north for 10 s, 30 m/s for 8 s, 0 for 6 s) by least squares on the north velocity with the drag
fixed at SIH_KDV = 1/s: effective gains 0.751 x MPC_XY_VEL_P_ACC and 0.876 x MPC_XY_VEL_I_ACC
(1.351 1/s and 0.351 1/s^2 at PX4's defaults 1.8 and 0.4: PX4's PID acts on its hover-thrust
normalised acceleration) and a first-order lag of 0.43 s (SIM_PX4_ATT_TC); RMS error 0.19 m/s
(PX4's nominal gains and no lag: 0.73 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_vehicle.dynamics import G_MPS2, Vec3, VehicleState
from sim_vehicle.params import ParamStore

KP_RATIO = 0.751  # effective P gain / MPC_XY_VEL_P_ACC (identified, module docstring)
KI_RATIO = 0.876  # effective I gain / MPC_XY_VEL_I_ACC


@dataclass(frozen=True, kw_only=True)
class Px4ResponseParams:
    kp_per_s: float
    ki_per_s2: float
    a_max_mps2: float
    v_max_mps: float
    lag_s: float

    @classmethod
    def from_params(cls, p: ParamStore) -> Px4ResponseParams:
        return cls(
            kp_per_s=KP_RATIO * p["MPC_XY_VEL_P_ACC"],
            ki_per_s2=KI_RATIO * p["MPC_XY_VEL_I_ACC"],
            a_max_mps2=G_MPS2 * math.tan(math.radians(p["MPC_TILTMAX_AIR"])),
            v_max_mps=p["MPC_XY_VEL_MAX"],
            lag_s=p["SIM_PX4_ATT_TC"],
        )


class Px4VelocityResponse:
    """PX4's horizontal velocity loop with its integrator and the attitude lag's state."""

    def __init__(self, params: ParamStore) -> None:
        self._store = params
        self._version = -1
        self.p = Px4ResponseParams.from_params(params)
        self.reset()

    def reset(self) -> None:
        self._i_ne_m = (0.0, 0.0)
        self._a_ne_mps2 = (0.0, 0.0)

    def command(
        self, v_cmd_ned_mps: Vec3, state: VehicleState, motors_on: bool, dt_s: float, kp_loop: float
    ) -> Vec3:
        """The velocity command for the dynamics' P loop (gain kp_loop) this tick."""
        if self._version != self._store.version:
            self._version = self._store.version
            self.p = Px4ResponseParams.from_params(self._store)
        if not motors_on or state.landed:
            self.reset()
            return v_cmd_ned_mps
        p = self.p
        c0, c1, c2 = v_cmd_ned_mps
        h = math.hypot(c0, c1)
        if h > p.v_max_mps:
            k = p.v_max_mps / h
            c0, c1 = c0 * k, c1 * k
        v0, v1, _ = state.v_ned_mps
        e0, e1 = c0 - v0, c1 - v1
        i0, i1 = self._i_ne_m
        n0, n1 = i0 + e0 * dt_s, i1 + e1 * dt_s
        a0, a1 = p.kp_per_s * e0 + p.ki_per_s2 * n0, p.kp_per_s * e1 + p.ki_per_s2 * n1
        norm = math.hypot(a0, a1)
        if norm > p.a_max_mps2:  # tilt limit; anti-windup: the integral holds
            k = p.a_max_mps2 / norm
            a0, a1 = a0 * k, a1 * k
        else:
            self._i_ne_m = (n0, n1)
        o0, o1 = self._a_ne_mps2
        alpha = min(dt_s / p.lag_s, 1.0) if p.lag_s > 0.0 else 1.0
        o0, o1 = o0 + (a0 - o0) * alpha, o1 + (a1 - o1) * alpha
        self._a_ne_mps2 = (o0, o1)
        kp = max(kp_loop, 1e-6)
        return v0 + o0 / kp, v1 + o1 / kp, c2
