"""Signing under attack, over real UDP on loopback (issue 13 item 1): the forged-timestamp lockout
of pymavlink's check_signature, replay, cross-link replay, floods of invented streams. Plus the
pure verifier's rules at their boundaries."""

from __future__ import annotations

import hashlib
import os
import re
import socket
import time

from sim_vehicle_harness import GUIDED, LAND, mavlink, running_vehicle

from mavlink_signing.verifier import (
    ACCEPTED,
    BAD_SIGNATURE,
    NEW_STREAM_MAX_AGE,
    NEW_STREAM_TOO_OLD,
    OLD_TIMESTAMP,
    SignatureVerifier,
    signing_timestamp,
)

KEY = hashlib.sha256(b"correct horse").digest()
WRONG = hashlib.sha256(b"wrong").digest()


def _packer(key: bytes, link_id: int, timestamp: int, sysid: int = 255, compid: int = 190):
    m = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m.signing.secret_key = key
    m.signing.sign_outgoing = True
    m.signing.link_id = link_id
    m.signing.timestamp = timestamp
    return m


def _set_mode(m: mavlink.MAVLink, mode: int) -> bytes:
    cmd = m.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, mode, 0, 0, 0, 0, 0)
    return cmd.pack(m)


def _acks(sock: socket.socket, timeout_s: float) -> list:
    """COMMAND_ACKs arriving on sock within timeout_s (a raw attacker socket)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out, end = [], time.monotonic() + timeout_s
    while time.monotonic() < end:
        sock.settimeout(max(end - time.monotonic(), 0.01))
        try:
            data = sock.recv(65535)
        except (TimeoutError, OSError):
            break
        out += [m for m in parser.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK"]
    return out


def _summary(proc) -> dict[str, int]:
    """The counts of the vehicle's final `signing:` log line (printed when it exits)."""
    text = proc.stdout.read().decode()
    assert KEY.hex() not in text
    line = [ln for ln in text.splitlines() if "signing:" in ln][-1]
    n = [int(x) for x in re.findall(r"\d+", line.split("signing:")[1])]
    keys = ("streams", "cap", "accepted", "unsigned", "bad", "old", "new_old")
    assert len(n) == len(keys), line
    return dict(zip(keys, n, strict=True))


def _signed_gcs(gcs) -> None:
    gcs.conn.setup_signing(KEY, sign_outgoing=True)


def test_forged_timestamp_does_not_lock_out_the_genuine_client():
    with running_vehicle("--signing-key", "correct horse") as (proc, gcs):
        _signed_gcs(gcs)
        ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, LAND)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        vehicle = next(iter(gcs.conn.clients))
        sg = gcs.mav.signing
        # The packet: the client's (link id, sysid, compid), a timestamp a year ahead,
        # a signature made without the key. pymavlink's check_signature stored its timestamp.
        year = 365 * 24 * 3600 * 100_000
        forged = _set_mode(_packer(WRONG, sg.link_id, sg.timestamp + year), LAND)
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        attacker.bind(("127.0.0.1", 0))
        attacker.sendto(forged, vehicle)
        assert _acks(attacker, 1.0) == []
        ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.get_signed()
        attacker.close()
    s = _summary(proc)
    assert s["bad"] == 1 and s["old"] == 0 and s["new_old"] == 0


def test_replay_and_cross_link_replay_rejected():
    with running_vehicle("--signing-key", "correct horse") as (proc, gcs):
        _signed_gcs(gcs)
        assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)[0] is not None
        vehicle = next(iter(gcs.conn.clients))
        # Streams of the client's (sysid, compid) on links other than its own: pymavlink numbers
        # a process's signed links 0, 1, 2, ... (mavutil's global_link_id), so the client's link
        # depends on the tests this process ran before; on the attacker's link, the attacker's
        # first packet would make the client's next one old (the client's stream, not a replay)
        ours = gcs.mav.signing.link_id
        attacker_link, other_link_id, unseen_link = [n for n in range(1, 5) if n != ours][:3]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        genuine = _set_mode(_packer(KEY, attacker_link, signing_timestamp(time.time())), LAND)
        sock.sendto(genuine, vehicle)  # first use: accepted
        acks = _acks(sock, 1.0)
        assert len(acks) == 1 and acks[0].result == mavlink.MAV_RESULT_ACCEPTED
        sock.sendto(genuine, vehicle)  # the same bytes again: old timestamp
        other_link = bytearray(genuine)
        other_link[-13] = other_link_id  # link id is inside the signature
        sock.sendto(bytes(other_link), vehicle)
        assert _acks(sock, 1.0) == []
        # A replay of a week-old genuine packet on a stream never seen: too old for a new stream.
        week_old = signing_timestamp(time.time() - 7 * 24 * 3600)
        sock.sendto(_set_mode(_packer(KEY, unseen_link, week_old), LAND), vehicle)
        assert _acks(sock, 1.0) == []
        ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        sock.close()
    s = _summary(proc)
    assert (s["old"], s["bad"], s["new_old"]) == (1, 1, 1)


