"""The whole simulated vehicle without any I/O: autopilot + dynamics + wind + GPS at a fixed rate.

Time is an integer tick count (PHYSICS_RATE_HZ) so that sim time is exact and reproducible.
Other engineers can fly it in-process: build Simulation, call set_mode/arm/takeoff/setpoint via
`autopilot`, and `tick()` it. `state` (a `dynamics.VehicleState`) and `wind_ned_mps` are what the
last tick left.
"""

from __future__ import annotations

import math

import numpy as np

from sim_vehicle.autopilot import Autopilot, GuidedSub
from sim_vehicle.clock import PHYSICS_RATE_HZ
from sim_vehicle.dynamics import ZERO3, DynamicsParams, Vec3, VehicleState, advance
from sim_vehicle.modes import ARDUCOPTER, Flavour, Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.sensors import GpsFix, GpsParams, GpsSensor
from sim_vehicle.shaping import (
    ShapedVelocity,
    hold_at_limit,
    position_error_max_m,
    shape_horizontal,
)
from sim_vehicle.wind import CombinedWind, DrydenTurbulence, Gusts, SteadyWind

TICK_US = 1_000_000 // PHYSICS_RATE_HZ
TICK_S = TICK_US * 1e-6


def dynamics_params_from(params: ParamStore) -> DynamicsParams:
    """DynamicsParams from the parameter table."""
    return DynamicsParams(
        velocity_gain_per_s=params["PSC_VELXY_P"],
        ki_xy_per_s2=params["PSC_VELXY_I"],
        vertical_velocity_gain_per_s=params["PSC_VELZ_P"],
        drag_per_s=params["SIM_DRAG_COEF"],
        drag_quad_per_m=params["SIM_DRAG_QUAD"],
        arducopter_accel_limit=params["SIM_PSC_AC"] >= 1,
        angle_max_rad=math.radians(params["ANGLE_MAX"] / 100.0),
        accel_z_max_mps2=params["SIM_ACCZ_MAX"],
        v_xy_max_mps=params["SIM_VEL_MAX"],
        v_up_max_mps=params["WPNAV_SPEED_UP"] / 100.0,
        v_down_max_mps=params["WPNAV_SPEED_DN"] / 100.0,
        yaw_rate_max_radps=math.radians(params["SIM_YAWRATE_MAX"]),
    )


def gps_params_from(params: ParamStore) -> GpsParams:
    """GpsParams from the SIM_GPS1_* parameters."""
    return GpsParams(
        pos_sigma_h_m=params["SIM_GPS1_NOISE"],
        pos_sigma_v_m=params["SIM_GPS1_NOISE_Z"],
        vel_sigma_h_mps=params["SIM_GPS1_VNOISE"],
        vel_sigma_v_mps=params["SIM_GPS1_VNOISEZ"],
        rate_hz=float(params["SIM_GPS1_HZ"]),
        lag_s=params["SIM_GPS1_LAG_MS"] / 1000.0,
        dropout_prob=params["SIM_GPS1_DROP_P"],
        dropout_s=params["SIM_GPS1_DROP_S"],
        outage_start_s=params["SIM_GPS1_OUT_T"],
        outage_s=params["SIM_GPS1_OUT_S"],
        num_sats=int(params["SIM_GPS1_NUMSATS"]),
        enabled=params["SIM_GPS1_DISABLE"] == 0,
    )


def steady_wind_from(params: ParamStore) -> SteadyWind:
    return SteadyWind(
        speed_mps=params["SIM_WIND_SPD"],
        from_deg=params["SIM_WIND_DIR"],
        speed_down_mps=params["SIM_WIND_SPDZ"],
    )


def wind_profile_alt_from(params: ParamStore) -> float | None:
    """SIM_WIND_T 0: ArduPilot SITL's square-law profile below SIM_WIND_T_ALT; 1: none."""
    return params["SIM_WIND_T_ALT"] if params["SIM_WIND_T"] == 0 else None


