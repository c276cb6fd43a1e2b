"""The streams the loop needs: confirmed by their arrival before the flight, asked for again while
they stay silent during it, each re-request counted.

A SET_MESSAGE_INTERVAL (or its COMMAND_ACK) can be lost; an ACCEPTED interval says nothing about
the stream itself. So the pre-flight (``confirm``) waits for each requested stream's first
message and asks again, round after round, until it comes: a required stream that never comes
ends the flight with its name; an optional one (the simulator's truth, WIND, the EKF report) is
"not available" with the reason (refused, or asked N times and never came), and every figure
that needs it says so. A stream that arrived is watched for the rest of the flight.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from ..link import codec
from .config import FlightConfig, StreamRequest
from .types import FlightAborted, FlightStatus, Link

if TYPE_CHECKING:
    from .session import Session

# The record type that each requested stream produces (arrival and silence are seen by it).
_RECORD_OF: dict[codec.MsgId, type] = {
    codec.MsgId.GLOBAL_POSITION_INT: codec.GlobalPosition,
    codec.MsgId.GPS_RAW_INT: codec.GpsFix,
    codec.MsgId.SYS_STATUS: codec.SysStatus,
    codec.MsgId.EXTENDED_SYS_STATE: codec.LandedState,
    codec.MsgId.HOME_POSITION: codec.Home,
    codec.MsgId.EKF_STATUS_REPORT: codec.EkfStatus,
    codec.MsgId.SIM_STATE: codec.TrueState,
    codec.MsgId.SIMSTATE: codec.TrueState,
    codec.MsgId.WIND: codec.TrueWind,
}
# Streamed only once the vehicle has what they carry (HOME_POSITION once home is set: the home
# step asks for it): not waited for here, nor watched.
_NOT_CONFIRMED = frozenset({codec.MsgId.HOME_POSITION})
# Positions: a vehicle may stream none before it has one (PX4 before a global position; the
# home and ready steps wait for it and name it): missing at the end of the confirmation while
# the vehicle has no home yet, they stay watched (asked again while silent) instead of aborting.
_NEED_POSITION = frozenset({codec.MsgId.GLOBAL_POSITION_INT, codec.MsgId.GPS_RAW_INT})
# A SET_MESSAGE_INTERVAL answer that is final: the vehicle does not have that stream.
_REFUSALS = frozenset({codec.AckResult.DENIED, codec.AckResult.UNSUPPORTED, codec.AckResult.FAILED})
RESTOP_EVERY_S = 10.0  # vehicle time: an unwanted stream that came back is stopped again this often
CONFIRM_ROUNDS = 6  # requests per stream before it counts as not coming
CONFIRM_ROUND_MIN_S = 1.0  # vehicle time per round at least (and 3 intervals of the slowest)


def group_rate_hz(group, requests) -> float:
    """The fastest rate (Hz) any of ``requests`` in data stream ``group`` needs."""
    return max(1.0 / r.interval_s for r in requests if codec.STREAM_GROUP.get(r.msg_id) == group)


def _answer_text(ack: codec.CommandAck | None) -> str:
    return "no answer" if ack is None else ack.result_name


class StreamWatch:
    """Confirms the requested streams (``confirm``), then re-requests each watched stream once it
    has been silent for ``stream_silence_s`` plus two of its intervals (and as long since it was
    last asked for)."""

    def __init__(self, link: Link, cfg: FlightConfig):
        self.link, self.cfg = link, cfg
        self.watched: list[StreamRequest] = []
        self.group_fallback: set = set()  # msg ids obtained by REQUEST_DATA_STREAM (pre-flight)
        self.answers: dict[codec.MsgId, codec.CommandAck | None] = {}  # first interval answer
        self.requests: Counter = Counter()  # message name -> requests sent (pre-flight included)
        self.rerequested: Counter = Counter()  # message name -> re-requests during the flight
        self.unavailable: dict[str, str] = {}  # message name -> why it never came
        self._last_request_s: dict[int, float] = {}
        self.restopped: Counter = Counter()  # unwanted message id -> stopped again (in flight)
        self._other_counts: dict[int, int] | None = None  # received_ids when last looked
        self._last_stop_s: dict[int, float] = {}
        self.also_wanted: set[int] = set()  # streams a step asked for (``ask``): never stopped

    # ---------------------------------------------------------------- pre-flight
    def on_answer(self, req: StreamRequest, ack: codec.CommandAck | None, sent: int = 1) -> None:
        """The answer to the streams step's SET_MESSAGE_INTERVAL for ``req`` (``sent`` times:
        the tries until one was answered, or all of them)."""
        self.answers[req.msg_id] = ack
        self.requests[req.msg_id.name] += sent

    def refused(self, req: StreamRequest) -> bool:
        """The vehicle said it has no such stream (and no group fallback was asked for it)."""
        ack = self.answers.get(req.msg_id)
        return ack is not None and ack.result in _REFUSALS and req.msg_id not in self.group_fallback

    def confirm(self, session: Session, say: Callable[[str], None]) -> None:
        """Wait for each requested stream's first message, advancing the vehicle's clock, and ask
        again each round for those still missing (``CONFIRM_ROUNDS`` rounds of
        ``CONFIRM_ROUND_MIN_S`` or three intervals of vehicle time; free-running at least one
        ACK wait of wall time too: a proxy's backlog delays a stream by wall seconds). A required stream
        that never comes: TIMEOUT naming it. Then every stream that came is watched."""
        log = session.log.streams
        since: dict[str, float] = {}
        pending: list[StreamRequest] = []
        for req in session.cfg.streams:
            name = req.msg_id.name
            if req.msg_id in _NOT_CONFIRMED:
                continue
            if self.refused(req):
                self.unavailable[name] = f"refused ({_answer_text(self.answers[req.msg_id])})"
                continue
            since[name] = session.t_s
            pending.append(req)

        def missing() -> list[StreamRequest]:
            seen = session.view.last_seen_s
            return [
                r
                for r in pending
                if seen.get(_RECORD_OF[r.msg_id].__name__, -math.inf) < since[r.msg_id.name]
            ]

        t_start = session.t_s
        for rnd in range(CONFIRM_ROUNDS):
            left = missing()
            if not left:
                break
            if rnd > 0:
                for r in left:
                    self.request(r, session.t_s)
                    self.requests[r.msg_id.name] += 1
            round_s = max(CONFIRM_ROUND_MIN_S, 3 * max(r.interval_s for r in left))
            t_end = session.t_s + round_s
            # free-running (a real autopilot, maybe behind a proxy) also one ACK wait of wall
            # time: a proxy's backlog delays a stream by wall seconds, whatever the vehicle's
            wall_end = (
                -math.inf
                if session.steps.lockstep
                else (session.clock() + session.commands.ack_timeout_s())
            )
            while missing() and (session.t_s < t_end or session.clock() < wall_end):
                session.steps.advance(0.1)
        left = missing()
        waited_s = session.t_s - t_start
        later = []  # positions not yet there, watched on
        for r in left:
            name = r.msg_id.name
            n = self.requests[name]
            why = (
                f"asked {n} times ({_answer_text(self.answers.get(r.msg_id))} to the first), "
                f"nothing came in {waited_s:.1f} s"
            )
            if r.required and r.msg_id in _NEED_POSITION and session.view.home is None:
                later.append(r)
            elif r.required:
                raise FlightAborted(FlightStatus.TIMEOUT, f"streams: {name} never arrived: {why}")
            else:
                self.unavailable[name] = why
        left = [r for r in left if r not in later]
        for r in pending:
            name = r.msg_id.name
            if r in left:
                continue
            if not log.get(name, "").startswith(("interval", "data stream")):
                log[name] = f"interval {r.interval_s:g} s"  # its ACK was lost, the stream came
            if self.requests[name] > 1:
                log[name] += f" (asked {self.requests[name]} times)"
        for name in self.unavailable:
            log[name] = "not available"  # why: ``unavailable`` (summary.json streams_unavailable)
        if left:
            say("streams: not available: " + ", ".join(r.msg_id.name for r in left))
        # watched from the first request: a stream that came once and stopped is asked again
        # ``stream_silence_s`` after that, as during the flight
        self.watch([r for r in pending if r not in left], t_start)

    # ---------------------------------------------------------------- during the flight
    def watch(self, streams: list[StreamRequest], t_s: float) -> None:
        """From vehicle time ``t_s`` on, re-request each of ``streams`` while it stays silent."""
        self.watched = list(streams)
        for s in streams:
            self._last_request_s[s.msg_id] = t_s

    def own_interval(self, msg_id: codec.MsgId) -> StreamRequest | None:
        """The watched request for ``msg_id`` where it streams at an interval of its own (not by
        its data stream group), else None."""
        for s in self.watched:
            if s.msg_id == msg_id and msg_id not in self.group_fallback:
                return s
        return None

    def set_interval(self, msg_id: codec.MsgId, interval_s: float) -> None:
        """A watched stream now streams at ``interval_s``: re-requests keep that rate."""
        self.watched = [
            dataclasses.replace(s, interval_s=interval_s) if s.msg_id == msg_id else s
            for s in self.watched
        ]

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

    def ask(self, msg_id: codec.MsgId, interval_s: float) -> None:
        """A stream a step needs beyond the loop's (the wind hover's ATTITUDE): asked for, and
        never taken for one the loop does not use (``quiet_others``) until ``unask``."""
        self.also_wanted.add(int(msg_id))
        self.link.request_message_interval(msg_id, interval_s)

    def unask(self, msg_id: codec.MsgId) -> None:
        """The step is done with ``msg_id``: stopped, and unwanted again."""
        self.link.request_message_interval(msg_id, -1)
        self.also_wanted.discard(int(msg_id))

    def quiet_others(self, t_s: float, event: Callable[[str], None]) -> None:
        """With ``quiet_other_streams``: the streams the loop does not use that came back since
        the last look are stopped again (SET_MESSAGE_INTERVAL -1, each at most every
        ``RESTOP_EVERY_S``). MAVProxy repeats its ``--streamrate`` REQUEST_DATA_STREAM for
        every group every 15 s of wall time (``set_stream_rates``, ``msg_period`` 1/15 Hz in
        MAVProxy/mavproxy.py), which turns on again what the streams step stopped: at SITL's
        10x about 3000 messages a second that the ground station would otherwise parse."""
        if not self.cfg.quiet_other_streams:
            return
        from .preflight import _KEEP_IDS  # the link's own traffic (never stopped)

        ids = self.link.stats.received_ids
        if self._other_counts is None:
            self._other_counts = dict(ids)
            return
        wanted = {int(r.msg_id) for r in self.cfg.streams} | _KEEP_IDS | self.also_wanted
        back = [
            m
            for m, n in ids.items()
            if m not in wanted
            and n > self._other_counts.get(m, 0)
            and t_s - self._last_stop_s.get(m, -math.inf) >= RESTOP_EVERY_S
        ]
        self._other_counts = dict(ids)
        for m in sorted(back):
            self.link.request_message_interval(m, -1)
            self._last_stop_s[m] = t_s
            self.restopped[m] += 1
        if back:
            event(f"streams: {len(back)} the loop does not use came back: stopped again")

    def check(self, t_s: float, last_seen_s: Mapping[str, float], event: Callable[[str], None]):
        """Re-request the watched streams silent at vehicle time ``t_s`` (one event each), and
        stop again the unwanted ones that came back (``quiet_others``)."""
        self.quiet_others(t_s, event)
        for s in self.watched:
            rec_type = _RECORD_OF.get(s.msg_id)
            if rec_type is None:
                continue
            seen = last_seen_s.get(rec_type.__name__, -math.inf)
            quiet = self.cfg.stream_silence_s + 2 * s.interval_s
            last_req = self._last_request_s.get(s.msg_id, -math.inf)
            if t_s - seen > quiet and t_s - last_req > quiet:
                event(f"stream {s.msg_id.name} silent: requested again")
                self.rerequested[s.msg_id.name] += 1
                self.request(s, t_s)
