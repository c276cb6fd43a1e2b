"""What crossed the link: counters every Link implementation keeps (no pymavlink here)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field


@dataclass
class LinkStats:
    """Counters of what crossed the link (receive side counts decoded MAVLink messages)."""

    received: Counter = field(default_factory=Counter)
    received_ids: Counter = field(default_factory=Counter)  # the same, by message id
    sent: Counter = field(default_factory=Counter)
    bad_frames: int = 0
    lost: int = 0  # messages missing from the vehicle's sequence numbers (pymavlink's mav_loss)
    # telemetry that cannot be true (link/sanity.py), a second source, bad datagrams: by reason
    dropped: Counter = field(default_factory=Counter)
    signed: bool = False  # the link signs and verifies (a key was given)
    signing_accepted: int = 0  # frames the verifier accepted
    signing_rejected: Counter = field(default_factory=Counter)  # by mavlink_signing's reasons

    @property
    def received_total(self) -> int:
        return sum(self.received.values())

    @property
    def sent_total(self) -> int:
        return sum(self.sent.values())
