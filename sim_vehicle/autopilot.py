"""Autopilot logic: modes, arming, take-off, land, RTL, GUIDED/OFFBOARD targets, failsafes.

ArduCopter's by default; the flavour (modes.py) says where PX4's rules differ (take-off through
AUTO.TAKEOFF, OFFBOARD's setpoint stream and its loss failsafe, the mode after disarming).

Pure: no sockets, no clocks; every call gets the simulated time t_s (s since boot) and the true
vehicle state. Outputs are control commands for dynamics.step (`update`, at every physics tick)
and STATUSTEXTs (drain_texts()). Targets and holds are 3-tuples of floats (`dynamics.Vec3`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

from sim_vehicle.dynamics import ZERO3, Vec3, VehicleState, vec3
from sim_vehicle.modes import ARDUCOPTER, Flavour, Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import GuidedSetpoint, SetpointKind

# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED, IN_PROGRESS = 0, 1, 2, 3, 4, 5
# MAV_SEVERITY
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6

FORCE_ARM_MAGIC = 2989
FORCE_DISARM_MAGIC = 21196
LAND_HIGH_ALT_M = 10.0
TAKEOFF_DONE_TOL_M = 0.2
RTL_ARRIVE_TOL_M = 2.0


class GuidedSub(enum.Enum):
    IDLE = "idle"  # on the ground, waiting for take-off
    TAKEOFF = "takeoff"
    VELOCITY = "velocity"
    POSITION = "position"
    POSVEL = "posvel"


class RtlPhase(enum.Enum):
    CLIMB = "climb"
    RETURN = "return"
    LAND = "land"


class Control(NamedTuple):
    """What the vehicle's inner loops are asked to do this tick (NED m/s, rad, rad/s)."""

    v_cmd_ned_mps: Vec3
    yaw_target_rad: float | None
    yaw_rate_cmd_radps: float | None
    motors_on: bool


class StatusText(NamedTuple):
    """A STATUSTEXT to send: MAV_SEVERITY and at most 50 characters."""

    severity: int
    text: str


@dataclass(frozen=True, kw_only=True)
class TargetEcho:
    """Active GUIDED target for POSITION_TARGET_LOCAL_NED (NaN-free; type_mask says what is used)."""

    type_mask: int
    p_ned_m: Vec3
    v_ned_mps: Vec3
    yaw_rad: float
    yaw_rate_radps: float


class _Params:
    """The parameters the tick reads, taken from the store once per store version."""

    def __init__(self, p: ParamStore) -> None:
        self.store, self.version = p, p.version
        self.fs_gcs_enable = int(p["FS_GCS_ENABLE"])
        self.fs_gcs_timeout = p["FS_GCS_TIMEOUT"]
        self.disarm_delay = p["DISARM_DELAY"]
        self.guid_timeout = p["GUID_TIMEOUT"]
        self.wpnav_accel = p["WPNAV_ACCEL"]
        self.posxy_p = p["PSC_POSXY_P"]
        self.posz_p = p["PSC_POSZ_P"]
        self.wpnav_speed = p["WPNAV_SPEED"]
        self.land_speed_high = p["LAND_SPEED_HIGH"] or p["WPNAV_SPEED_DN"]
        self.land_speed = p["LAND_SPEED"]
        # PX4's (params of the PX4 flavour only; ArduCopter's values where it has none)
        self.land_alt1 = p.lookup("MPC_LAND_ALT1", LAND_HIGH_ALT_M)
        self.land_alt2 = p.lookup("MPC_LAND_ALT2", LAND_HIGH_ALT_M)
        self.tko_speed = p.lookup("MPC_TKO_SPEED", p["WPNAV_SPEED_UP"] / 100.0)
        self.tko_ramp_s = p.lookup("MPC_TKO_RAMP_T", 0.0)
        self.of_loss_t = p.lookup("COM_OF_LOSS_T", math.inf)
        self.obl_act = int(p.lookup("COM_OBL_RC_ACT", 0))
        self.disarm_land_s = p.lookup("COM_DISARM_LAND", 0.0)  # ArduCopter: at touchdown


