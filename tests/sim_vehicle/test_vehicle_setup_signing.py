"""SETUP_SIGNING over the link is never accepted: the key only changes by restarting with a file.

Even a SETUP_SIGNING that is itself signed with the current key does not install its new key
(the MAVLink spec: SETUP_SIGNING only over a secure link, e.g. USB; docs/security.md).
"""

from __future__ import annotations

import hashlib
import time

from sim_vehicle_harness import GUIDED, mavlink, running_vehicle

KEY = hashlib.sha256(b"correct horse").digest()
NEW = hashlib.sha256(b"attacker's new key").digest()


def test_setup_signing_over_the_link_changes_nothing():
    with running_vehicle("--signing-key", "correct horse") as (_, gcs):
        gcs.conn.setup_signing(KEY, sign_outgoing=True)
        now = int((time.time() - 1420070400) * 100_000)
        gcs.mav.setup_signing_send(1, 1, list(NEW), now)  # signed with the current key
        gcs.mav.setup_signing_send(0, 0, list(NEW), now + 1)  # broadcast
        time.sleep(0.3)
        gcs.conn.setup_signing(NEW, sign_outgoing=True)
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0)
        assert gcs.wait("COMMAND_ACK", 1.0) is None  # the new key is not the vehicle's
        gcs.conn.setup_signing(KEY, sign_outgoing=True)
        ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED  # the old one is
