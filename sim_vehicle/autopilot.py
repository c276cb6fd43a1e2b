"""ArduCopter-like autopilot logic: modes, arming, take-off, land, RTL, GUIDED targets, failsafes.

Pure: no sockets, no clocks; every call gets the simulated time t_s (s since boot) and the true
vehicle state. Outputs are control commands for dynamics.step and STATUSTEXTs (drain_texts()).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from sim_vehicle.dynamics import VehicleState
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


@dataclass(frozen=True, kw_only=True)
class Control:
    """What the vehicle's inner loops are asked to do this tick (NED m/s, rad, rad/s)."""

    v_cmd_ned_mps: np.ndarray
    yaw_target_rad: float | None
    yaw_rate_cmd_radps: float | None
    motors_on: bool


@dataclass(frozen=True, kw_only=True)
class StatusText:
    severity: int
    text: str


@dataclass(frozen=True, kw_only=True)
class TargetEcho:
    """Active GUIDED target for POSITION_TARGET_LOCAL_NED (NaN-free; type_mask says what is used)."""

    type_mask: int
    p_ned_m: np.ndarray
    v_ned_mps: np.ndarray
    yaw_rad: float
    yaw_rate_radps: float


class Autopilot:
    """Mode/arming state machine with an ArduCopter flavour. Mutable; time passed in."""

    def __init__(self, params: ParamStore, *, flavour: Flavour = ARDUCOPTER) -> None:
        self.params = params
        self.flavour = flavour
        self.mode: Mode = flavour.boot_mode
        self.armed = False
        self.failsafe_gcs = False
        self._texts: list[StatusText] = []
        self._last_gcs_s: float | None = None
        self._landed_since_s: float | None = None
        self._guided = GuidedSub.IDLE
        self._target_p: np.ndarray | None = None
        self._target_v: np.ndarray | None = None
        self._target_v_t_s = 0.0
        self._yaw_target: float | None = None
        self._yaw_rate: float | None = None
        self._hold_p: np.ndarray | None = None  # LOITER / LAND horizontal hold
        self._rtl_phase = RtlPhase.CLIMB
        self._rtl_alt_m = 0.0
        self._timed_out = False
        self._v_out = np.zeros(3)  # last velocity command (for WPNAV_ACCEL shaping)
        self._t_last_s: float | None = None

    # ---------------------------------------------------------------- outputs
    def drain_texts(self) -> list[StatusText]:
        out, self._texts = self._texts, []
        return out

    def _say(self, severity: int, text: str) -> None:
        self._texts.append(StatusText(severity=severity, text=text[:50]))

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
        if mode != self.mode:  # like ArduCopter, re-selecting the current mode changes nothing
            self._enter_mode(mode, t_s, state)
        return ACCEPTED

    def _enter_mode(self, mode: Mode, t_s: float, state: VehicleState) -> None:
        self.mode = mode
        p = np.array(state.p_ned_m, dtype=float)
        self._yaw_target = None
        self._yaw_rate = None
        if mode == Mode.GUIDED:
            if state.landed:
                self._guided = GuidedSub.IDLE
            else:  # hold where we are
                self._guided = GuidedSub.POSITION
                self._target_p = p
        elif mode in (Mode.LOITER, Mode.LAND):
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

    def takeoff(self, alt_m: float, t_s: float, state: VehicleState) -> int:
        """NAV_TAKEOFF: alt_m above home. FAILED unless GUIDED, armed and landed."""
        if not (math.isfinite(alt_m) and 0.0 < alt_m <= 1000.0):
            return DENIED
        if self.mode != Mode.GUIDED or not self.armed or not state.landed:
            return FAILED
        self._guided = GuidedSub.TAKEOFF
        self._target_p = np.array([state.p_ned_m[0], state.p_ned_m[1], -alt_m])
        self._say(SEV_INFO, f"Takeoff to {alt_m:.1f} m")
        return ACCEPTED

    def land(self, t_s: float, state: VehicleState) -> int:
        self._enter_mode(Mode.LAND, t_s, state)
        return ACCEPTED

    def setpoint(self, sp: GuidedSetpoint, t_s: float, state: VehicleState) -> str:
        """Apply a decoded SET_POSITION_TARGET_LOCAL_NED. Returns what happened:
        'ignored-mode', 'ignored-landed', 'ignored', 'hold' or 'accepted'."""
        if self.mode != Mode.GUIDED:
            return "ignored-mode"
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
            self._target_v = sp.v_ned_mps
        elif sp.kind == SetpointKind.POSITION:
            self._guided = GuidedSub.POSITION
            self._target_p = sp.p_ned_m
        else:
            self._guided = GuidedSub.POSVEL
            self._target_p = sp.p_ned_m
            self._target_v = sp.v_ned_mps
        self._target_v_t_s = t_s
        self._timed_out = False
        return "accepted"

    def _stop(self, t_s: float) -> None:
        """Stop and hold: zero velocity target in GUIDED."""
        self._guided = GuidedSub.VELOCITY
        self._target_v = np.zeros(3)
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
        if self.mode == Mode.LAND or (self.mode == Mode.RTL and self._rtl_phase == RtlPhase.LAND):
            return 4
        return 2

    def target_echo(self, state: VehicleState) -> TargetEcho | None:
        """The active GUIDED target, or None outside GUIDED."""
        if self.mode != Mode.GUIDED:
            return None
        mask = 0b111 << 6  # accelerations never used
        p = self._target_p if self._target_p is not None else np.zeros(3)
        v = np.zeros(3)
        if self._guided in (GuidedSub.POSITION, GuidedSub.TAKEOFF, GuidedSub.IDLE):
            mask |= 0b111 << 3
        elif self._guided == GuidedSub.VELOCITY:
            mask |= 0b111
            v = self._target_v if not self._timed_out else np.zeros(3)
        else:
            v = self._target_v if not self._timed_out else np.zeros(3)
        if self._yaw_target is None:
            mask |= 1 << 10
        if self._yaw_rate is None:
            mask |= 1 << 11
        return TargetEcho(
            type_mask=mask,
            p_ned_m=np.asarray(p, float),
            v_ned_mps=np.asarray(v, float),
            yaw_rad=self._yaw_target or 0.0,
            yaw_rate_radps=self._yaw_rate or 0.0,
        )

    # ---------------------------------------------------------------- the tick
    def _pos_ctrl(self, target: np.ndarray, state: VehicleState, v_ff=None) -> np.ndarray:
        """Position loop -> velocity command: P on position, limited to WPNAV speeds."""
        e = np.asarray(target, float) - state.p_ned_m
        v = np.array(
            [
                self.params["PSC_POSXY_P"] * e[0],
                self.params["PSC_POSXY_P"] * e[1],
                self.params["PSC_POSZ_P"] * e[2],
            ]
        )
        vmax = self.params["WPNAV_SPEED"] / 100.0
        h = math.hypot(v[0], v[1])
        if h > vmax:
            v[:2] *= vmax / h
        if v_ff is not None:
            v = v + v_ff
        return v

    def _descent_rate_mps(self, state: VehicleState) -> float:
        alt = -float(state.p_ned_m[2])
        if alt > LAND_HIGH_ALT_M:
            high = self.params["LAND_SPEED_HIGH"] or self.params["WPNAV_SPEED_DN"]
            return high / 100.0
        return self.params["LAND_SPEED"] / 100.0

    def update(self, t_s: float, state: VehicleState) -> Control:
        """Run the autopilot at sim time t_s with the true state; returns the control."""
        self._check_failsafes(t_s, state)
        self._check_landed(t_s, state)
        zero = np.zeros(3)
        if not self.armed:
            self._v_out, self._t_last_s = np.zeros(3), t_s
            return Control(
                v_cmd_ned_mps=zero, yaw_target_rad=None, yaw_rate_cmd_radps=None, motors_on=False
            )
        v_cmd = zero
        yaw_t, yaw_r = self._yaw_target, self._yaw_rate
        if self.mode == Mode.GUIDED:
            v_cmd = self._guided_velocity(t_s, state)
        elif self.mode == Mode.LOITER:
            v_cmd = self._pos_ctrl(self._hold_p, state) if not state.landed else zero
        elif self.mode == Mode.LAND:
            v_cmd = self._land_velocity(state)
        elif self.mode == Mode.RTL:
            v_cmd = self._rtl_velocity(state)
        # STABILIZE and BRAKE without pilot input: stop (zero velocity), hold altitude.
        v_cmd = self._shape(v_cmd, t_s)
        return Control(
            v_cmd_ned_mps=v_cmd, yaw_target_rad=yaw_t, yaw_rate_cmd_radps=yaw_r, motors_on=True
        )

    def _shape(self, v_cmd: np.ndarray, t_s: float) -> np.ndarray:
        """Limit how fast autopilot navigation changes the horizontal velocity command
        (WPNAV_ACCEL). GUIDED velocity setpoints pass unshaped: the GCS owns their dynamics."""
        dt = 0.0 if self._t_last_s is None else t_s - self._t_last_s
        self._t_last_s = t_s
        direct = self.mode == Mode.GUIDED and self._guided == GuidedSub.VELOCITY
        if not direct and dt > 0.0:
            v_cmd = np.array(v_cmd, dtype=float)
            dv = v_cmd[:2] - self._v_out[:2]
            lim = self.params["WPNAV_ACCEL"] / 100.0 * dt
            n = math.hypot(dv[0], dv[1])
            if n > lim:
                v_cmd[:2] = self._v_out[:2] + dv * (lim / n)
        self._v_out = np.asarray(v_cmd, dtype=float)
        return v_cmd

    def _guided_velocity(self, t_s: float, state: VehicleState) -> np.ndarray:
        sub = self._guided
        if sub == GuidedSub.IDLE or state.landed and sub != GuidedSub.TAKEOFF:
            return np.zeros(3)
        if sub == GuidedSub.TAKEOFF:
            v = self._pos_ctrl(self._target_p, state)
            if -state.p_ned_m[2] >= -self._target_p[2] - TAKEOFF_DONE_TOL_M:
                self._guided = GuidedSub.POSITION
                self._say(SEV_INFO, "Takeoff complete")
            else:  # climb at least gently so that the vehicle leaves the ground
                v[2] = min(v[2], -0.5)
            return v
        timeout = self.params["GUID_TIMEOUT"]
        fresh = (t_s - self._target_v_t_s) <= timeout
        if sub in (GuidedSub.VELOCITY, GuidedSub.POSVEL) and not fresh and not self._timed_out:
            self._timed_out = True
            self._yaw_rate = None
        if sub == GuidedSub.VELOCITY:
            return np.zeros(3) if self._timed_out else np.array(self._target_v, float)
        if sub == GuidedSub.POSITION:
            return self._pos_ctrl(self._target_p, state)
        v_ff = None if self._timed_out else self._target_v
        return self._pos_ctrl(self._target_p, state, v_ff)

    def _land_velocity(self, state: VehicleState) -> np.ndarray:
        if state.landed:
            return np.zeros(3)
        v = self._pos_ctrl(np.array([self._hold_p[0], self._hold_p[1], state.p_ned_m[2]]), state)
        v[2] = self._descent_rate_mps(state)
        return v

    def _rtl_velocity(self, state: VehicleState) -> np.ndarray:
        if state.landed:
            return np.zeros(3)
        if self._rtl_phase == RtlPhase.CLIMB:
            target = np.array([self._hold_p[0], self._hold_p[1], -self._rtl_alt_m])
            if -state.p_ned_m[2] >= self._rtl_alt_m - 0.5:
                self._rtl_phase = RtlPhase.RETURN
            return self._pos_ctrl(target, state)
        if self._rtl_phase == RtlPhase.RETURN:
            target = np.array([0.0, 0.0, -self._rtl_alt_m])
            if math.hypot(state.p_ned_m[0], state.p_ned_m[1]) < RTL_ARRIVE_TOL_M:
                self._rtl_phase = RtlPhase.LAND
                self._hold_p = np.zeros(3)
            return self._pos_ctrl(target, state)
        v = self._pos_ctrl(np.array([0.0, 0.0, state.p_ned_m[2]]), state)
        v[2] = self._descent_rate_mps(state)
        return v

    def _check_landed(self, t_s: float, state: VehicleState) -> None:
        if not self.armed:
            return
        if not state.landed:
            self._landed_since_s = None
            return
        if self._landed_since_s is None:
            self._landed_since_s = t_s
            if self.mode == Mode.LAND or self.mode == Mode.RTL:
                self._disarm("Landed: disarming")
                return
        if self.mode == Mode.GUIDED and self._guided == GuidedSub.TAKEOFF:
            return
        if self.mode == Mode.GUIDED and self._guided != GuidedSub.IDLE:
            self._guided = GuidedSub.IDLE  # touched down in GUIDED (e.g. descending velocity)
        delay = self.params["DISARM_DELAY"]
        if delay > 0 and t_s - self._landed_since_s >= delay:
            self._disarm("Auto-disarm: landed")

    def _check_failsafes(self, t_s: float, state: VehicleState) -> None:
        enable = int(self.params["FS_GCS_ENABLE"])
        if enable == 0 or self._last_gcs_s is None or self.failsafe_gcs:
            return
        if t_s - self._last_gcs_s <= self.params["FS_GCS_TIMEOUT"]:
            return
        if not self.armed:
            return
        self.failsafe_gcs = True
        if state.landed:
            self._disarm("GCS Failsafe: disarming on ground")
            return
        if self.mode == Mode.LAND:
            self._say(SEV_CRITICAL, "GCS Failsafe: already landing")
            return
        action = Mode.RTL if enable in (1, 3, 6) else Mode.LAND
        self._enter_mode(action, t_s, state)
        self._say(SEV_CRITICAL, f"GCS Failsafe: {action.name}")
