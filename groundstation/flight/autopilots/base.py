"""What every autopilot object offers the pre-flight steps and the loop (``Autopilot``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from ..limits import Limits
    from ..session import Session

Say = Callable[[str], None]

# A take-off wait steps this far while the vehicle is more than a second of climb below the
# take-off altitude, then at the control period: it ends on the step it would end on in control
# periods throughout (the coarse steps are whole control periods), in about a quarter of the
# lockstep round trips of the climb.
CLIMB_STEP_S = 0.5


def climb_step_s(session: Session, target_rel_alt_m: float) -> float:
    """The next step of a wait for the climb to ``target_rel_alt_m`` above home."""
    view, cfg = session.view, session.cfg
    rel_alt_m = view.rel_alt_m or 0.0
    v_up_mps = 0.0 if view.global_pos is None else -float(view.global_pos.v_ned_mps[2])
    one_second_m = max(cfg.climb_mps, v_up_mps)
    if target_rel_alt_m - rel_alt_m <= one_second_m:
        return cfg.dt_s
    return cfg.dt_s * max(1, round(CLIMB_STEP_S / cfg.dt_s))


class Autopilot(Protocol):
    """One autopilot's way through the same pre-flight steps and the same loop."""

    name: str  # "ArduPilot", "PX4"
    flight_mode: str  # the mode the mission is flown in (the heartbeat's name): GUIDED, OFFBOARD
    limits: Limits  # its limit parameters (read in the limits step; flight.limits checks them)
    quiet_unused_streams: bool  # stop the streams the loop does not use, whatever the link
    # GPS_RAW_INT asked for faster than its GPS repeats the latest fix (ArduPilot), or sends
    # only new fixes (PX4): over a lossy link the fixes step asks for copies only of the first
    repeats_fixes: bool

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
