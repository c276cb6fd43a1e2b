"""The keep-alive heartbeat and TIMESYNC (``Session._keepalive``): once a second of the vehicle's
time, and in lockstep never by the wall clock, so a lockstep flight sends the same frames however
slow the machine is (over an impaired link each frame's fate is drawn by its message id and count,
and TIMESYNC answers size the ACK waits)."""

from __future__ import annotations

from fakes import FakeLink
from test_statuses import Flight

from groundstation.flight import FlightStatus, Pacing


class SlowMachineLink(FakeLink):
    """Every read of the link takes ``wall_s`` of the fake wall clock: 0.1 s of the vehicle's
    time takes longer than a second of the wall's."""

    def __init__(self, clock, wall_s: float):
        super().__init__(clock)
        self.wall_s = wall_s

    def poll(self, timeout_s: float = 0.0) -> list:
        self.clock.t += self.wall_s
        return super().poll(timeout_s)


def _fly(tmp_path, wall_s: float) -> tuple[Flight, dict]:
    f = Flight(tmp_path)
    assert f.cfg.pacing is Pacing.LOCKSTEP
    f.link = f.session.link = SlowMachineLink(f.clock, wall_s)
    f.session.commands.link = f.session.steps.link = f.session.streams.link = f.link
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    return f, dict(f.link.stats.sent)


def test_lockstep_keepalives_follow_the_vehicle_clock_not_the_wall_clock(tmp_path):
    fast, sent_fast = _fly(tmp_path / "fast", 0.0)
    slow, sent_slow = _fly(tmp_path / "slow", 0.7)
    vehicle_s = fast.link.t_s
    assert slow.link.t_s == vehicle_s  # the same flight
    # one heartbeat and one TIMESYNC a second of vehicle time, on a fast machine and a slow one
    for kind in ("HEARTBEAT", "TIMESYNC"):
        assert sent_slow[kind] == sent_fast[kind], (kind, sent_slow[kind], sent_fast[kind])
        assert abs(sent_fast[kind] - vehicle_s) <= 2, (kind, sent_fast[kind], vehicle_s)
