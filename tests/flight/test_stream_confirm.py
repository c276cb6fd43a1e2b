"""The streams step confirms each stream by its arrival (groundstation/flight/stream_watch.py),
against a FakeLink that loses requests: a lost request is made again until the stream comes, a
required stream that never comes ends the flight naming it, an optional one is unavailable with
the reason, and every figure that needs it is null with that reason."""

from __future__ import annotations

from fakes import FakeLink
from test_statuses import Flight

from groundstation.flight import FlightStatus
from groundstation.link import codec


def _lose_first(link: FakeLink, msg_id: int, n: int = 1) -> list[float]:
    """The first ``n`` SET_MESSAGE_INTERVAL of ``msg_id`` lost on the way (no ACK, no stream);
    returns the vehicle times of every request of it."""
    inner, times = link.request_message_interval, []
    link.streaming.discard(int(msg_id))

    def lossy(mid, interval_s):
        if mid == msg_id:
            times.append(link.t_s)
            if len(times) <= n:
                link._note("interval", int(mid), interval_s)  # sent, never arrives
                return
        inner(mid, interval_s)

    link.request_message_interval = lossy
    return times


def test_a_lost_truth_request_is_made_again_until_the_truth_streams(tmp_path):
    f = Flight(tmp_path)
    times = _lose_first(f.link, codec.MsgId.SIM_STATE, n=2)
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    # asked three times, each after the last one's ACK wait (0.5 s of vehicle time: no answer
    # is no refusal); then it came
    wait_s = f.cfg.ack_timeout_s
    assert len(times) == 3 and all(b - a >= wait_s for a, b in zip(times, times[1:], strict=False))
    assert f.log.streams["SIM_STATE"] == "interval 0.1 s (asked 3 times)"
    assert "SIM_STATE" not in f.session.streams.unavailable
    # the truth reached every mission tick
    assert all(t.truth_ned_m is not None for t in f.mission_ticks())


def test_a_required_stream_that_never_comes_ends_the_flight_naming_it(tmp_path):
    f = Flight(tmp_path)
    times = _lose_first(f.link, codec.MsgId.SYS_STATUS, n=100)
    groups = []
    f.link.request_data_stream = lambda g, r: groups.append(g)  # the group requests lost too
    out = f.fly()
    assert out.status is FlightStatus.TIMEOUT
    # the streams step's 3 tries (none answered: the group fallback), then 5 more rounds, each
    # with its group
    assert out.reason.startswith("streams: SYS_STATUS never arrived: asked 8 times (no answer")
    assert len(times) == 3 + 5
    assert groups.count(codec.STREAM_GROUP[codec.MsgId.SYS_STATUS]) == 6
    assert "arm" not in f.link.sent_kinds()


def test_an_optional_stream_that_never_comes_is_unavailable_with_the_reason(tmp_path):
    f = Flight(tmp_path)
    _lose_first(f.link, codec.MsgId.SIM_STATE, n=100)
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    why = f.session.streams.unavailable["SIM_STATE"]
    assert why.startswith("asked 8 times (no answer to the first), nothing came in")  # 3 + 5
    assert f.log.streams["SIM_STATE"] == "not available"
    # (SIMSTATE too: this vehicle accepts it and sends only SIM_STATE's truth)
    assert "streams: not available: SIM_STATE, SIMSTATE" in f.lines


def test_a_refused_stream_is_not_asked_again(tmp_path):
    f = Flight(tmp_path)  # the FakeLink refuses EKF_STATUS_REPORT (DENIED) as sim_vehicle does
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    asks = [a for k, a in f.link.sent if k == "interval" and a[0] == codec.MsgId.EKF_STATUS_REPORT]
    assert len(asks) == 1
    assert f.session.streams.unavailable["EKF_STATUS_REPORT"] == "refused (DENIED)"


