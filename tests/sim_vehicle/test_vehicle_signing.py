"""MAVLink 2 signing: signed vehicle output, unsigned / wrongly signed commands ignored."""

from __future__ import annotations

import hashlib

from sim_vehicle_harness import GUIDED, mavlink, running_vehicle

KEY = hashlib.sha256(b"correct horse").digest()


def test_signed_link():
    with running_vehicle("--signing-key", "correct horse") as (_, gcs):
        hb = gcs.wait("HEARTBEAT", 3.0)
        assert hb.get_signed() is False  # the client has no key yet: it cannot verify
        assert len(hb.get_msgbuf()) == 12 + 9 + 13  # ...but the 13-byte signature is there
        # Unsigned command: ignored, no ACK.
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0)
        assert gcs.wait("COMMAND_ACK", 1.0) is None
        # Wrong key: ignored too.
        gcs.conn.setup_signing(hashlib.sha256(b"wrong").digest(), sign_outgoing=True)
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0)
        assert gcs.wait("COMMAND_ACK", 1.0, cond=lambda m: m.get_type() == "COMMAND_ACK") is None
        # Right key: accepted, and what the vehicle sends verifies.
        gcs.conn.setup_signing(KEY, sign_outgoing=True)
        ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.get_signed()
        msgs = gcs.step(0.5)
        assert msgs and all(m.get_signed() for m in msgs)
        assert gcs.mav.signing.goodsig_count > 0


def test_bad_signing_key_flag():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "sim_vehicle", "--signing-key", ""],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "--signing-key" in r.stderr
