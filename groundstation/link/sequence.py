"""What a MAVLink sender's sequence numbers say about the link: frames lost, duplicated and
reordered, per (system, component). Pure: no pymavlink, no sockets.

Every MAVLink frame carries an 8-bit sequence number that its sender increments per frame. The
count MAVProxy shows (``link`` command, ``master.mav_loss``) is pymavlink's ``mavfile.post_message``:
per (system, component), a frame whose number is not the last one + 1 adds
``(seq - (last + 1)) % 256`` to the loss. So a duplicate (same number again) adds 255 and a frame
that overtook 10 others adds 10 and then 246 for each of the 10 when they arrive: a link that
delivers late or twice reads as nearly all lost.

Here the number is unwrapped against the newest frame seen (``newest``), and the last
``WINDOW`` numbers are remembered as seen (with the frame's checksum) or missing:
- ahead of ``newest`` by ``d``: ``d - 1`` frames are missing (counted lost for now);
- a missing number arriving: late (``reordered``), no longer lost;
- a number seen with the same checksum: ``duplicated`` (the same frame again);
- a number behind ``newest`` that was seen with another checksum, or is older than the window:
  ahead, the sender's numbers having wrapped past a long gap (a blackout), as pymavlink takes it;
- early in a stream (the first ``WINDOW`` frames), a number up to ``START_SLACK`` behind the
  first frame heard: late (sent before it, it overtook nothing we counted).
A number still missing when it falls out of the window stays lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field

WINDOW = 128  # half the sequence space: a frame later than this is counted lost, not late
START_SLACK = 32  # frames sent before the first one heard that may still come (late)


@dataclass
class SequenceCounts:
    """One sender's (or the sum of several senders') frames as the receiver saw them."""

    received: int = 0  # distinct frames (a duplicate once)
    lost: int = 0  # missing from the numbers and not (yet) come late
    duplicated: int = 0
    reordered: int = 0  # came after a newer frame of the same sender

    @property
    def loss_ratio(self) -> float:
        """Lost over expected (received + lost); 0 before anything arrived."""
        n = self.received + self.lost
        return self.lost / n if n else 0.0

    def add(self, other: SequenceCounts) -> SequenceCounts:
        return SequenceCounts(
            received=self.received + other.received,
            lost=self.lost + other.lost,
            duplicated=self.duplicated + other.duplicated,
            reordered=self.reordered + other.reordered,
        )


@dataclass
class _Sender:
    newest: int  # unwrapped number of the newest frame
    start: int  # ... of the first frame heard
    seen: dict[int, int | None] = field(default_factory=dict)  # number -> checksum
    missing: set[int] = field(default_factory=set)
    counts: SequenceCounts = field(default_factory=SequenceCounts)


class SequenceTracker:
    """Counts per (system id, component id) from the sequence number of each frame received."""

    def __init__(self) -> None:
        self._senders: dict[tuple[int, int], _Sender] = {}

    def on_frame(self, sysid: int, compid: int, seq: int, crc: int | None = None) -> str:
        """One frame (``crc``: its checksum, which tells a duplicate from a frame a whole wrap
        ahead); returns what it was: "first", "next", "gap", "late" or "duplicate"."""
        key = (sysid, compid)
        s = self._senders.get(key)
        if s is None:
            n = seq & 0xFF
            self._senders[key] = _Sender(
                newest=n, start=n, seen={n: crc}, counts=SequenceCounts(received=1)
            )
            return "first"
        c = s.counts
        behind = (s.newest - seq) % 256
        if behind < WINDOW:
            n = s.newest - behind
            if n in s.seen:
                if s.seen[n] == crc:
                    c.duplicated += 1
                    return "duplicate"
            elif n in s.missing:
                s.missing.discard(n)
                s.seen[n] = crc
                c.lost -= 1
                c.reordered += 1
                c.received += 1
                return "late"
            elif s.newest - s.start < WINDOW and s.start - START_SLACK <= n < s.start:
                s.seen[n] = crc  # sent before the first frame heard: late, nothing was lost
                c.reordered += 1
                c.received += 1
                return "late"
        ahead = (seq - s.newest) % 256 or 256
        new = s.newest + ahead
        gap = range(s.newest + 1, new)
        s.missing.update(gap)
        c.lost += len(gap)
        c.received += 1
        s.seen[new] = crc
        s.newest = new
        floor = new - WINDOW
        if len(s.seen) >= 2 * WINDOW or len(s.missing) >= WINDOW:
            s.seen = {x: v for x, v in s.seen.items() if x > floor}
            s.missing = {x for x in s.missing if x > floor}
        return "next" if not gap else "gap"

    def counts(self, sysid: int | None = None) -> SequenceCounts:
        """The sum over every sender (of ``sysid`` only, if given)."""
        total = SequenceCounts()
        for (sid, _), s in self._senders.items():
            if sysid is None or sid == sysid:
                total = total.add(s.counts)
        return total

    def by_sender(self) -> dict[tuple[int, int], SequenceCounts]:
        return {k: s.counts for k, s in self._senders.items()}
