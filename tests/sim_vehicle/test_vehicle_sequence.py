"""MAVLink sequence numbers: every message advances its endpoint's counter, so a receiver's loss
count (pymavlink's mav_loss, MAVProxy's link stats) reads zero on a clean loopback link."""

from __future__ import annotations

from sim_vehicle_harness import running_vehicle


def test_sequence_numbers_advance_and_nothing_is_lost():
    with running_vehicle() as (_proc, gcs):
        first = len(gcs.received)
        for _ in range(20):
            gcs.step(0.1)
        seqs = [m.get_seq() for m in gcs.received[first:]]  # everything, the ACKs included
        assert len(seqs) > 50
        steps = {(b - a) % 256 for a, b in zip(seqs, seqs[1:], strict=False)}
        assert steps == {1}, steps
        assert gcs.conn.mav_loss == 0
