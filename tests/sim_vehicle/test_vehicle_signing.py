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


# ---------------------------------------------------------------- --signing-key-file (issue 13)
def _key_file(tmp_path, text: str, mode: int):
    import os

    p = tmp_path / "vehicle.key"
    p.write_text(text)
    os.chmod(p, mode)
    return str(p)


def _run(*args: str):
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "sim_vehicle", *args], capture_output=True, text=True, timeout=30
    )


def test_signing_key_file_passphrase_and_hex(tmp_path):
    import os

    hex_key = hashlib.sha256(b"another key").hexdigest()
    for text, key in (("correct horse\n", KEY), (hex_key + "\n", bytes.fromhex(hex_key))):
        path = _key_file(tmp_path, text, 0o600)
        with running_vehicle("--signing-key-file", path) as (proc, gcs):
            cmdline = open(f"/proc/{proc.pid}/cmdline", "rb").read()
            assert text.strip().encode() not in cmdline and key.hex().encode() not in cmdline
            gcs.mav.command_long_send(
                1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0
            )
            assert gcs.wait("COMMAND_ACK", 1.0) is None  # unsigned: ignored
            gcs.conn.setup_signing(key, sign_outgoing=True)
            ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert ack.get_signed()
        out, err = proc.stdout.read().decode(), proc.stderr.read().decode()
        for secret in (text.strip(), key.hex()):
            assert secret not in out and secret not in err  # never printed or logged
        assert "warning" not in err
        os.remove(path)


def test_signing_key_file_refused_when_group_or_others_can_access(tmp_path):
    for mode in (0o644, 0o640, 0o604, 0o660):
        path = _key_file(tmp_path, "correct horse\n", mode)
        r = _run("--signing-key-file", path)
        assert r.returncode == 2, (mode, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "--signing-key-file" in lines[0] and f"{mode:04o}" in lines[0]
        assert "too open" in lines[0] and "correct horse" not in r.stderr
        assert "Traceback" not in r.stderr


def test_signing_key_file_bad_input_one_line(tmp_path):
    cases = {
        "missing": str(tmp_path / "nope.key"),
        "empty": _key_file(tmp_path, "\n", 0o600),
    }
    for why, path in cases.items():
        r = _run("--signing-key-file", path)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and "--signing-key-file" in lines[0], why
    two = _key_file(tmp_path, "correct horse\n", 0o600)
    r = _run("--signing-key-file", two, "--signing-key", "correct horse")
    assert r.returncode == 2 and "not allowed with" in r.stderr  # one or the other


def test_signing_key_flag_warns_that_it_is_visible():
    with running_vehicle("--signing-key", "correct horse") as (proc, _gcs):
        pass
    err = proc.stderr.read().decode()
    assert "warning" in err and "--signing-key-file" in err and "visible" in err
    assert "correct horse" not in err and KEY.hex() not in proc.stdout.read().decode()
