"""Flight-mode and identity rules of the autopilot flavour (ArduCopter), in one place.

A PX4 flavour (OFFBOARD, COM_OF_LOSS_T) would be another Flavour instance.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

# MAVLink enums used here (common.xml).
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5


class Mode(enum.IntEnum):
    """ArduCopter custom_mode numbers."""

    STABILIZE = 0
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


@dataclass(frozen=True, kw_only=True)
class Flavour:
    """Identity and mode rules of one autopilot flavour."""

    name: str
    mav_type: int
    autopilot: int
    boot_mode: Mode
    armable_modes: frozenset[Mode]

    def mode_from_number(self, number: int) -> Mode | None:
        try:
            return Mode(int(number))
        except ValueError:
            return None

    def base_mode(self, mode: Mode, armed: bool) -> int:
        """HEARTBEAT base_mode bits."""
        bits = (
            MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MAV_MODE_FLAG_STABILIZE_ENABLED
            | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if mode == Mode.GUIDED:
            bits |= MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            bits |= MAV_MODE_FLAG_SAFETY_ARMED
        return bits

    def system_status(self, *, airborne: bool, failsafe: bool) -> int:
        if failsafe:
            return MAV_STATE_CRITICAL
        return MAV_STATE_ACTIVE if airborne else MAV_STATE_STANDBY


ARDUCOPTER = Flavour(
    name="ArduCopter",
    mav_type=MAV_TYPE_QUADROTOR,
    autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA,
    boot_mode=Mode.STABILIZE,
    # ArduCopter refuses to arm in RTL, LAND and BRAKE.
    armable_modes=frozenset({Mode.STABILIZE, Mode.GUIDED, Mode.LOITER}),
)
