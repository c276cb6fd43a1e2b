"""Lockstep over a lossy link, the ground station's side: a lost SIM_STEP or a lost ACK is sent
again (same sequence number) and the vehicle is never stepped twice. Real flight core, FakeLink
(which dedupes by sequence number as sim_vehicle does) and a fake wall clock."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fakes import FakeLink
from test_statuses import Flight

from groundstation.flight import FlightStatus
from groundstation.flight.step_clock import (
    RETRY_FLOOR_WALL_S,
    RETRY_MIN_SAMPLES,
    RETRY_RTT_FACTOR,
    RETRY_WINDOW,
    RoundTrips,
)
from groundstation.link import codec


class SlowAckLink(FakeLink):
    """A FakeLink whose SIM_STEP ACKs arrive ``ack_after_wall_s`` of (fake) wall time after the
    SIM_STEP: the step's round trip."""

    def __init__(self, clock, ack_after_wall_s: float):
        super().__init__(clock)
        self.ack_after_wall_s = ack_after_wall_s
        self._late: list[tuple[float, object]] = []

    def sim_step(self, dt_s: float, seq: int = 0) -> None:
        n = len(self._queue)
        super().sim_step(dt_s, seq)
        fresh = list(self._queue)[n:]
        for rec in fresh:
            if isinstance(rec, codec.CommandAck) and rec.command == codec.Cmd.SIM_STEP:
                self._queue.remove(rec)
                self._late.append((self.clock.t + self.ack_after_wall_s, rec))

    def poll(self, timeout_s: float = 0.0) -> list:
        due = [r for t, r in self._late if t <= self.clock.t + 1e-12]
        if due:
            self._late = [(t, r) for t, r in self._late if t > self.clock.t + 1e-12]
            self._queue.extend(due)
        elif self._late and not self._queue:  # nothing else: wait until the ACK (or timeout)
            wait = min(timeout_s, self._late[0][0] - self.clock.t)
            self.clock.t += max(wait, 0.0)
            return self.poll(0.0) if wait < timeout_s or wait == 0.0 else []
        return super().poll(timeout_s)


def _retry_cost_wall_s(tmp_path, lose_acks: set[int], **cfg) -> float:
    """Wall time one flight spent beyond the same flight on a link that loses nothing."""
    walls = []
    for name, lost in (("lossy", lose_acks), ("clean", set())):
        (tmp_path / name).mkdir()
        f = Flight(tmp_path / name, **cfg)
        f.link = SlowAckLink(f.clock, 0.002)
        f.session = type(f.session)(
            f.link, f.cfg, f.session.frame, f.sink, f.session.estimator, f.log, clock=f.clock
        )
        f.link.lose_acks = set(lost)
        wall0 = f.clock.t
        out = f.fly()
        assert out.status is FlightStatus.COMPLETED, out.reason
        assert f.session.steps.retries == len(lost)
        walls.append(f.clock.t - wall0)
    return walls[0] - walls[1]


def test_the_resend_wait_follows_the_measured_round_trips():
    trips = RoundTrips(ceiling_wall_s=0.03)
    for _ in range(RETRY_MIN_SAMPLES - 1):
        trips.add(0.1, 0.001)
    assert trips.resend_after_s(0.1) == 0.03  # too few to say: the ceiling
    trips.add(0.1, 0.002)
    assert trips.resend_after_s(0.1) == pytest.approx(RETRY_RTT_FACTOR * 0.002)
    assert trips.resend_after_s(0.5) == 0.03  # another step length: its own round trips
    trips.add(0.1, 0.5)  # one very slow trip (a loaded machine): never beyond the ceiling
    assert trips.resend_after_s(0.1) == 0.03
    for _ in range(RETRY_WINDOW):  # ... and forgotten after RETRY_WINDOW newer ones
        trips.add(0.1, 1e-5)
    assert trips.resend_after_s(0.1) == RETRY_FLOOR_WALL_S


def test_lost_steps_and_lost_acks_are_retried_and_step_the_vehicle_once(tmp_path):
    f = Flight(tmp_path)
    f.link.lose_steps = {5, 40, 41, 200}  # the SIM_STEP itself lost (first try)
    f.link.lose_acks = {6, 77, 78, 150}  # executed, but the ACK lost: the retry is a repeat
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    # every ACKed step executed exactly once: the vehicle's count is the ground station's
    assert f.link.steps_executed == f.session.steps.acked_steps == f.link.last_step_seq
    # one retry per lost datagram (each was lost once)
    assert f.session.steps.retries == 8
    # the vehicle's clock ran exactly as far as the ground station believes
    assert f.link.t_s == pytest.approx(f.session.t_s, abs=1e-9)
    assert np.allclose(np.diff([t.t_s for t in f.sink.ticks]), 0.1)


def test_a_retry_waits_a_few_measured_round_trips(tmp_path):
    # ACKs 2 ms after the SIM_STEP: a lost ACK costs about RETRY_RTT_FACTOR round trips, far
    # below the 0.2 s ceiling
    extra = _retry_cost_wall_s(tmp_path, {30}, step_retry_wall_s=0.2)
    assert 0.5 * RETRY_RTT_FACTOR * 0.002 <= extra <= 2 * RETRY_RTT_FACTOR * 0.002, extra


def test_before_any_round_trip_is_measured_a_retry_waits_step_retry_wall_s(tmp_path):
    extra = _retry_cost_wall_s(tmp_path, {2}, step_retry_wall_s=0.2)
    assert 0.15 <= extra <= 0.3, extra


def test_over_a_lossy_link_each_sim_step_goes_out_in_copies_and_steps_once(tmp_path):
    f = Flight(tmp_path)
    f.link.stats.lost = 10**6  # the vehicle's sequence numbers show heavy loss
    copies = f.session.commands.step_copies()
    assert copies == f.cfg.max_step_copies > 1
    f.link.lose_steps = {5, 40}  # a lost copy is covered by the next copy: no retry
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.session.steps.retries == 0
    assert f.link.stats.sent["SIM_STEP"] == copies * f.session.steps.acked_steps
    assert f.link.steps_executed == f.session.steps.acked_steps == f.link.last_step_seq


def test_a_step_whose_every_copy_is_lost_is_resent_in_as_many_copies(tmp_path):
    f = Flight(tmp_path)
    f.link.stats.lost = 10**6
    copies = f.session.commands.step_copies()
    f.link.lose_step_sends = {5: copies, 40: copies + 1}  # 40: one copy of its resend lost too
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.session.steps.retries == 2  # each one resend, of `copies` SIM_STEPs
    assert f.link.stats.sent["SIM_STEP"] == copies * (f.session.steps.acked_steps + 2)
    assert f.link.steps_executed == f.session.steps.acked_steps == f.link.last_step_seq


def test_steps_never_acknowledged_still_end_in_vehicle_lost(tmp_path):
    f = Flight(tmp_path)
    f.link.step_ack_until_s = 12.0
    wall0 = f.clock.t
    out = f.fly()
    assert out.status is FlightStatus.VEHICLE_LOST
    assert "did not acknowledge SIM_STEP within 2.0 s" in out.reason
    assert f.clock.t - wall0 == pytest.approx(2.0, abs=0.2)
    # retried meanwhile, each wait twice the last from a few round trips up to step_retry_wall_s:
    # a bounded number of times (a dead vehicle is not flooded)
    expected = f.cfg.step_timeout_wall_s / f.cfg.step_retry_wall_s
    doublings = math.ceil(math.log2(f.cfg.step_retry_wall_s / RETRY_FLOOR_WALL_S))
    assert expected - 3 <= f.session.steps.retries <= expected + doublings + 1
