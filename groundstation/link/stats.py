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
    # The vehicle's frames by their sequence numbers, per (system, component) (``sequence``):
    frames_received: int = 0  # distinct frames (a duplicate counted once)
    lost: int = 0  # missing from the sequence numbers, late arrivals not counted
    duplicated: int = 0  # a frame number seen again (dropped before decoding)
    reordered: int = 0  # a frame that came after a newer one of the same sender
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

    def per_direction(self) -> dict:
        """summary.json's ``link``: what the vehicle sent us as its sequence numbers tell it
        (``down``), and what we sent (``up``: the vehicle's own counts are in its log)."""
        seen = self.frames_received + self.lost
        return {
            "down": {
                "received": self.frames_received,
                "lost": self.lost,
                "duplicated": self.duplicated,
                "reordered": self.reordered,
                "loss_ratio": round(self.lost / seen, 6) if seen else 0.0,
            },
            "up": {"sent": self.sent_total},
        }
