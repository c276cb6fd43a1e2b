"""The command channel against a FakeLink: the TIMESYNC command delay (latency compensation),
and tries and setpoint copies sized to the loss the vehicle's sequence numbers show."""

from __future__ import annotations

import math

import pytest
from fakes import FakeLink
from test_statuses import Flight

from groundstation.flight import FlightStatus
from groundstation.link import codec


class RecordingEstimatorCalls:
    """Wraps the flight's estimator to see the times its commands are said to take effect."""

    def __init__(self, inner):
        self.inner, self.command_t_s = inner, []

    def on_record(self, rec, p_ned_m):
        self.inner.on_record(rec, p_ned_m)

    def on_command(self, t_s, v_ned_mps):
        self.command_t_s.append(t_s)
        self.inner.on_command(t_s, v_ned_mps)

    def on_autopilot(self, t_s):
        self.inner.on_autopilot(t_s)

    def estimate(self, t_s):
        return self.inner.estimate(t_s)


def test_a_late_uplink_is_measured_and_commands_are_stamped_that_much_later(tmp_path):
    f = Flight(tmp_path)
    f.link.timesync_late_s = 0.3
    spy = RecordingEstimatorCalls(f.session.estimator)
    f.session.estimator = spy
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.session.commands.command_delay_s == pytest.approx(0.3, abs=1e-9)
    # each mission tick's command is told to the estimator at its tick time + the delay
    last = f.mission_ticks()[-1]
    assert last.t_s + 0.3 in [pytest.approx(t, abs=1e-9) for t in spy.command_t_s]


def test_a_delay_below_the_minimum_counts_as_none(tmp_path):
    f = Flight(tmp_path)
    f.link.timesync_late_s = 0.5 * f.cfg.min_command_delay_s
    spy = RecordingEstimatorCalls(f.session.estimator)
    f.session.estimator = spy
    assert f.fly().status is FlightStatus.COMPLETED
    assert f.session.commands.command_delay_s == 0.0
    # no delay: each command takes effect at its own tick's time
    assert spy.command_t_s[: len(f.sink.ticks)] == [t.t_s for t in f.sink.ticks]


@pytest.mark.parametrize("loss", [0.0, 0.15, 0.4])
def test_tries_and_copies_follow_the_observed_loss(tmp_path, loss):
    f = Flight(tmp_path)
    commands, stats = f.session.commands, f.link.stats
    stats.received["ALL"] = round(1000 * (1 - loss))
    stats.lost = 1000 - stats.received["ALL"]
    assert commands.observed_loss() == pytest.approx(loss)
    cfg = f.cfg
    if loss == 0.0:
        assert commands.setpoint_copies() == commands.step_copies() == 1
        assert commands.fix_copies() == 1
        assert commands.command_tries() == 3
        assert commands.confirm_wait_s() == 3.5
        return
    # the smallest n with loss^n <= goal (copies), with (1 - (1 - loss)^2)^n <= goal (tries,
    # SIM_STEP copies: a copy fails when it or its ACK is lost)
    copies = next(n for n in range(1, 99) if loss**n <= cfg.setpoint_loss_goal)
    round_trip = 1 - (1 - loss) ** 2
    tries = next(n for n in range(1, 99) if round_trip**n <= cfg.command_fail_goal)
    step_copies = next(n for n in range(1, 99) if round_trip**n <= cfg.step_resend_goal)
    assert commands.setpoint_copies() == min(copies, cfg.max_setpoint_copies)
    fix_copies = next(n for n in range(1, 99) if loss**n <= cfg.fix_loss_goal)
    assert commands.fix_copies() == min(fix_copies, cfg.max_fix_copies)  # 15 %: 3, 40 %: 3
    assert commands.command_tries() == max(3, min(tries, cfg.max_command_tries))
    assert commands.step_copies() == min(step_copies, cfg.max_step_copies)
    assert math.isfinite(commands.ack_timeout_s())
    # a heartbeat confirmation waits for enough 1 Hz heartbeats that all are lost at most the
    # command goal of the time: 15 %: 7 (7.5 s), 40 %: 13 (13.5 s)
    beats = next(n for n in range(1, 99) if loss**n <= cfg.command_fail_goal)
    assert commands.confirm_wait_s() == max(3.5, min(beats, cfg.max_command_tries) + 0.5)


