"""MAVLink 2 signature verification that resists forgery and replay (pure: no sockets, no pymavlink).

Shared by both processes (sim_vehicle and groundstation import it; neither imports the other).

pymavlink's generated `MAVLink.check_signature` stores a stream's timestamp *before* it compares
the signature, so one forged packet that copies a client's (link id, system id, component id) with
a large timestamp makes every later genuine packet "old". This verifier does what the
MAVLink C library (mavlink_helpers.h, mavlink_signature_check) does, in this order:

1. the signature (first 6 bytes of sha256(key + header + payload + crc + link id + timestamp)),
   compared in constant time; nothing is stored unless it verifies;
2. per (link id, system id, component id) stream, only strictly increasing timestamps;
3. a new stream only if its timestamp is at most one minute behind the receiver's clock
   (MAVLink spec: "Accepting incoming packets"); the receiver's clock is max(wall clock, newest
   accepted timestamp), as in the C library.

The stream table holds at most `max_streams` entries (least recently used evicted). Only streams
whose signature verified are stored, so forgers cannot fill it or touch it. A key holder inventing
more than `max_streams` streams can evict a genuine stream; its packets of the last minute could
then be replayed once as a "new" stream (the C library instead refuses new streams once its 16
slots are full, which lets that key holder lock every new client out).
"""

from __future__ import annotations

import hashlib
import hmac
from collections import OrderedDict
from dataclasses import dataclass

SIGNATURE_BLOCK_LEN = 13  # link id (1) + timestamp (6) + signature (6)
NEW_STREAM_MAX_AGE = 6000 * 1000  # one minute in 10 us units (the C library's constant)
DEFAULT_MAX_STREAMS = 64
SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00 UTC

ACCEPTED = "accepted"
UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad_signature"
OLD_TIMESTAMP = "old_timestamp"
NEW_STREAM_TOO_OLD = "new_stream_too_old"
REJECT_REASONS = (UNSIGNED, BAD_SIGNATURE, OLD_TIMESTAMP, NEW_STREAM_TOO_OLD)


def signing_timestamp(unix_s: float) -> int:
    """MAVLink 2 signing timestamp: 10 us units since 2015-01-01."""
    return int(max(unix_s - SIGNING_EPOCH_UNIX_S, 0) * 100_000)


def signature(key: bytes, signed_part: bytes) -> bytes:
    """The 6-byte signature of a frame whose bytes up to (and including) the timestamp are given."""
    return hashlib.sha256(key + signed_part).digest()[:6]


@dataclass
class RejectCounts:
    unsigned: int = 0
    bad_signature: int = 0
    old_timestamp: int = 0
    new_stream_too_old: int = 0

    def total(self) -> int:
        return self.unsigned + self.bad_signature + self.old_timestamp + self.new_stream_too_old


class SignatureVerifier:
    """Verifies signed MAVLink 2 frames against one key; counts rejections by reason."""

    def __init__(self, key: bytes, max_streams: int = DEFAULT_MAX_STREAMS) -> None:
        if len(key) != 32:
            raise ValueError("signing key: expected 32 bytes")
        if max_streams < 1:
            raise ValueError(f"max_streams {max_streams!r}: expected >= 1")
        self._key = key
        self.max_streams = max_streams
        self._streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self.newest_accepted = 0
        self.rejects = RejectCounts()
        self.accepted = 0

    @property
    def n_streams(self) -> int:
        return len(self._streams)

    def count_unsigned(self) -> None:
        self.rejects.unsigned += 1

    def check(self, frame: bytes, src_system: int, src_component: int, now_ts: int) -> str:
        """Verdict for one complete signed frame (signature block at its end); now_ts is the
        receiver's wall clock as a signing timestamp. State changes only when ACCEPTED."""
        if len(frame) < SIGNATURE_BLOCK_LEN + 1:
            self.rejects.bad_signature += 1
            return BAD_SIGNATURE
        if not hmac.compare_digest(signature(self._key, bytes(frame[:-6])), bytes(frame[-6:])):
            self.rejects.bad_signature += 1
            return BAD_SIGNATURE
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, src_system, src_component)
        last = self._streams.get(key)
        if last is not None:
            if ts <= last:
                self.rejects.old_timestamp += 1
                return OLD_TIMESTAMP
        else:
            receiver_ts = max(now_ts, self.newest_accepted)
            if ts + NEW_STREAM_MAX_AGE < receiver_ts:
                self.rejects.new_stream_too_old += 1
                return NEW_STREAM_TOO_OLD
            if len(self._streams) >= self.max_streams:
                self._streams.popitem(last=False)
        self._streams[key] = ts
        self._streams.move_to_end(key)
        self.newest_accepted = max(self.newest_accepted, ts)
        self.accepted += 1
        return ACCEPTED

    def summary(self) -> str:
        """One log line (no key material)."""
        r = self.rejects
        return (
            f"signing: {self.n_streams}/{self.max_streams} streams, {self.accepted} accepted; "
            f"rejected unsigned {r.unsigned}, bad signature {r.bad_signature}, "
            f"old timestamp {r.old_timestamp}, new stream too old {r.new_stream_too_old}"
        )

    def statustext(self) -> str:
        """The same counts in a STATUSTEXT's 50 characters."""
        r = self.rejects
        return (
            f"Sig rej: unsig {r.unsigned} bad {r.bad_signature} old {r.old_timestamp} "
            f"new {r.new_stream_too_old}"
        )[:50]