class Autopilot:
    """Mode/arming state machine with an ArduCopter flavour. Mutable; time passed in."""

    def __init__(self, params: ParamStore, *, flavour: Flavour = ARDUCOPTER) -> None:
        self.params = params
        self.flavour = flavour
        self.mode: Mode = flavour.boot_mode
        self.armed = False
        self.failsafe_gcs = False
        self.failsafe_offboard = False  # PX4: OFFBOARD setpoints lost (COM_OF_LOSS_T)
        self._user_mode: Mode | None = None  # the mode last selected by a client
        self._last_sp: GuidedSetpoint | None = None  # PX4's offboard signal: the latest setpoint
        self._last_sp_t_s = -math.inf
        self._takeoff_t0_s: float | None = None  # PX4 AUTO.TAKEOFF: when the climb began
        self._texts: list[StatusText] = []
        self._last_gcs_s: float | None = None
        self._landed_since_s: float | None = None
        self._guided = GuidedSub.IDLE
        self._target_p: Vec3 | None = None
        self._target_v: Vec3 | None = None
        self._target_v_t_s = 0.0
        self._yaw_target: float | None = None
        self._yaw_rate: float | None = None
        self._hold_p: Vec3 | None = None  # LOITER / LAND horizontal hold
        self._rtl_phase = RtlPhase.CLIMB
        self._rtl_alt_m = 0.0
        self._timed_out = False
        self._v_out: Vec3 = ZERO3  # last velocity command (for WPNAV_ACCEL shaping)
        self._t_last_s: float | None = None
        self._p = _Params(params)

    # ---------------------------------------------------------------- outputs
    def drain_texts(self) -> list[StatusText]:
        out, self._texts = self._texts, []
        return out

    def _say(self, severity: int, text: str) -> None:
        self._texts.append(StatusText(severity=severity, text=text[:50]))

    @property
    def failsafe(self) -> bool:
        """A failsafe is active (HEARTBEAT system_status CRITICAL)."""
        return self.failsafe_gcs or self.failsafe_offboard

    def prearm_ok(self, t_s: float) -> bool:
        """The mode allows arming now (PX4 reports system_status UNINIT otherwise): not OFFBOARD
        without its setpoints."""
        fl = self.flavour
        return not (fl.offboard_stream and self.mode == Mode.GUIDED and not self.armed) or (
            self.offboard_signal(t_s)
        )

    def offboard_signal(self, t_s: float) -> bool:
        """PX4: a setpoint arrived within COM_OF_LOSS_T."""
        return t_s - self._last_sp_t_s <= self._p.of_loss_t

    # ---------------------------------------------------------------- inputs
    def gcs_heartbeat(self, t_s: float) -> None:
        """A heartbeat (or lockstep step) from a ground station arrived at sim time t_s."""
        self._last_gcs_s = t_s
        if self.failsafe_gcs:
            self.failsafe_gcs = False
            self._say(SEV_NOTICE, "GCS Failsafe Cleared")

    def set_mode(self, number: int, t_s: float, state: VehicleState) -> int:
        """Switch to ArduCopter mode `number`; returns a MAV_RESULT."""
        mode = self.flavour.mode_from_number(number)
        if mode is None:
            self._say(SEV_WARNING, f"Flight mode change failed: unknown mode {number}")
            return DENIED
        fl = self.flavour
        if fl.offboard_stream and mode == Mode.GUIDED and mode != self.mode and self.armed:
            if not self.offboard_signal(t_s):  # PX4: OFFBOARD needs its setpoints first
                self._say(SEV_CRITICAL, "Switching to Offboard is currently not available")
                return TEMPORARILY_REJECTED
        self._user_mode = mode
        self.failsafe_offboard = False  # a client's mode change takes over from the failsafe
        if mode != self.mode:  # like ArduCopter, re-selecting the current mode changes nothing
            self._enter_mode(mode, state.p_ned_m, state.landed)
            if fl.offboard_stream and mode == Mode.GUIDED and self._last_sp is not None:
                self._apply_setpoint(self._last_sp, self._last_sp_t_s, state)  # at once
        return ACCEPTED

    def _enter_mode(self, mode: Mode, p: Vec3, landed: bool) -> None:
        self.mode = mode
        self._takeoff_t0_s = None
        self._yaw_target = None
        self._yaw_rate = None
        if mode == Mode.GUIDED:
            if landed:
                self._guided = GuidedSub.IDLE
            else:  # hold where we are
                self._guided = GuidedSub.POSITION
                self._target_p = p
        elif mode in (Mode.LOITER, Mode.LAND, Mode.POSHOLD, Mode.TAKEOFF):
            self._hold_p = p
        elif mode == Mode.RTL:
            self._rtl_phase = RtlPhase.CLIMB
            rtl_alt = self.params["RTL_ALT_M"]
            self._rtl_alt_m = max(rtl_alt, -p[2]) if rtl_alt > 0 else -p[2]
            self._hold_p = p

    def arm(self, arm: bool, force: bool, t_s: float, state: VehicleState) -> int:
        if arm:
            if self.armed:
                return ACCEPTED
            if not force and self.mode not in self.flavour.armable_modes:
                self._say(SEV_CRITICAL, f"Arm: Mode not armable ({self.mode.name})")
                return FAILED
            if not force and not state.landed:
                return FAILED
            if self.flavour.offboard_stream and self.mode == Mode.GUIDED:
                if not force and not self.offboard_signal(t_s):  # PX4: OFFBOARD without setpoints
                    self._say(SEV_CRITICAL, self.flavour.prearm_text)
                    return TEMPORARILY_REJECTED
            self.armed = True
            self._landed_since_s = t_s if state.landed else None
            self._say(SEV_INFO, "Arming motors")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        if not force and not state.landed:
            self._say(SEV_CRITICAL, "Disarm: vehicle is flying")
            return FAILED
        self._disarm("Disarming motors")
        return ACCEPTED

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._guided = GuidedSub.IDLE
        self._landed_since_s = None
        self._say(SEV_INFO, why)
        if self.flavour.return_to_user_mode and self._user_mode is not None:
            self.mode = self._user_mode  # PX4: back to the mode last selected

    def takeoff(self, alt_m: float, t_s: float, state: VehicleState) -> int:
        """NAV_TAKEOFF: alt_m above home. FAILED unless GUIDED, armed and landed."""
        if not (math.isfinite(alt_m) and 0.0 < alt_m <= 1000.0):
            return DENIED
        if self.flavour.takeoff_mode is not None:  # PX4: AUTO.TAKEOFF, armed or not
            if not state.landed:
                return FAILED
            p0, p1, _ = state.p_ned_m
            self._enter_mode(self.flavour.takeoff_mode, (p0, p1, float(-alt_m)), True)
            self._say(SEV_INFO, f"Takeoff to {alt_m:.1f} m")
            return ACCEPTED
        if self.mode != Mode.GUIDED or not self.armed or not state.landed:
            return FAILED
        self._guided = GuidedSub.TAKEOFF
        p0, p1, _ = state.p_ned_m
        self._target_p = (p0, p1, float(-alt_m))
        self._say(SEV_INFO, f"Takeoff to {alt_m:.1f} m")
        return ACCEPTED

    def land(self, t_s: float, state: VehicleState) -> int:
        self.failsafe_offboard = False  # a client's LAND takes over from the failsafe
        self._enter_mode(Mode.LAND, state.p_ned_m, state.landed)
        return ACCEPTED

    def setpoint(self, sp: GuidedSetpoint, t_s: float, state: VehicleState) -> str:
        """Apply a decoded SET_POSITION_TARGET_LOCAL_NED. Returns what happened:
        'ignored-mode', 'ignored-landed', 'ignored', 'hold' or 'accepted'."""
        if self.flavour.offboard_stream and sp.kind != SetpointKind.IGNORED:
            self._last_sp, self._last_sp_t_s = sp, t_s  # PX4's offboard signal, in any mode
        if self.mode != Mode.GUIDED:
            return "ignored-mode"
        return self._apply_setpoint(sp, t_s, state)

    def _apply_setpoint(self, sp: GuidedSetpoint, t_s: float, state: VehicleState) -> str:
        if not self.armed or state.landed or self._guided == GuidedSub.IDLE:
            return "ignored-landed"
        if sp.kind == SetpointKind.IGNORED:
            return "ignored"
        if sp.kind == SetpointKind.HOLD:
            self._say(SEV_WARNING, f"Setpoint rejected: {sp.reason}")
            self._stop(t_s)
            return "hold"
        self._yaw_target = sp.yaw_rad
        self._yaw_rate = sp.yaw_rate_radps
        if sp.kind == SetpointKind.VELOCITY:
            self._guided = GuidedSub.VELOCITY
            self._target_v = vec3(sp.v_ned_mps, "v_ned_mps")
        elif sp.kind == SetpointKind.POSITION:
            self._guided = GuidedSub.POSITION
            self._target_p = vec3(sp.p_ned_m, "p_ned_m")
        else:
            self._guided = GuidedSub.POSVEL
            self._target_p = vec3(sp.p_ned_m, "p_ned_m")
            self._target_v = vec3(sp.v_ned_mps, "v_ned_mps")
        self._target_v_t_s = t_s
        self._timed_out = False
        return "accepted"

    def _stop(self, t_s: float) -> None:
        """Stop and hold: zero velocity target in GUIDED."""
        self._guided = GuidedSub.VELOCITY
        self._target_v = ZERO3
        self._target_v_t_s = t_s
        self._yaw_target = self._yaw_rate = None

    # ---------------------------------------------------------------- state queries
    @property
    def guided_sub(self) -> GuidedSub:
        return self._guided

    def landed_state(self, state: VehicleState) -> int:
        """MAV_LANDED_STATE: 1 on ground, 2 in air, 3 taking off, 4 landing."""
        if state.landed:
            return 1
        if self.mode == Mode.GUIDED and self._guided == GuidedSub.TAKEOFF:
            return 3
        if self.mode == Mode.TAKEOFF:
            return 3
        if self.mode == Mode.LAND or (self.mode == Mode.RTL and self._rtl_phase == RtlPhase.LAND):
            return 4
        return 2

    def target_echo(self, state: VehicleState) -> TargetEcho | None:
        """The active GUIDED target, or None outside GUIDED."""
        if self.mode != Mode.GUIDED:
            return None
        mask = 0b111 << 6  # accelerations never used
        p = self._target_p if self._target_p is not None else ZERO3
        v = ZERO3
        if self._guided in (GuidedSub.POSITION, GuidedSub.TAKEOFF, GuidedSub.IDLE):
            mask |= 0b111 << 3
        elif self._guided == GuidedSub.VELOCITY:
            mask |= 0b111
            v = self._target_v if not self._timed_out else ZERO3
        else:
            v = self._target_v if not self._timed_out else ZERO3
        if self._yaw_target is None:
            mask |= 1 << 10
        if self._yaw_rate is None:
            mask |= 1 << 11
        return TargetEcho(
            type_mask=mask,
            p_ned_m=p,
            v_ned_mps=v,
            yaw_rad=self._yaw_target or 0.0,
            yaw_rate_radps=self._yaw_rate or 0.0,
        )

    # ---------------------------------------------------------------- the tick
    def _pos_ctrl(self, target: Vec3, p: Vec3, v_ff: Vec3 | None = None) -> Vec3:
        """Position loop -> velocity command: P on position, limited to WPNAV speeds."""
        pp = self._p
        kxy = pp.posxy_p
        v0, v1, v2 = (
            kxy * (target[0] - p[0]),
            kxy * (target[1] - p[1]),
            pp.posz_p * (target[2] - p[2]),
        )
        vmax = pp.wpnav_speed / 100.0
        h = math.hypot(v0, v1)
        if h > vmax:
            k = vmax / h
            v0, v1 = v0 * k, v1 * k
        if v_ff is not None:
            v0, v1, v2 = v0 + v_ff[0], v1 + v_ff[1], v2 + v_ff[2]
        return v0, v1, v2

    def _descent_rate_mps(self, p_d_m: float) -> float:
        """Above alt1 the high rate, at or below alt2 LAND_SPEED, linear between (PX4's
        MPC_LAND_ALT1/2; ArduCopter's step at 10 m is alt1 = alt2 = 10)."""
        pp = self._p
        alt = -p_d_m
        if alt > pp.land_alt1:
            return pp.land_speed_high / 100.0
        if alt <= pp.land_alt2:
            return pp.land_speed / 100.0
        hi, lo = pp.land_speed_high / 100.0, pp.land_speed / 100.0
        return lo + (hi - lo) * (alt - pp.land_alt2) / (pp.land_alt1 - pp.land_alt2)

    def update(self, t_s: float, state: VehicleState) -> Control:
        """Run the autopilot at sim time t_s with the true state; returns the control."""
        if self._p.version != self.params.version or self._p.store is not self.params:
            self._p = _Params(self.params)  # the parameters the tick's helpers read
        p, landed = state.p_ned_m, state.landed
        self._check_failsafes(t_s, p, landed)
        self._check_landed(t_s, landed)
        if not self.armed:
            self._v_out, self._t_last_s = ZERO3, t_s
            return Control(ZERO3, None, None, False)
        v_cmd = ZERO3
        yaw_target, yaw_rate = self._yaw_target, self._yaw_rate  # as this tick began
        mode = self.mode
        if mode == Mode.GUIDED:
            v_cmd = self._guided_velocity(t_s, p, landed)
        elif mode == Mode.LOITER or mode == Mode.POSHOLD:
            v_cmd = self._pos_ctrl(self._hold_p, p) if not landed else ZERO3
        elif mode == Mode.TAKEOFF:
            v_cmd = self._takeoff_velocity(t_s, p)
        elif mode == Mode.LAND:
            v_cmd = self._land_velocity(p, landed)
        elif mode == Mode.RTL:
            v_cmd = self._rtl_velocity(p, landed)
        # STABILIZE and BRAKE without pilot input: stop (zero velocity), hold altitude.
        return Control(self._shape(v_cmd, t_s), yaw_target, yaw_rate, True)

    def _shape(self, v_cmd: Vec3, t_s: float) -> Vec3:
        """Limit how fast autopilot navigation changes the horizontal velocity command
        (WPNAV_ACCEL). GUIDED velocity setpoints pass unshaped: the GCS owns their dynamics."""
        dt = 0.0 if self._t_last_s is None else t_s - self._t_last_s
        self._t_last_s = t_s
        direct = self.mode == Mode.GUIDED and self._guided == GuidedSub.VELOCITY
        if not direct and dt > 0.0:
            c0, c1, c2 = v_cmd
            o0, o1, _ = self._v_out
            d0, d1 = c0 - o0, c1 - o1
            lim = self._p.wpnav_accel / 100.0 * dt
            n = math.hypot(d0, d1)
            if n > lim:
                k = lim / n
                v_cmd = (o0 + d0 * k, o1 + d1 * k, c2)
        self._v_out = v_cmd
        return v_cmd

    def _guided_velocity(self, t_s: float, p: Vec3, landed: bool) -> Vec3:
        sub = self._guided
        if sub == GuidedSub.IDLE or landed and sub != GuidedSub.TAKEOFF:
            return ZERO3
        if sub == GuidedSub.TAKEOFF:
            v0, v1, v2 = self._pos_ctrl(self._target_p, p)
            if -p[2] >= -self._target_p[2] - TAKEOFF_DONE_TOL_M:
                self._guided = GuidedSub.POSITION
                self._say(SEV_INFO, "Takeoff complete")
            else:  # climb at least gently so that the vehicle leaves the ground
                v2 = min(v2, -0.5)
            return v0, v1, v2
        timeout = self._p.guid_timeout
        fresh = (t_s - self._target_v_t_s) <= timeout
        if sub in (GuidedSub.VELOCITY, GuidedSub.POSVEL) and not fresh and not self._timed_out:
            self._timed_out = True
            self._yaw_rate = None
        if sub == GuidedSub.VELOCITY:
            return ZERO3 if self._timed_out else self._target_v
        if sub == GuidedSub.POSITION:
            return self._pos_ctrl(self._target_p, p)
        v_ff = None if self._timed_out else self._target_v
        return self._pos_ctrl(self._target_p, p, v_ff)

    def _takeoff_velocity(self, t_s: float, p: Vec3) -> Vec3:
        """PX4 AUTO.TAKEOFF: climb to the target over the take-off point at up to MPC_TKO_SPEED,
        that limit ramped up from 0 over MPC_TKO_RAMP_T (FlightTaskAuto's take-off ramp), then
        AUTO.LOITER there."""
        if self._takeoff_t0_s is None:
            self._takeoff_t0_s = t_s
        target = self._hold_p
        v0, v1, v2 = self._pos_ctrl(target, p)
        if -p[2] >= -target[2] - TAKEOFF_DONE_TOL_M:
            self._enter_mode(Mode.LOITER, target, False)
            return v0, v1, v2
        pp = self._p
        ramp = 1.0 if pp.tko_ramp_s <= 0.0 else min((t_s - self._takeoff_t0_s) / pp.tko_ramp_s, 1.0)
        return v0, v1, min(max(v2, -pp.tko_speed * ramp), -0.5)

    def _land_velocity(self, p: Vec3, landed: bool) -> Vec3:
        if landed:
            return ZERO3
        v0, v1, _ = self._pos_ctrl((self._hold_p[0], self._hold_p[1], p[2]), p)
        return v0, v1, self._descent_rate_mps(p[2])

    def _rtl_velocity(self, p: Vec3, landed: bool) -> Vec3:
        if landed:
            return ZERO3
        if self._rtl_phase == RtlPhase.CLIMB:
            target = (self._hold_p[0], self._hold_p[1], -self._rtl_alt_m)
            if -p[2] >= self._rtl_alt_m - 0.5:
                self._rtl_phase = RtlPhase.RETURN
            return self._pos_ctrl(target, p)
        if self._rtl_phase == RtlPhase.RETURN:
            target = (0.0, 0.0, -self._rtl_alt_m)
            if math.hypot(p[0], p[1]) < RTL_ARRIVE_TOL_M:
                self._rtl_phase = RtlPhase.LAND
                self._hold_p = ZERO3
            return self._pos_ctrl(target, p)
        v0, v1, _ = self._pos_ctrl((0.0, 0.0, p[2]), p)
        return v0, v1, self._descent_rate_mps(p[2])

    def _check_landed(self, t_s: float, landed: bool) -> None:
        if not self.armed:
            return
        if not landed:
            self._landed_since_s = None
            return
        landing = self.mode == Mode.LAND or self.mode == Mode.RTL
        delay_land = self._p.disarm_land_s  # PX4's COM_DISARM_LAND; ArduCopter: at touchdown
        if self._landed_since_s is None:
            self._landed_since_s = t_s
            if landing and delay_land <= 0.0:
                self._disarm("Landed: disarming")
                return
        if landing and delay_land > 0.0 and t_s - self._landed_since_s >= delay_land:
            self._disarm("Landed: disarming")
            return
        if self.mode == Mode.GUIDED and self._guided == GuidedSub.TAKEOFF:
            return
        if self.mode == Mode.TAKEOFF:
            return
        if self.mode == Mode.GUIDED and self._guided != GuidedSub.IDLE:
            self._guided = GuidedSub.IDLE  # touched down in GUIDED (e.g. descending velocity)
        delay = self._p.disarm_delay
        if delay > 0 and t_s - self._landed_since_s >= delay:
            self._disarm("Auto-disarm: landed")

    def _check_offboard_loss(self, t_s: float, p: Vec3, landed: bool) -> None:
        """PX4: OFFBOARD, armed and flying, no setpoint for COM_OF_LOSS_T -> COM_OBL_RC_ACT
        (0-2 position hold, 3 RTL, 4 LAND, 5 Hold), system_status CRITICAL until a client
        selects a mode (commander's failsafe framework, src/modules/commander/failsafe/)."""
        if self.mode != Mode.GUIDED or not self.armed or landed:
            return
        if self.offboard_signal(t_s):  # the SITL: POSCTL within 1.0 s of the last setpoint
            return
        self.failsafe_offboard = True
        action = {3: Mode.RTL, 4: Mode.LAND, 5: Mode.LOITER}.get(self._p.obl_act, Mode.POSHOLD)
        self._enter_mode(action, p, landed)
        self._say(SEV_CRITICAL, "Failsafe activated: no offboard signal")

    def _check_failsafes(self, t_s: float, p: Vec3, landed: bool) -> None:
        pp = self._p
        if self.flavour.offboard_stream:
            self._check_offboard_loss(t_s, p, landed)
        enable = pp.fs_gcs_enable
        if enable == 0 or self._last_gcs_s is None or self.failsafe_gcs:
            return
        if t_s - self._last_gcs_s <= pp.fs_gcs_timeout:
            return
        if not self.armed:
            return
        self.failsafe_gcs = True
        if landed:
            self._disarm("GCS Failsafe: disarming on ground")
            return
        if self.mode == Mode.LAND:
            self._say(SEV_CRITICAL, "GCS Failsafe: already landing")
            return
        action = Mode.RTL if enable in (1, 3, 6) else Mode.LAND
        self._enter_mode(action, p, landed)
        self._say(SEV_CRITICAL, f"GCS Failsafe: {action.name}")