class BackloggedLink(FakeLink):
    """A FakeLink behind a proxy's backlog: every answer to a request (COMMAND_ACK other than
    SIM_STEP's, TIMESYNC, PARAM_VALUE) reaches the ground station ``hold_s`` after it was sent,
    on the vehicle's clock (lockstep: the answer clock, Session.answer_now_s); the rest of the
    telemetry as usual."""

    def __init__(self, clock, hold_s: float, *, timesync: bool = True):
        super().__init__(clock)
        self.hold_s, self.timesync = hold_s, timesync
        self._held: list[tuple[float, object]] = []

    @staticmethod
    def _is_answer(rec) -> bool:
        if isinstance(rec, codec.CommandAck):
            return rec.command != codec.Cmd.SIM_STEP
        return isinstance(rec, codec.TimeSync | codec.ParamValue)

    def poll(self, timeout_s: float = 0.0) -> list:
        if self.latest_t_s is None:
            self._telemetry()
        if not self.timesync:
            kept = [r for r in self._queue if not isinstance(r, codec.TimeSync)]
            self._queue.clear()
            self._queue.extend(kept)
        answers = [r for r in self._queue if self._is_answer(r)]
        rest = [r for r in self._queue if not self._is_answer(r)]
        self._queue.clear()
        self._held += [(self.t_s + self.hold_s, r) for r in answers]
        due = [r for t, r in self._held if t <= self.t_s + 1e-9]
        self._held = [(t, r) for t, r in self._held if t > self.t_s + 1e-9]
        self._queue.extend(rest + due)
        return super().poll(timeout_s)


def test_answers_held_for_seconds_are_waited_for_and_nothing_is_refused(tmp_path):
    """2 s of backlog on every answer: the first TIMESYNC round trip (2 s) sets the waits to
    2.5 round trips, so every command, parameter read and PARAM_SET is confirmed at its first
    try (with 0.5 s waits and 3 tries every command would be lost; the parameter unknown)."""
    f = Flight(tmp_path, autopilot_params=(("WPNAV_ACCEL", 500.0),))
    f.link = f.session.link = BackloggedLink(f.clock, hold_s=2.0)
    f.session.commands.link = f.session.steps.link = f.session.streams.link = f.link
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.link.params["WPNAV_ACCEL"] == 250.0  # set, verified, then restored
    assert "param WPNAV_ACCEL: 250 -> 500" in f.log.events
    assert f.session.commands.ack_timeout_s() == pytest.approx(2.5 * 2.0, abs=0.1)
    kinds = f.link.sent_kinds()
    for k in ("set_mode", "arm", "takeoff", "land"):
        assert kinds.count(k) == 1, (k, kinds.count(k))  # confirmed at the first try
    assert kinds.count("param_set") == 2  # the set and the restore, once each


def test_without_timesync_the_acks_own_round_trips_set_the_waits(tmp_path):
    """A vehicle that does not answer TIMESYNC, answers held 1.2 s: the first command needs its
    retries (0.5 s waits), its late ACK is a 1.2 s round trip, and from then on the waits are
    3 s: every later command and PARAM_SET is confirmed at its first try."""
    f = Flight(tmp_path, autopilot_params=(("WPNAV_ACCEL", 500.0),))
    f.link = f.session.link = BackloggedLink(f.clock, hold_s=1.2, timesync=False)
    f.session.commands.link = f.session.steps.link = f.session.streams.link = f.link
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.session.commands.ack_timeout_s() == pytest.approx(2.5 * 1.2, abs=0.1)
    kinds = f.link.sent_kinds()
    for k in ("arm", "takeoff", "land"):
        assert kinds.count(k) == 1, (k, kinds.count(k))
    assert kinds.count("param_set") == 2 and f.link.params["WPNAV_ACCEL"] == 250.0


class HeartbeatsLostAfterModeLink(FakeLink):
    """A FakeLink whose heartbeats are lost for ``lost_s`` of vehicle time after the mode
    command (one run of bad luck at 40 % loss: 0.4^5 = 1 % of 5 s windows), its other telemetry
    showing 40 % loss in the sequence numbers."""

    def __init__(self, clock, lost_s: float):
        super().__init__(clock)
        self.lost_s, self.mode_at_s = lost_s, None

    def set_mode(self, name: str) -> None:
        if self.mode_at_s is None:
            self.mode_at_s = self.t_s
        super().set_mode(name)

    def poll(self, timeout_s: float = 0.0) -> list:
        if self.mode_at_s is not None and self.t_s < self.mode_at_s + self.lost_s:
            kept = [r for r in self._queue if not isinstance(r, codec.Heartbeat)]
            self._queue.clear()
            self._queue.extend(kept)
        out = super().poll(timeout_s)
        st = self.stats
        st.lost = round(st.received_total * 0.4 / 0.6)
        return out


def test_a_run_of_lost_heartbeats_after_a_mode_change_is_waited_out_at_the_loss_seen(tmp_path):
    """5 s without a heartbeat after GUIDED was accepted: on a clean link's 3.5 s wait the flight
    would time out "waiting for GUIDED in the heartbeat"; at the 40 % loss the sequence numbers
    show, the wait covers 13 heartbeats (13.5 s) and the flight goes on."""
    f = Flight(tmp_path)
    f.link = f.session.link = HeartbeatsLostAfterModeLink(f.clock, lost_s=5.0)
    f.session.commands.link = f.session.steps.link = f.session.streams.link = f.link
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert "mode GUIDED: accepted" in f.log.events
