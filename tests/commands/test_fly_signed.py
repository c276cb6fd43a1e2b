"""A signed flight end to end, and the three ways signing cannot work, with real processes.

`groundstation fly --signing-key-file KEY` signs everything it sends and verifies everything it
receives with the verifier the vehicle uses (mavlink_signing); its child sim-vehicle gets the same
file. A signed ground station meeting an unsigned vehicle, an unsigned one meeting a signed
vehicle, and two different keys each end with one clear line within a few seconds (the connect
step alone would wait 20 s, the ACK waits longer).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from flying import ROOT, fly, fly_command, only_run, summary

from mavlink_signing import REJECT_REASONS, load_timestamp, signing_timestamp

KEY_HEX = "5a" * 16 + "c3" * 16
OTHER_HEX = "11" * 32


def _key_file(tmp_path: Path, text: str, name: str = "key") -> Path:
    path = tmp_path / name
    path.write_text(text + "\n")
    path.chmod(0o600)
    return path


def _vehicle_signing_line(run_dir: Path) -> tuple[int, int]:
    """(accepted, rejected unsigned) from the child's last signing line in vehicle.log."""
    lines = re.findall(
        r"signing: \d+/\d+ streams, (\d+) accepted; rejected unsigned (\d+)",
        (run_dir / "vehicle.log").read_text(),
    )
    assert lines, (run_dir / "vehicle.log").read_text()[-2000:]
    accepted, unsigned = lines[-1]
    return int(accepted), int(unsigned)


@pytest.fixture(scope="module")
def signed_flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("signed")
    key = _key_file(d, KEY_HEX)
    started = signing_timestamp(time.time())
    r, run_dir, s = fly(
        d / "logs",
        "--signing-key-file",
        str(key),
        "--quiet",
        "--signing-timestamp-file",
        str(d / "ts"),
    )
    return r, run_dir, s, (d / "ts", started)


def test_the_signing_timestamp_is_kept_for_the_next_run(signed_flight):
    *_, (ts_file, started) = signed_flight
    assert ts_file.stat().st_mode & 0o777 == 0o600
    # past every frame signed in the flight (at least one per frame sent, from the start)
    _, _, s, _ = signed_flight
    assert load_timestamp(ts_file) >= started + s["link_sent"]


