"""The link's lost / duplicated / reordered counts from MAVLink sequence numbers
(groundstation/link/sequence.py), checked against sim_vehicle's own impairment (its seeded counts
of what it lost, duplicated and held back), frames built and parsed by pymavlink."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from groundstation.link.sequence import SequenceTracker  # noqa: E402
from sim_vehicle.impairment import Channel, ImpairmentParams  # noqa: E402


def _feed(tracker: SequenceTracker, frames, sysid=1, compid=1) -> list[str]:
    """``frames``: (sequence number, the frame's index in the sender's stream); the index
    stands for its checksum (the same frame again has the same)."""
    return [tracker.on_frame(sysid, compid, i % 256, crc=i) for i in frames]


def test_in_order_frames_and_a_wrap_lose_nothing():
    t = SequenceTracker()
    kinds = _feed(t, range(250, 850))
    c = t.counts()
    assert (c.received, c.lost, c.duplicated, c.reordered) == (600, 0, 0, 0)
    assert kinds[0] == "first" and set(kinds[1:]) == {"next"}


def test_gap_duplicate_and_late_frame_each_counted_once():
    t = SequenceTracker()
    # 0 1 2 [3 4 missing] 5, 5 again, then 3 late; 4 never comes
    kinds = _feed(t, [0, 1, 2, 5, 5, 3, 6])
    assert kinds == ["first", "next", "next", "gap", "duplicate", "late", "next"]
    c = t.counts()
    assert (c.received, c.lost, c.duplicated, c.reordered) == (6, 1, 1, 1)
    assert c.loss_ratio == pytest.approx(1 / 7)


def test_pymavlinks_count_reads_a_duplicate_as_255_lost():
    """What MAVProxy's link stats count (pymavlink mavfile.post_message): the reason for this
    module. Re-derived here from its rule, (seq - (last + 1)) % 256 per frame."""
    seqs = [0, 1, 2, 2, 3]
    mav_loss, last = 0, None
    for s in seqs:  # noqa: B007
        if last is not None and s != (last + 1) % 256:
            mav_loss += (s - (last + 1)) % 256
        last = s
    assert mav_loss == 255  # one duplicate
    t = SequenceTracker()
    _feed(t, seqs)
    assert (t.counts().lost, t.counts().duplicated) == (0, 1)


def test_frames_sent_before_the_first_heard_are_late_not_a_wrap():
    t = SequenceTracker()
    assert _feed(t, [10, 8, 11, 9, 12]) == ["first", "late", "next", "late", "next"]
    c = t.counts()
    assert (c.received, c.lost, c.reordered) == (5, 0, 2)


def test_senders_are_counted_apart():
    t = SequenceTracker()
    for i in range(10):
        t.on_frame(1, 1, i, crc=i)
        t.on_frame(1, 154, 100 + 2 * i, crc=i)  # a gimbal losing every other frame
        t.on_frame(2, 1, 7, crc=7)  # another system, the same frame again: its own
    assert t.counts(1).lost == 9 and t.counts(1).duplicated == 0
    assert t.counts(2).duplicated == 9
    assert t.by_sender()[(1, 154)].lost == 9


def test_a_gap_longer_than_the_window_after_a_blackout_is_lost_not_late():
    t = SequenceTracker()
    _feed(t, range(0, 300))
    _feed(t, range(500, 520))  # 200 frames lost in a blackout: 56 behind in 8 bits
    c = t.counts()
    assert c.lost == 200 and c.reordered == 0 and c.duplicated == 0


@pytest.mark.parametrize(
    "params",
    [
        ImpairmentParams(loss_pct=20.0),
        ImpairmentParams(loss_pct=20.0, latency_s=0.1, dup_pct=5.0, reorder_pct=5.0),
        ImpairmentParams(loss_pct=5.0, jitter_s=0.03, dup_pct=10.0),
        # a blackout of 100 frames (more than 255 in a row are counted modulo 256: 8-bit numbers)
        ImpairmentParams(
            loss_pct=40.0, latency_s=0.3, reorder_pct=20.0, outage_start_s=1.5, outage_s=0.1
        ),
    ],
)
@pytest.mark.parametrize("seed", [0, 7])
def test_counts_equal_the_impairments_own(params, seed):
    """The vehicle's downlink through sim_vehicle's impairment: 10 frames every 10 ms tick of
    vehicle time (each its own message id class), delivered as due after each tick. The
    tracker's lost and duplicated equal the impairment's counts (less the losses at the ends,
    which no sequence gap shows); its late frames equal those
    an independent check finds in the delivery order (a frame after one sent later)."""
    ch = Channel(params, seed=seed, direction="down")
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    t = SequenceTracker()
    arrived: list[int] = []  # each delivered frame's index, in delivery order
    n_frames = 0
    for tick in range(300):
        t_s = tick * 0.01
        for k in range(10):
            msg = mavlink2.MAVLink_named_value_int_message(n_frames, b"i", k)
            buf = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256
            ch.offer(t_s, buf, 1000 + k)
            n_frames += 1
        due = ch.due(t_s)
        if tick == 299:
            due += ch.due(None)
        for buf in due:
            (m,) = parser.parse_buffer(buf)
            t.on_frame(m.get_srcSystem(), m.get_srcComponent(), m.get_seq(), m.get_crc())
            arrived.append(m.time_boot_ms)
    counts, c = ch.counts, t.counts(1)
    assert counts.offered == n_frames
    # losses before the first frame heard and after the newest show in no sequence gap
    never = set(range(n_frames)) - set(arrived)
    unseen_ends = sum(1 for i in never if i < arrived[0] or i > max(arrived))
    assert c.lost == counts.lost + counts.blacked_out - unseen_ends
    assert c.duplicated == counts.duplicated
    assert c.received == len(set(arrived)) == n_frames - counts.lost - counts.blacked_out
    seen, late, newest = set(), 0, -1
    for i in arrived:
        if i in seen:
            continue
        seen.add(i)
        late += i < newest
        newest = max(newest, i)
    assert c.reordered == late
    if params.reorder_pct or params.jitter_s:
        assert late > 0  # the check saw something to count
