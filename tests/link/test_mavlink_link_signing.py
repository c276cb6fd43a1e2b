"""MavlinkLink with a signing key, over real UDP on loopback, against a pymavlink 'vehicle'.

What the link sends is checked with an independent computation of the signature (hashlib, the
MAVLink 2 spec's definition), not with the verifier under test.
"""

from __future__ import annotations

import hashlib
import os
import re
import socket
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from groundstation.link import codec
from groundstation.link.mavlink_link import (
    GCS_LINK_ID,
    MISMATCH_AFTER_WALL_S,
    MavlinkLink,
    SigningMismatch,
)
from mavlink_signing import signing_timestamp

KEY = hashlib.sha256(b"ground station test key").digest()
WRONG = hashlib.sha256(b"another key").digest()


class SignedVehicle:
    def __init__(self, port: int, key: bytes | None, link_id: int = 3):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(2.0)
        self.dest = ("127.0.0.1", port)
        self.mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = signing_timestamp(time.time())

    def send(self, msg) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(buf, self.dest)
        return buf

    def heartbeat(self) -> bytes:
        return self.send(self.mav.heartbeat_encode(2, 3, 1, 4, 4))

    def gpi(self, t_ms: int) -> bytes:
        return self.send(self.mav.global_position_int_encode(t_ms, 0, 0, 0, 0, 0, 0, 0, 0))


def _poll(link, n, timeout_s=1.0):
    out, deadline = [], time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out += link.poll(0.05)
    time.sleep(0.05)
    return out + link.poll(0.0)


@pytest.fixture
def signed_pair():
    link = MavlinkLink("udpin:127.0.0.1:0", signing_key=KEY)
    v = SignedVehicle(link.local_port, KEY)
    yield link, v
    v.sock.close()
    link.close()


def _rejected(link) -> dict:
    link._check_signing(time.monotonic())  # the counters are synced where the link checks
    return {k: v for k, v in link.stats.signing_rejected.items() if v}


def test_signed_telemetry_accepted_and_unsigned_wrong_key_replay_rejected(signed_pair):
    link, v = signed_pair
    v.heartbeat()
    first = v.gpi(1000)
    assert [type(r).__name__ for r in _poll(link, 2)] == ["Heartbeat", "GlobalPosition"]
    unsigned = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    v.sock.sendto(
        bytes(unsigned.global_position_int_encode(1100, 0, 0, 0, 0, 0, 0, 0, 0).pack(unsigned)),
        v.dest,
    )
    wrong = SignedVehicle(link.local_port, WRONG, link_id=3)
    wrong.sock.close()
    v.sock.sendto(
        bytes(wrong.mav.global_position_int_encode(1100, 0, 0, 0, 0, 0, 0, 0, 0).pack(wrong.mav)),
        v.dest,
    )
    v.sock.sendto(first, v.dest)  # the same bytes again
    assert _poll(link, 1, timeout_s=0.3) == []
    assert _rejected(link) == {"unsigned": 1, "bad_signature": 1, "old_timestamp": 1}
    assert link.verifier.accepted == 2


def test_a_forged_timestamp_does_not_lock_the_vehicle_out(signed_pair):
    """The issue's attack, at the ground station: a frame copying the vehicle's stream (link
    id, system, component) with a huge timestamp and no valid signature changes nothing."""
    link, v = signed_pair
    v.heartbeat()
    assert len(_poll(link, 1)) == 1
    forged = bytearray(v.mav.global_position_int_encode(1050, 0, 0, 0, 0, 0, 0, 0, 0).pack(v.mav))
    forged[-12:-6] = (2**48 - 1).to_bytes(6, "little")  # timestamp: as far ahead as it goes
    v.sock.sendto(bytes(forged), v.dest)
    v.gpi(1100)
    recs = _poll(link, 1)
    assert len(recs) == 1 and recs[0].t_s == pytest.approx(1.1)
    assert _rejected(link) == {"bad_signature": 1}


def test_what_the_link_sends_is_signed_with_the_key_and_increasing_timestamps(signed_pair):
    link, v = signed_pair
    v.heartbeat()
    _poll(link, 1)
    t_wall = signing_timestamp(time.time())
    link.send_heartbeat()
    link.sim_step(0.1)
    link.send_velocity(1.0, [1.0, 0.0, 0.0])
    frames = [v.sock.recvfrom(1024)[0] for _ in range(3)]
    stamps = []
    for f in frames:
        assert f[0] == 0xFD and f[2] & 0x01  # MAVLink 2, signed
        assert f[-13] == GCS_LINK_ID
        # independent check: sha256(key + frame up to the timestamp)[:6] (MAVLink 2 spec)
        assert hashlib.sha256(KEY + f[:-6]).digest()[:6] == f[-6:]
        stamps.append(int.from_bytes(f[-12:-6], "little"))
    assert stamps == sorted(set(stamps))  # strictly increasing
    assert t_wall - 100_000 <= stamps[0] <= signing_timestamp(time.time()) + 100_000  # wall, 1 s


def test_mismatch_unsigned_vehicle_reported_after_the_grace_time():
    link = MavlinkLink("udpin:127.0.0.1:0", signing_key=KEY)
    v = SignedVehicle(link.local_port, None)
    try:
        t0 = time.monotonic()
        with pytest.raises(SigningMismatch, match="telemetry is unsigned") as e:
            while time.monotonic() - t0 < 10:
                v.heartbeat()
                v.gpi(1000)
                link.poll(0.1)
        waited = time.monotonic() - t0
        assert MISMATCH_AFTER_WALL_S <= waited < MISMATCH_AFTER_WALL_S + 0.5
        assert e.value.status.value == "vehicle_lost"
    finally:
        v.sock.close()
        link.close()


