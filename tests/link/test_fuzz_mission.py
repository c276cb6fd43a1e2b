"""20,000 random and mutated datagrams at the ground station's UDP port during a lockstep flight.

A real `groundstation fly missions/paper.toml` (lockstep, its sim-vehicle child on loopback) and,
while it flies, a second socket in a thread that sends seeded junk to the port the child sends
telemetry to: random bytes, bytes behind a MAVLink 2 magic, well-formed frames of the messages
the ground station reads with extreme field values (NaN, inf, 1e9, int limits) claiming the
vehicle's system id or others (COMMAND_ACKs included, which could fake a SIM_STEP ACK), the same
with bytes flipped, cut short, glued into multi-frame and oversized datagrams. The mission must
complete, fly as the clean flight does, and the summary must count what was dropped.
"""

from __future__ import annotations

import math
import os
import random
import re
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest
from flying import ROOT, fly_command, only_run, summary
from pymavlink.dialects.v20 import ardupilotmega as mav2

from groundstation.link.mavlink_link import MAX_DATAGRAM_BYTES
from sim_vehicle.mavlink_server import BATCH_MAX_BYTES

N_DATAGRAMS = 20_000
SEED = 13
EXTREMES_FLOAT = [math.nan, math.inf, -math.inf, 1e9, -1e9, 900.0, 0.0, 1e38, -0.0, 3.0e-39]
TEMPLATES = [
    lambda m: m.heartbeat_encode(2, 3, 1, 4, 4),
    lambda m: m.global_position_int_encode(1000, 300000000, 1000000000, 100000, 50000, 0, 0, 0, 0),
    lambda m: m.gps_raw_int_encode(1000000, 3, 300000000, 1000000000, 100000, 100, 100, 0, 0, 10),
    lambda m: m.sim_state_encode(
        1,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        lat=30.0,
        lon=100.0,
        alt=100.0,
        std_dev_horz=0,
        std_dev_vert=0,
        vn=0,
        ve=0,
        vd=0,
    ),
    lambda m: m.local_position_ned_encode(1000, 1.0, 2.0, -3.0, 0, 0, 0),
    lambda m: m.command_ack_encode(31010, 0, 0, 0, 255, 190),
    lambda m: m.command_ack_encode(176, 0, 0, 0, 255, 190),
    lambda m: m.sys_status_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
    lambda m: m.ekf_status_report_encode(831, 0, 0, 0, 0, 0),
    lambda m: m.extended_sys_state_encode(0, 1),
    lambda m: m.home_position_encode(300000000, 1000000000, 100000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0),
    lambda m: m.param_value_encode(b"WPNAV_ACCEL", 500.0, 9, 100, 1),
    lambda m: m.statustext_encode(6, b"PreArm: fuzz"),
    lambda m: m.wind_encode(0.0, 5.0, 0.0),
    lambda m: m.attitude_encode(1000, 0, 0, 0, 0, 0, 0),
]
INT_LIMITS = {
    "int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1), "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1),
}  # fmt: skip


def _mutated_fields(rng: random.Random, msg) -> None:
    for name, ftype in zip(msg.fieldnames, msg.fieldtypes, strict=True):
        if rng.random() < 0.5 or ftype == "char":
            continue
        value = getattr(msg, name)
        if ftype in ("float", "double"):
            new = rng.choice(EXTREMES_FLOAT + [rng.uniform(-1e6, 1e6)])
        else:
            lo, hi = INT_LIMITS[ftype]
            new = rng.choice([lo, hi, 0, rng.randint(lo, hi)])
        setattr(msg, name, [new] * len(value) if isinstance(value, list) else new)


def _frame(rng: random.Random) -> bytes:
    sysid = 1 if rng.random() < 0.7 else rng.randint(0, 255)
    m = mav2.MAVLink(None, srcSystem=sysid, srcComponent=rng.choice([1, 1, 0, 190, 255]))
    m.seq = rng.randint(0, 255)
    if rng.random() < 0.1:  # a signed-looking frame with a made-up key
        m.signing.secret_key = rng.randbytes(32)
        m.signing.sign_outgoing = True
        m.signing.link_id = rng.randint(0, 255)
        m.signing.timestamp = rng.randint(0, 2**48 - 1)
    while True:
        msg = rng.choice(TEMPLATES)(m)
        if rng.random() < 0.8:
            _mutated_fields(rng, msg)
        try:
            return bytes(msg.pack(m))
        except (struct.error, OverflowError, ValueError, TypeError):
            continue


