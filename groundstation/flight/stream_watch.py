"""The streams the loop needs, asked for again while they stay silent."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from ..link import codec
from .config import FlightConfig, StreamRequest
from .types import Link

# The record type that each requested stream produces (for the silence watch).
_RECORD_OF: dict[codec.MsgId, type] = {
    codec.MsgId.GLOBAL_POSITION_INT: codec.GlobalPosition,
    codec.MsgId.GPS_RAW_INT: codec.GpsFix,
    codec.MsgId.SYS_STATUS: codec.SysStatus,
    codec.MsgId.EXTENDED_SYS_STATE: codec.LandedState,
    codec.MsgId.HOME_POSITION: codec.Home,
    codec.MsgId.EKF_STATUS_REPORT: codec.EkfStatus,
}


def group_rate_hz(group, requests) -> float:
    """The fastest rate (Hz) any of ``requests`` in data stream ``group`` needs."""
    return max(1.0 / r.interval_s for r in requests if codec.STREAM_GROUP.get(r.msg_id) == group)


class StreamWatch:
    """Re-requests each watched stream once it has been silent for ``stream_silence_s`` plus
    two of its intervals (and as long since it was last asked for)."""

    def __init__(self, link: Link, cfg: FlightConfig):
        self.link, self.cfg = link, cfg
        self.watched: list[StreamRequest] = []
        self.group_fallback: set = set()  # msg ids obtained by REQUEST_DATA_STREAM (pre-flight)
        self._last_request_s: dict[int, float] = {}

    def watch(self, streams: list[StreamRequest], t_s: float) -> None:
        """From vehicle time ``t_s`` on, re-request each of ``streams`` while it stays silent."""
        self.watched = list(streams)
        for s in streams:
            self._last_request_s[s.msg_id] = t_s

    def request(self, s: StreamRequest, t_s: float) -> None:
        """Ask again for a stream: SET_MESSAGE_INTERVAL, and its data stream group only where the
        vehicle refused the interval (pre-flight's fallback). A group request resets the rate of
        EVERY message in the group (measured on ArduCopter SITL and sim_vehicle), so it asks at
        the fastest rate any watched message of that group needs."""
        self.link.request_message_interval(s.msg_id, s.interval_s)
        group = codec.STREAM_GROUP.get(s.msg_id)
        if group is not None and s.msg_id in self.group_fallback:
            self.link.request_data_stream(group, group_rate_hz(group, [*self.watched, s]))
        self._last_request_s[s.msg_id] = t_s

    def check(self, t_s: float, last_seen_s: Mapping[str, float], event: Callable[[str], None]):
        """Re-request the watched streams silent at vehicle time ``t_s`` (one event each)."""
        for s in self.watched:
            rec_type = _RECORD_OF.get(s.msg_id)
            if rec_type is None:
                continue
            seen = last_seen_s.get(rec_type.__name__, -math.inf)
            quiet = self.cfg.stream_silence_s + 2 * s.interval_s
            last_req = self._last_request_s.get(s.msg_id, -math.inf)
            if t_s - seen > quiet and t_s - last_req > quiet:
                event(f"stream {s.msg_id.name} silent: requested again")
                self.request(s, t_s)