def test_mismatch_signed_vehicle_without_a_key():
    link = MavlinkLink("udpin:127.0.0.1:0")
    v = SignedVehicle(link.local_port, KEY)
    try:
        with pytest.raises(SigningMismatch, match=r"signs its messages \(3 signed packets seen\)"):
            for _ in range(20):
                v.heartbeat()
                link.poll(0.1)
    finally:
        v.sock.close()
        link.close()


def test_unsigned_link_still_decodes_as_before():
    link = MavlinkLink("udpin:127.0.0.1:0")
    v = SignedVehicle(link.local_port, None)
    try:
        v.heartbeat()
        v.gpi(1000)
        recs = _poll(link, 2)
        assert isinstance(recs[1], codec.GlobalPosition) and not link.stats.signed
    finally:
        v.sock.close()
        link.close()


def test_signing_follows_a_peer_whose_clock_runs_ahead(signed_pair):
    """The spec's rule: sign with max(own, newest accepted incoming) timestamps."""
    link, v = signed_pair
    v.mav.signing.timestamp = signing_timestamp(time.time() + 600.0)  # ten minutes ahead
    v.heartbeat()
    assert len(_poll(link, 1)) == 1
    link.send_heartbeat()
    f = v.sock.recvfrom(1024)[0]
    assert int.from_bytes(f[-12:-6], "little") >= signing_timestamp(time.time() + 599.0)


def test_timestamp_file_is_read_written_and_refused_when_garbage(tmp_path):
    from mavlink_signing import load_timestamp

    path = tmp_path / "ts"
    ahead = signing_timestamp(time.time() + 3600.0)
    path.write_text(f"{ahead}\n")
    link = MavlinkLink("udpin:127.0.0.1:0", signing_key=KEY, timestamp_file=path)
    v = SignedVehicle(link.local_port, KEY)
    try:
        v.heartbeat()
        _poll(link, 1)
        link.send_heartbeat()
        link.send_heartbeat()
        sent = [int.from_bytes(v.sock.recvfrom(1024)[0][-12:-6], "little") for _ in range(2)]
        assert ahead <= sent[0] < sent[1]
    finally:
        v.sock.close()
        link.close()
    assert load_timestamp(path) > sent[1]  # the next one to use: never one already signed
    assert path.stat().st_mode & 0o777 == 0o600
    path.write_text("not a number\n")
    with pytest.raises(ValueError, match=r"--signing-timestamp-file .*ts: 'not a number' is not"):
        MavlinkLink("udpin:127.0.0.1:0", signing_key=KEY, timestamp_file=path)


def test_stored_timestamp_keeps_a_restarted_ground_station_in_control(tmp_path):
    """A real signed sim-vehicle remembers our stream's last timestamp. A ground station that
    restarts with its clock behind that (here: the last run signed 10 min ahead) is rejected as
    old without the file and accepted with it."""
    import subprocess
    import sys

    from flying import ROOT

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    key_file = tmp_path / "key"
    key_file.write_text(KEY.hex() + "\n")
    key_file.chmod(0o600)
    ts_file = tmp_path / "ts"
    ts_file.write_text(f"{signing_timestamp(time.time() + 600.0)}\n")
    log = open(tmp_path / "vehicle.log", "w")  # noqa: SIM115
    vehicle = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_vehicle",
            "--out",
            f"127.0.0.1:{port}",
            "--signing-key-file",
            str(key_file),
        ],
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )

    def guided_acked(timestamp_file) -> bool:
        link = MavlinkLink(
            f"udpin:127.0.0.1:{port}", signing_key=KEY, timestamp_file=timestamp_file
        )
        try:
            deadline = time.monotonic() + 10
            while link.last_heartbeat_wall_s is None and time.monotonic() < deadline:
                link.poll(0.1)
            assert link.last_heartbeat_wall_s is not None, "no heartbeat"
            link.set_mode("GUIDED")
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                for rec in link.poll(0.1):
                    if isinstance(rec, codec.CommandAck) and rec.command == codec.Cmd.DO_SET_MODE:
                        return rec.result == codec.AckResult.ACCEPTED
            return False
        finally:
            link.close()

    try:
        assert guided_acked(ts_file)  # signs 10 min ahead; the vehicle now remembers that
        assert not guided_acked(None)  # restarted from the wall clock: "old", ignored
        assert guided_acked(ts_file)  # restarted from the stored timestamp: in control
    finally:
        vehicle.terminate()
        vehicle.wait(timeout=10)
        log.close()
    # the vehicle's own count: the middle run's one frame (its DO_SET_MODE) rejected as old,
    # the two others accepted, nothing else
    lines = (tmp_path / "vehicle.log").read_text().splitlines()
    final = [line for line in lines if "signing:" in line][-1]  # its last signing line
    assert re.search(r"2 accepted; rejected unsigned 0, bad signature 0, old timestamp 1,", final)


def test_a_new_stream_more_than_a_minute_old_is_rejected(signed_pair):
    """A recorded frame replayed later on a stream the ground station has not seen (another
    link id): its timestamp is two minutes behind our clock: new_stream_too_old."""
    link, v = signed_pair
    v.heartbeat()
    assert len(_poll(link, 1)) == 1
    old = SignedVehicle(link.local_port, KEY, link_id=9)
    old.sock.close()
    old.mav.signing.timestamp = signing_timestamp(time.time() - 120.0)
    v.sock.sendto(
        bytes(old.mav.global_position_int_encode(1100, 0, 0, 0, 0, 0, 0, 0, 0).pack(old.mav)),
        v.dest,
    )
    assert _poll(link, 1, timeout_s=0.3) == []
    assert _rejected(link) == {"new_stream_too_old": 1}