class Simulation:
    """One vehicle. `params` is shared with the autopilot; call `params_changed()` after a set."""

    def __init__(
        self,
        params: ParamStore,
        *,
        seed: int = 0,
        yaw_rad: float = 0.0,
        flavour: Flavour = ARDUCOPTER,
        response=None,
    ) -> None:
        """``response``: an autopilot's own horizontal velocity loop between the autopilot and
        the dynamics (``command(v_cmd, state, motors_on, dt_s, kp_loop) -> v_cmd``), as
        px4_response.Px4VelocityResponse; None: the dynamics' loop alone (ArduCopter)."""
        self._response = response
        self.params = params
        ss = np.random.SeedSequence(seed)
        rng_turb, rng_gust, rng_gps = (np.random.default_rng(s) for s in ss.spawn(3))
        self.autopilot = Autopilot(params, flavour=flavour)
        self.state = VehicleState.on_ground(yaw_rad=yaw_rad)
        # SIM_GUID_SHAPE: ArduCopter's shaped target velocity (None: at rest at _shape_from's)
        self._shaped: ShapedVelocity | None = ShapedVelocity()
        self._shape_from = self.state
        self._p_target_ne_m: tuple[float, float] | None = None  # SIM_PSC_AC's position target
        self.tick_count = 0
        self.wind = CombinedWind(
            steady=steady_wind_from(params),
            turbulence=DrydenTurbulence(
                sigma_w_mps=params["SIM_WIND_TURB"],
                rng=rng_turb,
                mean_from_deg=params["SIM_WIND_DIR"],
            ),
            gusts=Gusts(
                rate_hz=params["SIM_GUST_RATE"],
                amp_mps=params["SIM_GUST_AMP"],
                duration_s=params["SIM_GUST_DUR"],
                rng=rng_gust,
            ),
            tc_s=params["SIM_WIND_TC"],
            profile_alt_m=wind_profile_alt_from(params),
        )
        self.gps = GpsSensor(gps_params_from(params), rng_gps)
        self.wind_ned_mps: Vec3 = ZERO3
        self.latest_fix: GpsFix | None = None
        self.new_fixes: list[GpsFix] = []
        self._version = -1
        self.params_changed()

    @property
    def state(self) -> VehicleState:
        """The true state after the last tick."""
        return self._state

    @state.setter
    def state(self, value: VehicleState) -> None:
        self._state = value.checked()

    @property
    def t_us(self) -> int:
        """Sim time since boot, integer microseconds."""
        return self.tick_count * TICK_US

    @property
    def t_s(self) -> float:
        """Sim time since boot, s."""
        return self.tick_count * TICK_US * 1e-6  # t_us * 1e-6

    def params_changed(self) -> None:
        """Rebuild derived parameter objects if the store changed."""
        if self._version == self.params.version:
            return
        self._version = self.params.version
        p = self.params
        self.dyn_params = dynamics_params_from(p)
        self.gps.set_params(gps_params_from(p))
        self.wind.tc_s = p["SIM_WIND_TC"]
        self.wind.profile_alt_m = wind_profile_alt_from(p)
        self.wind.set_steady(steady_wind_from(p))
        self.wind.turbulence.sigma_w_mps = p["SIM_WIND_TURB"]
        g = self.wind.gusts
        g.rate_hz, g.amp_mps, g.duration_s = (
            p["SIM_GUST_RATE"],
            p["SIM_GUST_AMP"],
            p["SIM_GUST_DUR"],
        )
        self._shape_on = p["SIM_GUID_SHAPE"] >= 1
        self._shape_accel_mps2 = p["WPNAV_ACCEL"] / 100.0
        self._shape_jerk_mps3 = p["PSC_JERK_XY"]
        self._yaw_follows = p["WP_YAW_BEHAVIOR"] >= 1
        self._psc_ac = p["SIM_PSC_AC"] >= 1
        self._kp_pos_per_s = p["PSC_POSXY_P"]
        self._pos_error_max_m = position_error_max_m(
            p["WPNAV_SPEED"] / 100.0, p["WPNAV_ACCEL"] / 100.0, p["PSC_POSXY_P"]
        )
        self._yaw_follow_min_mps = 0.05 * p["WPNAV_SPEED"] / 100.0

    def _shape(self, v_cmd: Vec3, state: VehicleState, motors_on: bool) -> Vec3:
        """SIM_GUID_SHAPE = 1: the horizontal command through ArduCopter's shaper; the velocity
        loop is given target + acceleration / Kp, so that Kp (cmd - v) = a_t + Kp (v_t - v)."""
        if not self._shape_on or state.landed or not motors_on:
            self._shaped, self._shape_from = None, state  # it restarts from this velocity, at rest
            self._p_target_ne_m = None
            return v_cmd
        prev = self._shaped
        if prev is None:
            prev = ShapedVelocity(self._shape_from.v_ned_mps[:2], (0.0, 0.0))
        sh = self._shaped = shape_horizontal(
            prev, v_cmd[:2], self._shape_accel_mps2, self._shape_jerk_mps3, TICK_S
        )
        kp = max(self.dyn_params.velocity_gain_per_s, 1e-6)
        if self._psc_ac:
            return self._position_stabilised(prev, sh, state, kp, v_cmd[2])
        (vt0, vt1), (at0, at1) = sh
        return vt0 + at0 / kp, vt1 + at1 / kp, v_cmd[2]

    def _position_stabilised(
        self, prev: ShapedVelocity, sh: ShapedVelocity, state: VehicleState, kp: float, c2: float
    ) -> Vec3:
        """SIM_PSC_AC = 1 in GUIDED velocity control: ArduCopter's position target moving with
        the shaped velocity (GUID_OPTIONS 0 stabilises position), held where the tilt limit
        binds (`shaping.hold_at_limit`); elsewhere the target follows the vehicle."""
        ap, p, v = self.autopilot, state.p_ned_m[:2], state.v_ned_mps[:2]
        pt = self._p_target_ne_m
        if pt is None or ap.mode != Mode.GUIDED or ap.guided_sub != GuidedSub.VELOCITY:
            pt = (p[0], p[1])
        a0, a1 = state.a_cmd_ned_mps2[:2]
        at_limit = math.hypot(a0, a1) >= self.dyn_params.accel_xy_max_mps2 * (1.0 - 1e-9)
        limit = (a0, a1) if at_limit else (0.0, 0.0)
        sh, pt = hold_at_limit(
            prev, sh, pt, p, v, limit, self._kp_pos_per_s, TICK_S, self._pos_error_max_m
        )
        self._shaped, self._p_target_ne_m = sh, pt
        (vt0, vt1), (at0, at1) = sh
        kpos = self._kp_pos_per_s
        return (
            vt0 + kpos * (pt[0] - p[0]) + at0 / kp,
            vt1 + kpos * (pt[1] - p[1]) + at1 / kp,
            c2,
        )

    def _travel_yaw(self) -> float | None:
        """WP_YAW_BEHAVIOR >= 1 in GUIDED velocity control without a yaw: ArduCopter faces the
        direction of its target velocity once it exceeds 5 % of WPNAV_SPEED
        (AC_PosControl::calculate_yaw_and_rate_yaw, the yaw of AutoYaw's LOOK_AT_NEXT_WP)."""
        ap, sh = self.autopilot, self._shaped
        if sh is None or ap.mode != Mode.GUIDED or ap.guided_sub != GuidedSub.VELOCITY:
            return None
        vt0, vt1 = sh.v_ne_mps
        if math.hypot(vt0, vt1) <= self._yaw_follow_min_mps:
            return None
        return math.atan2(vt1, vt0)

    def tick(self) -> None:
        """Advance one physics step (1/PHYSICS_RATE_HZ s)."""
        if self._version != self.params.version:
            self.params_changed()
        t = self.tick_count * TICK_US * 1e-6  # t_s
        s = self._state
        wind = self.wind.sample(t, s.p_ned_m, s.v_ned_mps)
        v_cmd, yaw_target, yaw_rate, motors_on = self.autopilot.update(t, s)
        v_cmd = self._shape(v_cmd, s, motors_on)
        if self._response is not None:
            v_cmd = self._response.command(
                v_cmd, s, motors_on, TICK_S, self.dyn_params.velocity_gain_per_s
            )
        if self._yaw_follows and yaw_target is None and yaw_rate is None:
            yaw_target = self._travel_yaw()
        self._state = s = advance(
            s, v_cmd, wind, self.dyn_params, TICK_S, yaw_target, yaw_rate, motors_on
        )
        self.wind_ned_mps = wind
        self.tick_count += 1
        self.new_fixes = self.gps.poll(self.tick_count * TICK_US * 1e-6, s)
        if self.new_fixes:
            self.latest_fix = self.new_fixes[-1]
