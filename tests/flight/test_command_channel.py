"""The command channel against a FakeLink: the TIMESYNC command delay (latency compensation),
and tries and setpoint copies sized to the loss the vehicle's sequence numbers show."""

from __future__ import annotations

import math

import pytest
from test_statuses import Flight

from groundstation.flight import FlightStatus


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
        assert (commands.setpoint_copies(), commands.command_tries()) == (1, 3)
        return
    # the smallest n with loss^n <= goal (copies), with (1 - (1 - loss)^2)^n <= goal (tries)
    copies = next(n for n in range(1, 99) if loss**n <= cfg.setpoint_loss_goal)
    round_trip = 1 - (1 - loss) ** 2
    tries = next(n for n in range(1, 99) if round_trip**n <= cfg.command_fail_goal)
    assert commands.setpoint_copies() == min(copies, cfg.max_setpoint_copies)
    assert commands.command_tries() == max(3, min(tries, cfg.max_command_tries))
    assert math.isfinite(commands.ack_timeout_s())