def datagrams(seed: int, n: int):
    """n seeded datagrams of the kinds in this module's docstring."""
    rng = random.Random(seed)
    for _ in range(n):
        kind = rng.random()
        if kind < 0.15:
            yield rng.randbytes(rng.randint(0, 600))
        elif kind < 0.25:
            yield b"\xfd" + rng.randbytes(rng.randint(0, 300))
        elif kind < 0.60:
            yield _frame(rng)
        elif kind < 0.72:
            f = bytearray(_frame(rng))
            for _ in range(rng.randint(1, 3)):
                f[rng.randrange(len(f))] = rng.randrange(256)
            yield bytes(f)
        elif kind < 0.84:
            f = _frame(rng)
            yield f[: rng.randint(1, len(f) - 1)]
        elif kind < 0.97:
            yield b"".join(_frame(rng) for _ in range(rng.randint(2, 20)))
        else:  # beyond MAX_DATAGRAM_BYTES, up to the largest UDP datagram
            f = _frame(rng)
            yield (f * (65_000 // len(f)))[: rng.randint(MAX_DATAGRAM_BYTES + 1, 65_000)]


def _child_out_port(parent_pid: int, timeout_s: float = 30.0) -> int:
    """The port our fly's child sim-vehicle sends telemetry to (its --out), from /proc."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                status = Path(f"/proc/{pid}/status").read_text()
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
            except OSError:
                continue
            ppid = int(re.search(r"^PPid:\s+(\d+)", status, re.M).group(1))
            if ppid == parent_pid and "sim_vehicle" in cmd and "--out" in cmd:
                return int(cmd[cmd.index("--out") + 1].rpartition(":")[2])
        time.sleep(0.02)
    raise AssertionError("the child sim-vehicle did not appear")


def socket_drops(port: int) -> int:
    """The kernel's drop count of the loopback UDP socket bound to ``port`` (/proc/net/udp's
    last column: datagrams refused because its receive buffer was full)."""
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        cols = line.split()
        if int(cols[1].rpartition(":")[2], 16) == port:
            return int(cols[-1])
    return 0


# The vehicle coalesces a lockstep step's frames into datagrams of BATCH_MAX_BYTES (plus the
# frame that crosses it); its smallest frame, a HEARTBEAT, is 21 bytes: at most this many frames
# are lost with one refused datagram
MAX_FRAMES_PER_DATAGRAM = BATCH_MAX_BYTES // 21 + 1


@pytest.fixture(scope="module")
def fuzzed_flight(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("fuzz") / "logs"
    junk = list(datagrams(SEED, N_DATAGRAMS))  # made before the flight: it lasts ~2.5 s
    proc = subprocess.Popen(
        fly_command(log_dir, "--quiet"),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sent = {"n": 0, "flight_running_at_end": None}
    try:
        port = _child_out_port(proc.pid)
        # fly starts its child before planning: wait for the flight itself (the recording is
        # opened once the plan is there), so the junk arrives while the ground station reads.
        # The vehicle's heartbeats, queued in the socket since it booted, come first and
        # identify it (and its address): on an unsigned link whoever speaks first as an
        # autopilot is taken for the vehicle
        deadline = time.monotonic() + 120
        while not list(log_dir.glob("*/recording.rrd")) and time.monotonic() < deadline:
            time.sleep(0.01)
        fuzz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

        def send_all():
            for i, d in enumerate(junk):
                try:
                    fuzz.sendto(d, ("127.0.0.1", port))
                except OSError:
                    pass  # ECONNREFUSED after an ICMP, or a full buffer: counted as not sent
                else:
                    sent["n"] += 1
                if i % 50 == 49:
                    time.sleep(0.002)  # spread over the flight (and do not overrun the buffer)
            sent["flight_running_at_end"] = proc.poll() is None
            sent["kernel_drops"] = socket_drops(port)  # the flight still holds its socket

        t = threading.Thread(target=send_all, daemon=True)
        t.start()
        out, err = proc.communicate(timeout=600)
        t.join(timeout=60)
        fuzz.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    run_dir = only_run(log_dir, out + err)
    return proc.returncode, out + err, summary(run_dir), sent


def test_fuzzed_mission_completes(fuzzed_flight):
    rc, text, s, sent = fuzzed_flight
    assert rc == 0, text
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    assert sent["n"] == N_DATAGRAMS, sent
    assert sent["flight_running_at_end"], "the flight ended before all the junk was sent"


def test_fuzzed_mission_flies_as_the_clean_one(fuzzed_flight, paper_flight):
    """Nothing of the junk reached the flight: measured identical to the clean flight's figures
    in lockstep (tracking 0.851 m, flown 2.7574 bps/Hz); bound: 1 % of each (wall-time effects
    such as a delayed ACK could in principle differ)."""
    _, _, s, _ = fuzzed_flight
    _, _, clean = paper_flight
    print(
        {
            k: (s[k], clean[k])
            for k in (
                "tracking_rmse_m",
                "avg_secrecy_flown_bps_hz",
                "ekf_rmse_m",
                "setpoints_sent",
                "telemetry_received",
                "wall_s",
            )
        }
    )
    assert s["tracking_rmse_m"] == pytest.approx(clean["tracking_rmse_m"], rel=0.01)
    assert s["avg_secrecy_flown_bps_hz"] == pytest.approx(
        clean["avg_secrecy_flown_bps_hz"], rel=0.01
    )
    assert s["ekf_rmse_m"] == pytest.approx(clean["ekf_rmse_m"], rel=0.01)


def test_the_summary_counts_what_was_dropped(fuzzed_flight, paper_flight):
    _, _, s, sent = fuzzed_flight
    _, _, clean = paper_flight
    assert clean["telemetry_dropped"] == 0 and clean["bad_frames"] == 0  # nothing to drop
    # every kind of junk shows up under its reason (the figures are printed on failure)
    drops = {k: v for k, v in s.items() if k.startswith("telemetry_dropped_") and v}
    print(drops, "bad_frames", s["bad_frames"])
    assert s["telemetry_dropped_foreign_source"] > 1000, drops
    assert s["telemetry_dropped_oversized_datagram"] > 100, drops
    assert s["telemetry_dropped_truncated_datagram"] > 1000, drops
    assert s["bad_frames"] > 1000, s["bad_frames"]
    # the fuzzer's frames never count as the vehicle's telemetry, nor their sequence numbers
    # as lost vehicle messages
    # (per message type the clean flight received: under the flood an ACK of the streams step
    # may come too late, and the group request that replaces it also turns on the group's
    # LOCAL_POSITION_NED, real telemetry of the vehicle)
    # (a SET_MESSAGE_INTERVAL whose answer the flood lost, the kernel's buffer full, is tried
    # again an ACK wait, 0.5 s of the vehicle's clock, later: a stream may start up to four
    # tries, 2 s, later than in the clean flight)
    rates, clean_rates = s["link_rate_hz_by_type"], clean["link_rate_hz_by_type"]
    late_start_s = 4 * 0.5
    for name, hz in clean_rates.items():
        # answers to what the ground station sends (a command, a TIMESYNC) / per wall second
        if name not in ("COMMAND_ACK", "TIMESYNC", "HEARTBEAT"):
            late = hz * late_start_s / s["sim_s"]
            assert rates.get(name) == pytest.approx(hz, rel=0.01, abs=late), (
                name,
                rates,
                clean_rates,
            )
    assert set(rates) - set(clean_rates) <= {"LOCAL_POSITION_NED"}, (rates, clean_rates)
    # as lost vehicle messages: on a machine so busy that the junk filled the ground station's
    # 4 MiB receive buffer, the kernel may also have refused some of the vehicle's datagrams
    # (really lost, each at most a step's frames); a fuzzer frame counted in the sequence would
    # add ~128 per frame (random sequence numbers), thousands in all
    extra = s["link_lost"] - clean["link_lost"]
    assert 0 <= extra <= MAX_FRAMES_PER_DATAGRAM * sent["kernel_drops"], (
        s["link_lost"],
        clean["link_lost"],
        sent["kernel_drops"],
    )
