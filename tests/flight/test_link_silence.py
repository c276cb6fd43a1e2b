"""The free-running clocks' link-loss rule (``Session.pump``): the vehicle is lost after
``heartbeat_timeout_wall_s`` of silence heard while the ground station listened, not after a
silence it slept through (a machine that holds both processes for seconds wakes the ground
station first, before the vehicle has sent anything). FakeLink: a vehicle that sends its first
telemetry and then nothing at all (``silent``); a fake wall clock."""

from __future__ import annotations

import pytest
from fakes import FRAME, FakeClock, FakeLink, ListSink

from groundstation.adapters import GpsPassthrough
from groundstation.flight import (
    FlightAborted,
    FlightConfig,
    FlightLog,
    FlightStatus,
    Pacing,
    Session,
)

TIMEOUT_S = FlightConfig.heartbeat_timeout_wall_s


def _silent_after_first_poll():
    clock = FakeClock()
    link = FakeLink(clock)
    cfg = FlightConfig(pacing=Pacing.REALTIME, altitude_m=20.0)
    session = Session(link, cfg, FRAME, ListSink(), GpsPassthrough(), FlightLog(), clock=clock)
    session.pump(0.0)  # hears the vehicle's heartbeat
    assert link.last_heartbeat_wall_s == clock.t
    link.silent = True  # ... then nothing
    return clock, session


def _lost_at(clock, session, step_s: float, gap_s: float = 0.0) -> float:
    """Pump (waiting ``step_s``, then ``gap_s`` away from the link) until the vehicle is lost;
    the wall time it was found lost at."""
    for _ in range(1000):
        try:
            session.pump(step_s)
        except FlightAborted as e:
            assert e.status is FlightStatus.VEHICLE_LOST
            assert "no heartbeat (nor any message)" in e.reason
            return clock.t
        clock.t += gap_s
    raise AssertionError("never lost")


def test_a_silent_vehicle_is_lost_after_the_timeout_of_listening():
    clock, session = _silent_after_first_poll()
    t0 = clock.t
    assert _lost_at(clock, session, 0.5) - t0 == pytest.approx(TIMEOUT_S + 0.5)


def test_short_pauses_between_polls_count_as_silence():
    # 0.9 s away from the link between polls (below NOT_LISTENING_WALL_S): still found lost
    clock, session = _silent_after_first_poll()
    t0 = clock.t
    lost = _lost_at(clock, session, 0.1, gap_s=0.9)
    assert TIMEOUT_S < lost - t0 <= TIMEOUT_S + 1.0


def test_a_hold_up_of_the_ground_station_is_not_the_vehicles_silence():
    clock, session = _silent_after_first_poll()
    clock.t += 5.0  # held up for 5 s, more than the timeout: the vehicle has not sent since
    woke = clock.t
    session.pump(0.0)  # not lost: it had not listened
    # still silent: lost after the timeout counted from when it listened again
    assert _lost_at(clock, session, 0.5) - woke == pytest.approx(TIMEOUT_S + 0.5)