def test_flood_of_invented_streams_keeps_table_bounded_and_client_in_control():
    n = 5000
    with running_vehicle("--signing-key", "correct horse") as (proc, gcs):
        _signed_gcs(gcs)
        assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)[0] is not None
        vehicle = next(iter(gcs.conn.clients))
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        now = signing_timestamp(time.time())
        rnd = os.urandom(3 * n)
        t0 = time.monotonic()
        for key in (WRONG, KEY):  # forgers, then a key holder inventing streams
            for i in range(n):
                sysid, compid, link = rnd[3 * i] or 1, rnd[3 * i + 1], rnd[3 * i + 2]
                hb = _packer(key, link, now + i, sysid=sysid, compid=compid)
                buf = hb.heartbeat_encode(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0).pack(hb)
                sock.sendto(buf, vehicle)
                if i % 50 == 0:
                    time.sleep(0.005)  # let the vehicle drain its socket buffer
        time.sleep(1.0)
        ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, LAND)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        # The rejections were reported, rate-limited (first at once, then <= 1 per 5 s).
        texts = [m.text for m in gcs.received if m.get_type() == "STATUSTEXT"]
        reports = [t for t in texts if t.startswith("Sig rej:")]
        assert 1 <= len(reports) <= 2 + (time.monotonic() - t0) / 5.0, reports
        sock.close()
    s = _summary(proc)
    assert s["cap"] == 64 and s["streams"] == 64
    # Loopback UDP drops datagrams when the vehicle's receive buffer is full, so the counts are
    # at most n; far more than the cap got in (the table evicted) and the forgeries were counted.
    assert 0.5 * n <= s["bad"] <= n
    assert s["accepted"] > 10 * 64


def test_unsigned_and_wrong_key_commands_ignored_and_counted():
    with running_vehicle("--signing-key", "correct horse") as (proc, gcs):
        for _ in range(3):  # unsigned
            gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
        wrong = _packer(WRONG, 0, signing_timestamp(time.time()))
        for _ in range(2):  # signed with the wrong key (the client keeps no key: it reads all)
            cmd = wrong.command_long_encode(1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
            gcs.conn.write(cmd.pack(wrong))
        assert gcs.wait("COMMAND_ACK", 1.5) is None
        st = gcs.wait("STATUSTEXT", 6.0, cond=lambda m: "unsig 3 bad 2" in m.text)
        texts = [m.text for m in gcs.received if m.get_type() == "STATUSTEXT"]
        assert st is not None or any("unsig 3 bad 2" in t for t in texts), texts
    s = _summary(proc)
    assert (s["unsigned"], s["bad"], s["accepted"]) == (3, 2, 0)


# ---------------------------------------------------------------- the pure verifier's rules
def _frame(key, link_id, ts, sysid=255, compid=190) -> bytes:
    return _set_mode(_packer(key, link_id, ts, sysid, compid), GUIDED)


def test_stock_pymavlink_is_locked_out_by_the_forged_packet():
    """Why our verifier exists: if this starts failing, pymavlink fixed check_signature."""
    now = signing_timestamp(time.time())
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = now
    assert rx.check_signature(bytearray(_frame(KEY, 0, now)), 255, 190)
    assert not rx.check_signature(bytearray(_frame(WRONG, 0, now + 10**12)), 255, 190)
    assert not rx.check_signature(bytearray(_frame(KEY, 0, now + 1)), 255, 190)  # locked out


def test_verifier_rules_at_their_boundaries():
    now = signing_timestamp(time.time())
    v = SignatureVerifier(KEY, max_streams=3)
    assert v.check(_frame(WRONG, 0, now + 10**12), 255, 190, now) == BAD_SIGNATURE
    assert v.n_streams == 0  # nothing stored for a bad signature
    assert v.check(_frame(KEY, 0, now), 255, 190, now) == ACCEPTED
    assert v.check(_frame(KEY, 0, now), 255, 190, now) == OLD_TIMESTAMP  # equal is old
    assert v.check(_frame(KEY, 0, now + 1), 255, 190, now) == ACCEPTED
    # new stream: exactly one minute behind the receiver's clock (now + 1, the newest accepted)
    # is accepted, one tick more is not
    assert v.check(_frame(KEY, 1, now + 1 - NEW_STREAM_MAX_AGE), 255, 190, now) == ACCEPTED
    assert v.check(_frame(KEY, 2, now - NEW_STREAM_MAX_AGE), 255, 190, now) == NEW_STREAM_TOO_OLD
    # the receiver's clock is at least the newest accepted timestamp (as the C library)
    assert v.check(_frame(KEY, 3, now + 10**9), 255, 190, now) == ACCEPTED
    assert v.check(_frame(KEY, 4, now), 255, 190, now) == NEW_STREAM_TOO_OLD
    # table bounded: least recently used evicted
    assert v.n_streams == 3
    assert v.check(_frame(KEY, 5, now + 10**9), 255, 190, now) == ACCEPTED
    assert v.n_streams == 3
    r = v.rejects
    assert (r.bad_signature, r.old_timestamp, r.new_stream_too_old, r.unsigned) == (1, 1, 2, 0)
