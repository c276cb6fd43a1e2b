"""Flight-mode and identity rules of each autopilot flavour (ArduCopter, PX4), in one place.

``Mode`` names what the simulated autopilot *does* (its behaviour); its values are ArduCopter's
custom_mode numbers where ArduCopter has the mode. A ``Flavour`` maps behaviours to the numbers
its autopilot puts in HEARTBEAT.custom_mode and accepts in DO_SET_MODE / SET_MODE, and holds the
identity (type, autopilot), the base_mode bits, the system_status rule and the armable modes.

PX4's custom_mode is ``main_mode << 16 | sub_mode << 24`` (src/modules/commander/px4_custom_mode.h;
main: 1 MANUAL, 2 ALTCTL, 3 POSCTL, 4 AUTO, 5 ACRO, 6 OFFBOARD, 7 STABILIZED; AUTO sub: 2 TAKEOFF,
3 LOITER, 4 MISSION, 5 RTL, 6 LAND); DO_SET_MODE carries main in param2 and sub in param3.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

# MAVLink enums used here (common.xml).
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_UNINIT = 0
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5


class Mode(enum.IntEnum):
    """What the autopilot does. Values: ArduCopter's custom_mode where it has the mode; the
    behaviours only PX4 has are numbered above ArduCopter's modes (never on ArduCopter's wire)."""

    STABILIZE = 0
    GUIDED = 4  # external setpoints: ArduCopter GUIDED, PX4 OFFBOARD
    LOITER = 5  # position hold: ArduCopter LOITER, PX4 AUTO.LOITER ("Hold")
    RTL = 6
    LAND = 9
    POSHOLD = 16  # PX4 POSCTL without RC: position hold (the offboard-loss fallback)
    BRAKE = 17
    TAKEOFF = 100  # PX4 AUTO.TAKEOFF: climb to the take-off altitude, then LOITER


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's custom_mode from its main and sub mode."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


@dataclass(frozen=True, kw_only=True)
class Flavour:
    """Identity and mode rules of one autopilot flavour."""

    name: str
    mav_type: int
    autopilot: int
    boot_mode: Mode
    armable_modes: frozenset[Mode]
    numbers: Mapping[Mode, int]  # behaviour -> custom_mode on the wire
    base_bits: Mapping[Mode, int]  # behaviour -> HEARTBEAT base_mode without SAFETY_ARMED
    # system_status: STANDBY/ACTIVE by being airborne (ArduCopter) or armed (PX4); UNINIT
    # before the pre-flight checks pass (PX4)
    active_when_armed: bool = False
    uninit_until_ready: bool = False
    command_sub_mode: bool = False  # DO_SET_MODE: param2 main, param3 sub (PX4)
    # NAV_TAKEOFF: None takes off inside GUIDED (ArduCopter); a mode: the take-off mode entered
    # (PX4 AUTO.TAKEOFF, param7 AMSL, NaN -> MIS_TAKEOFF_ALT), LOITER once there
    takeoff_mode: Mode | None = None
    # PX4 OFFBOARD: setpoints must stream (within COM_OF_LOSS_T) to enter it in the air or to
    # arm in it; their loss is a failsafe (COM_OBL_RC_ACT); they count in any mode
    offboard_stream: bool = False
    return_to_user_mode: bool = False  # after disarming: the mode last selected (PX4)
    prearm_text: str = "PreArm: Need Position Estimate"
    _by_number: dict[int, Mode] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_number", {n: m for m, n in self.numbers.items()})

    def mode_from_number(self, number: int) -> Mode | None:
        return self._by_number.get(int(number))

    def number(self, mode: Mode) -> int:
        """custom_mode of a behaviour."""
        return self.numbers[mode]

    def number_from_command(self, param2: float, param3: float) -> int:
        """custom_mode asked for by DO_SET_MODE (param2, param3 already NaN-free)."""
        if self.command_sub_mode:
            return px4_custom_mode(int(param2), int(param3))
        return int(param2)

    def base_mode(self, mode: Mode, armed: bool) -> int:
        """HEARTBEAT base_mode bits."""
        bits = self.base_bits[mode]
        return bits | MAV_MODE_FLAG_SAFETY_ARMED if armed else bits

    def system_status(
        self, *, airborne: bool, failsafe: bool, armed: bool = False, ready: bool = True
    ) -> int:
        if self.uninit_until_ready and not ready:
            return MAV_STATE_UNINIT
        if failsafe:
            return MAV_STATE_CRITICAL
        active = armed if self.active_when_armed else airborne
        return MAV_STATE_ACTIVE if active else MAV_STATE_STANDBY


_AC_BASE = (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | MAV_MODE_FLAG_STABILIZE_ENABLED
    | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
)
_AC_MODES = (Mode.STABILIZE, Mode.GUIDED, Mode.LOITER, Mode.RTL, Mode.LAND, Mode.BRAKE)

ARDUCOPTER = Flavour(
    name="ArduCopter",
    mav_type=MAV_TYPE_QUADROTOR,
    autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA,
    boot_mode=Mode.STABILIZE,
    # ArduCopter refuses to arm in RTL, LAND and BRAKE.
    armable_modes=frozenset({Mode.STABILIZE, Mode.GUIDED, Mode.LOITER}),
    numbers={m: int(m) for m in _AC_MODES},
    base_bits={
        m: _AC_BASE | (MAV_MODE_FLAG_GUIDED_ENABLED if m == Mode.GUIDED else 0) for m in _AC_MODES
    },
)

# PX4's base_mode (src/modules/mavlink/streams/HEARTBEAT.hpp, from commander's navigation state;
# measured on the SITL: 0x1d disarmed in Hold, 0x9d armed in AUTO, 0x91 armed OFFBOARD).
_PX4_AUTO = (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | MAV_MODE_FLAG_AUTO_ENABLED
    | MAV_MODE_FLAG_GUIDED_ENABLED
    | MAV_MODE_FLAG_STABILIZE_ENABLED
)
_PX4_OFFBOARD = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
_PX4_POSCTL = (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    | MAV_MODE_FLAG_STABILIZE_ENABLED
    | MAV_MODE_FLAG_GUIDED_ENABLED
)

PX4 = Flavour(
    name="PX4",
    mav_type=MAV_TYPE_QUADROTOR,
    autopilot=MAV_AUTOPILOT_PX4,
    boot_mode=Mode.LOITER,  # AUTO.LOITER (0x03040000)
    # arms without RC in Hold, POSCTL and AUTO.TAKEOFF; OFFBOARD only with setpoints streaming
    # (Autopilot checks that), never in LAND / RTL
    armable_modes=frozenset({Mode.LOITER, Mode.POSHOLD, Mode.TAKEOFF, Mode.GUIDED}),
    numbers={
        Mode.GUIDED: px4_custom_mode(6),
        Mode.POSHOLD: px4_custom_mode(3),
        Mode.TAKEOFF: px4_custom_mode(4, 2),
        Mode.LOITER: px4_custom_mode(4, 3),
        Mode.RTL: px4_custom_mode(4, 5),
        Mode.LAND: px4_custom_mode(4, 6),
    },
    base_bits={
        Mode.GUIDED: _PX4_OFFBOARD,
        Mode.POSHOLD: _PX4_POSCTL,
        Mode.TAKEOFF: _PX4_AUTO,
        Mode.LOITER: _PX4_AUTO,
        Mode.RTL: _PX4_AUTO,
        Mode.LAND: _PX4_AUTO,
    },
    active_when_armed=True,
    uninit_until_ready=True,
    command_sub_mode=True,
    takeoff_mode=Mode.TAKEOFF,
    offboard_stream=True,
    return_to_user_mode=True,
    prearm_text="Arming denied: Resolve system health failures first",
)

FLAVOURS: dict[str, Flavour] = {"arducopter": ARDUCOPTER, "px4": PX4}
