"""The name of a heartbeat's mode, in its autopilot's own names (ArduCopter's custom mode numbers,
PX4's main/sub modes); one table per autopilot, chosen by the heartbeat's autopilot field."""

from __future__ import annotations

from ...link import codec, px4

_NAMERS = {px4.MAV_AUTOPILOT_PX4: px4.mode_name}


def mode_name(hb: codec.Heartbeat) -> str:
    """``hb``'s mode: PX4's name for a PX4 heartbeat, ArduCopter's otherwise."""
    namer = _NAMERS.get(hb.autopilot)
    return hb.mode_name if namer is None else namer(hb.custom_mode)