def test_a_watched_truth_stream_that_stops_is_requested_again_and_counted(tmp_path):
    f = Flight(tmp_path)
    link = f.link
    inner = link.sim_step

    def step(dt_s, seq=0):  # the truth stops once, 10 s into the flight
        if link.t_s >= 10.0 and not getattr(link, "_stopped", False):
            link._stopped = True
            link.streaming.discard(int(codec.MsgId.SIM_STATE))
        inner(dt_s, seq)

    link.sim_step = step
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.session.streams.rerequested["SIM_STATE"] == 1
    assert "stream SIM_STATE silent: requested again" in f.sink.texts()


class ProxiedLink(FakeLink):
    """Behind a proxy that turns every stream on again every 15 s (MAVProxy's --streamrate:
    REQUEST_DATA_STREAM for all groups every 15 s): VFR_HUD (74), which the loop does not use,
    arrives whenever it is on."""

    VFR_HUD = 74

    def __init__(self, clock):
        super().__init__(clock)
        self.vfr_on, self._next_flood_s = True, 0.0

    def request_message_interval(self, msg_id, interval_s):
        super().request_message_interval(msg_id, interval_s)
        if msg_id == self.VFR_HUD and interval_s < 0:
            self.vfr_on = False

    def poll(self, timeout_s=0.0):
        if self.t_s >= self._next_flood_s:
            self.vfr_on, self._next_flood_s = True, self._next_flood_s + 15.0
        out = super().poll(timeout_s)
        if self.vfr_on and out:
            self.stats.received_ids[self.VFR_HUD] += 1
        return out


def test_streams_a_proxy_turns_on_again_are_stopped_again(tmp_path):
    f = Flight(tmp_path, quiet_other_streams=True)
    f.link = f.session.link = ProxiedLink(f.clock)
    f.session.commands.link = f.session.steps.link = f.session.streams.link = f.link
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    stops = [
        t
        for (k, a), t in zip(f.link.sent, f.link.sent_at_s, strict=True)
        if k == "interval" and a == (ProxiedLink.VFR_HUD, -1)
    ]
    flights_s = f.link.t_s
    # once per flood (every 15 s of the vehicle's clock), soon after it; the first flood (at 0 s)
    # is stopped by the watch and by the streams step's own stop at its end (~1.1 s)
    assert len(stops) >= int(flights_s // 15) >= 2, (stops, flights_s)
    assert all(t < 2.0 for t in stops if t < 15.0), stops
    assert all(t % 15.0 < 1.0 for t in stops if t >= 15.0), stops
    assert f.session.streams.restopped[ProxiedLink.VFR_HUD] >= len(stops) - 1


def test_a_stream_a_step_asked_for_itself_is_not_stopped_as_unwanted():
    """The wind hover asks for ATTITUDE itself; with --connect (quiet_other_streams) the watch
    stops the streams the loop does not use that came back, but not that one."""
    from fakes import FakeClock

    from groundstation.flight import FlightConfig, Pacing
    from groundstation.flight.stream_watch import StreamWatch

    link = FakeLink(FakeClock())
    watch = StreamWatch(link, FlightConfig(pacing=Pacing.REALTIME, quiet_other_streams=True))
    events = []
    watch.quiet_others(0.0, events.append)  # the counts when first looked
    attitude, vfr_hud = int(codec.MsgId.ATTITUDE), 74
    watch.ask(codec.MsgId.ATTITUDE, 0.1)
    link.stats.received_ids[attitude] += 10
    link.stats.received_ids[vfr_hud] += 10
    watch.quiet_others(1.0, events.append)
    stopped = [a[0] for k, a in link.sent if k == "interval" and a[1] == -1]
    assert stopped == [vfr_hud]
    assert ("interval", (attitude, 0.1)) in link.sent
    watch.unask(codec.MsgId.ATTITUDE)  # the step is over: stopped, unwanted again
    link.stats.received_ids[attitude] += 10
    watch.quiet_others(2.0, events.append)
    # the unask's own stop, then the rule's when it came back
    assert [a[0] for k, a in link.sent if k == "interval" and a[1] == -1] == [
        vfr_hud,
        attitude,
        attitude,
    ]
