"""The autopilot object for a heartbeat's autopilot field (ArduPilot's way for any other)."""

from __future__ import annotations

from ...link import px4
from .ardupilot import ARDUPILOT
from .base import Autopilot
from .px4 import PX4

_BY_ID: dict[int, Autopilot] = {px4.MAV_AUTOPILOT_PX4: PX4}


def for_autopilot(autopilot_id: int) -> Autopilot:
    return _BY_ID.get(int(autopilot_id), ARDUPILOT)