def test_signing_timestamp_file_without_a_key_is_refused(tmp_path):
    r = subprocess.run(
        fly_command(tmp_path / "logs", "--signing-timestamp-file", str(tmp_path / "ts")),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "only applies with --signing-key-file" in r.stderr, r.stderr


def test_signed_mission_completes_and_every_command_is_signed(signed_flight):
    r, run_dir, s, _ = signed_flight
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    assert s["signed"] is True
    # the ground station verified the vehicle's telemetry: everything accepted, nothing rejected
    assert s["signing_accepted"] >= s["telemetry_received"] > 1000
    assert {r_: s[f"signing_rejected_{r_}"] for r_ in REJECT_REASONS} == dict.fromkeys(
        REJECT_REASONS, 0
    )
    # the vehicle's own log: our signed commands accepted, not one unsigned frame from us. The
    # last frame or two (heartbeats sent while the child shuts down) may miss its final line.
    accepted, unsigned = _vehicle_signing_line(run_dir)
    assert unsigned == 0
    assert s["link_sent"] - 3 <= accepted <= s["link_sent"], (accepted, s["link_sent"])


def test_the_recording_reproduces_the_signing_counts(signed_flight):
    """summary.json's signing and drop counts are in the recording (its outcome): replay
    gives the same."""
    _, run_dir, s, _ = signed_flight
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "replay", str(run_dir / "recording.rrd"), "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    replayed = json.loads(r.stdout)
    keys = [k for k in s if k.startswith(("signing_", "telemetry_dropped")) or k == "signed"]
    assert len(keys) >= 5 + 15
    assert {k: replayed.get(k) for k in keys} == {k: s[k] for k in keys}


def test_signing_does_not_change_the_flight(signed_flight, paper_flight):
    """Lockstep is deterministic: the signed flight is the unsigned one, figure for figure."""
    _, _, signed, _ = signed_flight
    _, _, plain = paper_flight
    assert plain["signed"] is False
    for k in ("tracking_rmse_m", "avg_secrecy_flown_bps_hz", "ekf_rmse_m", "setpoints_sent"):
        assert signed[k] == plain[k], k


def test_signing_key_flag_warns_and_the_child_never_sees_the_key(tmp_path):
    """--signing-key HEX works and warns; the child gets a private key file, and neither the
    key nor its hex is on any command line while the flight runs (read from /proc)."""
    proc = subprocess.Popen(
        fly_command(tmp_path / "logs", "--signing-key", KEY_HEX, "--quiet"),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    child_cmdlines = []
    while proc.poll() is None:
        for pid in os.listdir("/proc"):
            if not pid.isdigit() or int(pid) == proc.pid:
                continue
            try:
                status = Path(f"/proc/{pid}/status").read_text()
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            ppid = int(re.search(r"^PPid:\s+(\d+)", status, re.M).group(1))
            if ppid == proc.pid and b"sim_vehicle" in cmd:  # our fly's own child only
                child_cmdlines.append([c.decode() for c in cmd])
        time.sleep(0.05)
    out, err = proc.communicate()
    assert proc.returncode == 0, out + err
    assert "--signing-key puts the key on the command line" in err
    assert child_cmdlines, "never saw the child sim-vehicle"
    for cmd in child_cmdlines:
        assert "--signing-key-file" in cmd
        assert "--signing-key" not in cmd
        assert not any(KEY_HEX in c for c in cmd)
    s = summary(only_run(tmp_path / "logs"))
    assert s["signed"] and s["signing_accepted"] > 1000
    # the temporary key file is gone after the flight
    key_file = Path(child_cmdlines[0][child_cmdlines[0].index("--signing-key-file") + 1])
    assert not key_file.exists()


def test_a_key_file_others_can_read_is_refused_with_one_line(tmp_path):
    key = _key_file(tmp_path, KEY_HEX)
    key.chmod(0o644)
    r = subprocess.run(
        fly_command(tmp_path / "logs", "--signing-key-file", str(key)),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "permissions 0644 are too open" in lines[0], r.stderr
    assert KEY_HEX not in r.stderr + r.stdout
    assert not (tmp_path / "logs").exists()  # refused before anything was flown


# ------------------------------------------------------------------------ mismatches
def _free_udp_port() -> int:
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _mismatch(tmp_path: Path, gs_key: str | None, vehicle_key: str | None):
    """A real-time sim-vehicle (signed with vehicle_key or not) and `fly --connect` (signed
    with gs_key or not); returns (fly's result, summary, fly's wall time)."""
    port = _free_udp_port()
    vcmd = [sys.executable, "-m", "sim_vehicle", "--out", f"127.0.0.1:{port}"]
    if vehicle_key is not None:
        vcmd += ["--signing-key-file", str(_key_file(tmp_path, vehicle_key, "vehicle.key"))]
    gcmd = fly_command(tmp_path / "logs", "--connect", f"udpin:127.0.0.1:{port}")
    if gs_key is not None:
        gcmd += ["--signing-key-file", str(_key_file(tmp_path, gs_key, "gs.key"))]
    vehicle = subprocess.Popen(vcmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        r = subprocess.run(gcmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
        wall = time.monotonic() - t0
    finally:
        vehicle.terminate()
        vehicle.wait(timeout=10)
    s = json.loads((only_run(tmp_path / "logs") / "summary.json").read_text())
    return r, s, wall


def _assert_fails_fast(r, s, text: str):
    assert r.returncode == 1, r.stdout + r.stderr
    assert s["status"] == "vehicle_lost"
    assert text in s["reason"], s["reason"]
    assert sum(text in line for line in r.stdout.splitlines()) == 1, r.stdout
    # the connect step alone would wait 20 s: this is the mismatch rule (2 s), not a timeout
    assert s["wall_s"] < 6.0, s["wall_s"]


def test_signed_ground_station_meets_unsigned_vehicle(tmp_path):
    r, s, _ = _mismatch(tmp_path, KEY_HEX, None)
    _assert_fails_fast(r, s, "the vehicle's telemetry is unsigned")
    assert "--signing-key-file was given" in s["reason"]
    assert s["signing_rejected_unsigned"] >= 3 and s["signing_accepted"] == 0


def test_unsigned_ground_station_meets_signed_vehicle(tmp_path):
    r, s, _ = _mismatch(tmp_path, None, KEY_HEX)
    _assert_fails_fast(r, s, "the vehicle signs its messages")
    assert "give --signing-key-file" in s["reason"]


def test_wrong_key(tmp_path):
    r, s, _ = _mismatch(tmp_path, OTHER_HEX, KEY_HEX)
    _assert_fails_fast(r, s, "every packet failed the signature check")
    assert "wrong key?" in s["reason"]
    assert s["signing_rejected_bad_signature"] >= 3 and s["signing_accepted"] == 0
