"""Lockstep over a lossy link, the ground station's side: a lost SIM_STEP or a lost ACK is sent
again (same sequence number) and the vehicle is never stepped twice. Real flight core, FakeLink
(which dedupes by sequence number as sim_vehicle does) and a fake wall clock."""

from __future__ import annotations

import numpy as np
import pytest
from test_statuses import Flight

from groundstation.flight import FlightStatus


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


def test_a_retry_waits_step_retry_wall_s(tmp_path):
    f = Flight(tmp_path, step_retry_wall_s=0.2)
    f.link.lose_acks = {30}
    wall0 = f.clock.t
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED
    assert f.session.steps.retries == 1
    # the fake wall clock passes only while the core waits: the one retry cost ~0.2 s
    clean = Flight(tmp_path / "clean", step_retry_wall_s=0.2)
    (tmp_path / "clean").mkdir()
    wall1 = clean.clock.t
    clean.fly()
    extra = (f.clock.t - wall0) - (clean.clock.t - wall1)
    assert 0.15 <= extra <= 0.3, extra


def test_steps_never_acknowledged_still_end_in_vehicle_lost(tmp_path):
    f = Flight(tmp_path)
    f.link.step_ack_until_s = 12.0
    wall0 = f.clock.t
    out = f.fly()
    assert out.status is FlightStatus.VEHICLE_LOST
    assert "did not acknowledge SIM_STEP within 2.0 s" in out.reason
    assert f.clock.t - wall0 == pytest.approx(2.0, abs=0.2)
    # retried every step_retry_wall_s meanwhile, a bounded number of times
    expected = f.cfg.step_timeout_wall_s / f.cfg.step_retry_wall_s
    assert expected - 3 <= f.session.steps.retries <= expected + 1
