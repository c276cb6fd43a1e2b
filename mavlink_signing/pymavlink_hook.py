"""Put a SignatureVerifier into a pymavlink ``MAVLink`` object (duck-typed: no pymavlink import).

pymavlink's generated ``MAVLink.decode`` calls ``self.check_signature(msgbuf, srcSystem,
srcComponent)`` for a signed frame when ``signing.secret_key`` is set, and
``signing.allow_unsigned_callback(mav, msg_id)`` for an unsigned frame or one whose check failed.
Its own ``check_signature`` stores the stream's timestamp before it compares the signature (the
forged-timestamp lockout); ``VerifyingHook`` replaces it on the instance with the
shared verifier, and counts an unsigned frame once (not again after a failed signature).

Used by sim_vehicle/mavlink_server.py (receive only) and groundstation/link/mavlink_link.py
(receive, and the same object signs what the ground station sends).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from .verifier import ACCEPTED, SignatureVerifier, signing_timestamp

MAVLINK_MSG_ID_RADIO_STATUS = 109  # radios cannot sign; ArduPilot accepts it unsigned too
MAVLINK_IFLAG_SIGNED = 0x01


def wall_signing_timestamp() -> int:
    """The receiver's clock as a signing timestamp (wall clock, as the spec requires)."""
    return signing_timestamp(time.time())


class VerifyingHook:
    """Installs ``verifier`` into ``mav`` (a pymavlink MAVLink): only frames it accepts decode.

    ``sign_outgoing``: the same object also signs what is sent through it, with ``link_id`` and a
    timestamp that is max(last + 1, the wall clock) for every frame (``stamp`` before each send;
    ``wrap_send`` does that for every ``*_send`` call)."""

    def __init__(
        self,
        mav,
        verifier: SignatureVerifier,
        key: bytes,
        *,
        sign_outgoing: bool = False,
        link_id: int = 0,
        now_ts: Callable[[], int] = wall_signing_timestamp,
        allow_unsigned_ids: frozenset[int] = frozenset({MAVLINK_MSG_ID_RADIO_STATUS}),
        initial_timestamp: int = 0,
    ) -> None:
        self.verifier = verifier
        self._now_ts = now_ts
        self._allow_ids = allow_unsigned_ids
        self._signed_rejected = False
        self.last_verdict: str | None = None
        sg = mav.signing
        sg.secret_key = key
        sg.sign_outgoing = sign_outgoing
        sg.link_id = link_id & 0xFF
        sg.timestamp = max(now_ts(), initial_timestamp)  # e.g. the stored one (timestamp_file)
        sg.allow_unsigned_callback = self.allow_unsigned
        mav.check_signature = self.check_signature  # the instance attribute shadows the method
        self._mav = mav

    def check_signature(self, msgbuf, srcSystem, srcComponent) -> bool:  # noqa: N803
        verdict = self.verifier.check(msgbuf, srcSystem, srcComponent, self._now_ts())
        self.last_verdict = verdict
        ok = verdict == ACCEPTED
        self._signed_rejected = not ok
        return ok

    def allow_unsigned(self, mav, msg_id: int) -> bool:
        """pymavlink asks this for unsigned frames and for signed ones that failed the check."""
        if self._signed_rejected:  # already counted under its reason
            self._signed_rejected = False
            return False
        if msg_id in self._allow_ids:
            return True
        self.verifier.count_unsigned()
        self.last_verdict = "unsigned"
        return False

    def stamp(self) -> None:
        """Before a send: the next frame's timestamp is the largest of the last + 1 (pymavlink
        adds 1 per frame), the wall clock, and the newest timestamp accepted from the peer (the
        spec's rule, which pymavlink's own check applies and the C library too: a peer whose
        clock runs ahead of ours does not take our frames for a stale new stream)."""
        sg = self._mav.signing
        sg.timestamp = max(sg.timestamp, self._now_ts(), self.verifier.newest_accepted)

    @property
    def timestamp(self) -> int:
        """The next timestamp this object will sign with (what to store)."""
        return self._mav.signing.timestamp

    def wrap_send(self) -> None:
        """Every ``mav.*_send(...)`` (they all go through ``mav.send``) is stamped first."""
        send = self._mav.send

        def stamped_send(mavmsg, *a, **kw):
            self.stamp()
            return send(mavmsg, *a, **kw)

        self._mav.send = stamped_send
