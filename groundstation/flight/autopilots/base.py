"""What every autopilot object offers the pre-flight steps and the loop (``Autopilot``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from ..limits import Limits
    from ..session import Session

Say = Callable[[str], None]


class Autopilot(Protocol):
    """One autopilot's way through the same pre-flight steps and the same loop."""

    name: str  # "ArduPilot", "PX4"
    flight_mode: str  # the mode the mission is flown in (the heartbeat's name): GUIDED, OFFBOARD
    limits: Limits  # its limit parameters (read in the limits step; flight.limits checks them)
    quiet_unused_streams: bool  # stop the streams the loop does not use, whatever the link

    def on_connect(self, session: Session) -> None:
        """Right after the first heartbeat: what the autopilot needs at once (PX4: its fast
        streams stopped), and the simulator's truth where it is not on the vehicle link."""

    def streams(self, session: Session, say: Say) -> None:
        """Obtain the streams the loop needs (asked for, or checked to arrive on their own)."""

    def not_ready(self, session: Session) -> list[str]:
        """What the vehicle still lacks before it can arm, in the order it comes."""

    def select_mode(self, session: Session, say: Say) -> None:
        """The mode to arm in, confirmed in the heartbeat."""

    def check_armable_mode(self, session: Session) -> None:
        """Raise MODE_CHANGED if the vehicle left the mode it arms and takes off in."""

    def arm(self, session: Session) -> None:
        """Arm (in the mode ``select_mode`` chose)."""

    def takeoff(self, session: Session, say: Say) -> None:
        """Take off to the mission's altitude and wait until it is there."""

    def enter_flight_mode(self, session: Session, say: Say) -> None:
        """Enter ``flight_mode`` the way the autopilot requires; confirmed in the heartbeat."""

    def land(self, session: Session) -> None:
        """Command the landing (the loop waits for touch-down and disarms)."""

    def failsafe_note(self, session: Session) -> str:
        """What the vehicle said of itself when it left the flight mode (for the reason)."""
