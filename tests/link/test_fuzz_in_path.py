"""Junk injected IN the vehicle's path: from the vehicle's own address, so the source-address
rule cannot drop it and the parser, the sanity checks and the verifier must.

A UDP relay on loopback stands between a lockstep sim-vehicle (started with the command
`fly` gives its child, `vehicle_child.VehicleProcess`) and `groundstation fly --connect`; a thread
sends junk to the ground station from the relay's socket while the mission flies.

- unsigned: 20,000 frames of the telemetry the ground station reads, each with at least one
  value that cannot be true (NaN, inf, latitude 900 deg, altitude 1e9 m, time far back or
  ahead, speeds of 1e6 m/s), mixed with cut and corrupted ones: every one is dropped under its
  reason and the flight is the clean flight. (Plausible forgeries in the path, a HEARTBEAT with
  another mode, an ACK, are what signing is for: the signed case below.)
- signed (`--signing-key-file` on both): the fuzz module's 20,000 random and mutated datagrams
  in the path: the verifier rejects them all, the flight is the clean signed flight.
"""

from __future__ import annotations

import math
import os
import random
import select
import socket
import subprocess
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest
from flying import PAPER, ROOT, fly_command, only_run, summary
from pymavlink.dialects.v20 import ardupilotmega as mav2

from groundstation.flight import Pacing
from groundstation.frames import LocalFrame
from groundstation.link import sanity
from groundstation.mission import load_mission
from groundstation.vehicle_child import VehicleProcess

from .test_fuzz_mission import N_DATAGRAMS, SEED, datagrams, socket_drops

KEY_HEX = "7e" * 32
DETERMINISTIC = ("tracking_rmse_m", "avg_secrecy_flown_bps_hz", "ekf_rmse_m", "setpoints_sent")


def _same_flight(s: dict, clean: dict, kernel_drops: int) -> None:
    """The fuzzed flight is the clean flight, to the bit, when the kernel refused nothing and its
    pre-flight took the same vehicle time. Under the flood the kernel may refuse datagrams (the
    ground station's receive buffer full), real ones among the junk: a step's telemetry then never
    arrives (its tick goes unscored for want of its truth, and the EKF goes without that fix), or
    an answer is retried a step of the vehicle's clock later and the same mission flies in a
    slightly later wind. That is a flight over a lossy link, not the clean one: it must still fly
    the paper mission to the project's figures (tracking within 1.0 m, 99.5 % of the planned
    secrecy) with the estimate within 0.5 m of the truth. Junk that reached the estimator would
    lose the flight (one NaN or 900 deg fix)."""
    got, want = {k: s[k] for k in DETERMINISTIC}, {k: clean[k] for k in DETERMINISTIC}
    if kernel_drops == 0 and s["mission_start_sim_s"] == clean["mission_start_sim_s"]:
        assert got == want
    else:
        assert s["tracking_rmse_m"] <= 1.0, (kernel_drops, got, want)
        assert s["avg_secrecy_flown_bps_hz"] >= 0.995 * s["avg_secrecy_planned_bps_hz"], got
        assert s["ekf_rmse_m"] <= 0.5, (kernel_drops, got, want)


class Relay:
    """Forwards the vehicle's datagrams to the ground station and back, from one socket."""

    def __init__(self, gs_port: int, drop=None):
        self.drop = drop  # drop(datagram) -> True: the vehicle's datagram is not forwarded
        self.dropped = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.gs = ("127.0.0.1", gs_port)
        self.vehicle = None
        self.forwarded = 0  # datagrams from the vehicle
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop:
            r, _, _ = select.select([self.sock], [], [], 0.05)
            if not r:
                continue
            try:
                data, addr = self.sock.recvfrom(65535)
            except OSError:
                continue
            if addr == self.gs:
                if self.vehicle is not None:
                    self.sock.sendto(data, self.vehicle)
            else:
                self.vehicle = addr
                if self.drop is not None and self.drop(data):
                    self.dropped += 1
                    continue
                self.forwarded += 1
                try:
                    self.sock.sendto(data, self.gs)
                except OSError:
                    pass

    def inject(self, data: bytes):
        try:
            self.sock.sendto(data, self.gs)
            return True
        except OSError:
            return False

    def close(self):
        self.stop = True
        self.thread.join(timeout=5)
        self.sock.close()


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _impossible_telemetry(seed: int, n: int):
    """Frames from system 1 (the vehicle's id) of what the ground station reads, each with a
    value that cannot be true (a time far back or ahead counts: its message is dropped whatever
    else it says); one in five cut short or with a byte flipped."""
    rng = random.Random(seed)
    m = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    lat, lon, big = int(30e7), int(100e7), 2_000_000_000  # degE7; big: 200 deg, 2000 km
    bad_f = [math.nan, math.inf, -math.inf, 1e9, -1e9, 1e6]

    def gpi():
        f = dict(t=1000, lat=lat, lon=lon, alt=0, vx=0)
        k = rng.choice(list(f))
        f[k] = {
            "t": 2**32 - 1,
            "lat": rng.choice([big, -big]),
            "lon": big,
            "alt": rng.choice([big, -big]),
            "vx": -30000,
        }[k]
        if k == "vx":  # 300 m/s: cm/s in int16
            f["vx"] = rng.choice([30000, -30000])
        return m.global_position_int_encode(
            f["t"], f["lat"], f["lon"], f["alt"], 0, f["vx"], 0, 0, 0
        )

    def gps():
        if rng.random() < 0.5:  # stamped 10^6 s or more away from the vehicle's time
            return m.gps_raw_int_encode(
                rng.choice([10**12, 2**63]), 3, lat, lon, 0, 100, 100, 0, 0, 10
            )
        return m.gps_raw_int_encode(1, 3, rng.choice([big, -big]), lon, 0, 100, 100, 0, 0, 10)

    def sim_state():
        f = dict(lat=30.0, lon=100.0, alt=100.0, vn=0.0)
        k = rng.choice(list(f))
        f[k] = rng.choice(bad_f + ([900.0] if k == "lat" else []))
        return m.sim_state_encode(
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
            lat=f["lat"],
            lon=f["lon"],
            alt=f["alt"],
            std_dev_horz=0,
            std_dev_vert=0,
            vn=f["vn"],
            ve=0,
            vd=0,
        )

    def local():
        return m.local_position_ned_encode(1000, rng.choice(bad_f), 0, 0, 0, 0, 0)

    def wind():
        return m.wind_encode(0.0, rng.choice(bad_f), 0.0)

    def backwards():  # from the far past, once the vehicle's clock is past 2 s
        return m.local_position_ned_encode(0, 0, 0, 0, 0, 0, 0)

    kinds = [gpi, gps, sim_state, local, wind, backwards]
    for _ in range(n):
        f = bytearray(rng.choice(kinds)().pack(m))
        m.seq = (m.seq + 1) % 256
        r = rng.random()
        if r < 0.1:
            f = f[: rng.randint(1, len(f) - 1)]
        elif r < 0.2:
            f[rng.randrange(len(f))] ^= 1 + rng.randrange(255)
        yield bytes(f)


START_AFTER = 300  # vehicle datagrams (some 5 s of its telemetry): identified, clock past 2 s


def _fly_through_relay(tmp_path, junk=None, signed=False, drop=None):
    m = load_mission(str(PAPER), [])
    o = m.origin
    frame = LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    gs_port = _free_port()
    relay = Relay(gs_port, drop)
    key_args = []
    if signed:
        key = tmp_path / "key"
        key.write_text(KEY_HEX + "\n")
        key.chmod(0o600)
        key_args = ["--signing-key-file", str(key)]
    vehicle = VehicleProcess(
        m,
        frame,
        port=relay.port,
        pacing=Pacing.LOCKSTEP,
        speedup=1.0,
        log_path=tmp_path / "vehicle.log",
        signing_key_file=key_args[1] if signed else None,
    )
    gcmd = fly_command(
        tmp_path / "logs",
        "--connect",
        f"udpin:127.0.0.1:{gs_port}",
        "--clock",
        "lockstep",
        "--quiet",
        *key_args,
    )
    sent = {"n": 0, "running_at_end": None, "kernel_drops": 0, "relay_dropped": 0}
    gs = subprocess.Popen(gcmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with vehicle:
            if junk is not None:

                def send_all():
                    while relay.forwarded < START_AFTER and gs.poll() is None:
                        time.sleep(0.01)
                    for i, d in enumerate(junk):
                        sent["n"] += relay.inject(d)
                        if i % 50 == 49:  # spread over the flight (made beforehand: the
                            time.sleep(0.002)  # lockstep flight now lasts about 2-2.5 s)
                    sent["running_at_end"] = gs.poll() is None
                    sent["kernel_drops"] = socket_drops(gs_port)  # its socket still open

                threading.Thread(target=send_all, daemon=True).start()
            out, err = gs.communicate(timeout=600)
    finally:
        if gs.poll() is None:
            gs.kill()
        relay.close()
    sent["relay_dropped"] = relay.dropped
    s = summary(only_run(tmp_path / "logs", out + err))
    return gs.returncode, out + err, s, sent


@pytest.fixture(scope="module")
def clean_unsigned(tmp_path_factory):
    return _fly_through_relay(tmp_path_factory.mktemp("clean"))


def test_impossible_telemetry_in_the_path_is_dropped_and_changes_nothing(tmp_path, clean_unsigned):
    rc0, text0, clean, _ = clean_unsigned
    assert rc0 == 0 and clean["status"] == "completed", text0
    assert clean["telemetry_dropped"] == 0
    rc, text, s, sent = _fly_through_relay(tmp_path, list(_impossible_telemetry(SEED, N_DATAGRAMS)))
    assert rc == 0 and s["status"] == "completed" and s["landed"], (text, s["reason"])
    assert sent["n"] == N_DATAGRAMS and sent["running_at_end"], sent
    print({k: (s[k], clean[k]) for k in DETERMINISTIC}, "kernel drops", sent["kernel_drops"])
    _same_flight(s, clean, sent["kernel_drops"])
    drops = {
        k.removeprefix("telemetry_dropped_"): v
        for k, v in s.items()
        if k.startswith("telemetry_dropped_") and v
    }
    print(drops, "bad frames", s["bad_frames"])
    # every sanity rule the junk breaks is counted under its own reason
    for reason in (
        sanity.NON_FINITE,
        sanity.LATITUDE,
        sanity.ALTITUDE,
        sanity.SPEED,
        sanity.WIND,
        sanity.TIME_BACKWARDS,
        sanity.TIME_JUMP,
        sanity.GPS_TIME,
    ):
        assert drops.get(reason, 0) > 100, (reason, drops)
    assert drops.get("foreign_source", 0) == 0  # it came from the vehicle's address
    # all of it accounted for: each datagram that reached the ground station is dropped once (a
    # cut one as truncated; a corrupted one as a bad frame, or, where the flip hit a value, by
    # sanity; measured 98.6 %: a flip in the system id makes the rest another system's, ignored
    # without a count). On a busy machine the kernel refuses some when the ground station's
    # receive buffer is full (16,527 of 20,000 reached it in one CI run): those never reached
    # it, and the kernel counts them.
    accounted = s["telemetry_dropped"] + s["bad_frames"]
    assert accounted <= N_DATAGRAMS, (accounted, sent)
    assert accounted + sent["kernel_drops"] >= 0.98 * N_DATAGRAMS, (accounted, sent)


def test_fuzz_in_the_path_of_a_signed_link_is_rejected_and_changes_nothing(tmp_path_factory):
    rc0, text0, clean, _ = _fly_through_relay(tmp_path_factory.mktemp("clean_signed"), signed=True)
    assert rc0 == 0 and clean["status"] == "completed", text0
    d = tmp_path_factory.mktemp("fuzz_signed")
    rc, text, s, sent = _fly_through_relay(d, list(datagrams(SEED, N_DATAGRAMS)), signed=True)
    assert rc == 0 and s["status"] == "completed" and s["landed"], (text, s["reason"])
    assert sent["n"] == N_DATAGRAMS and sent["running_at_end"], sent
    print({k: (s[k], clean[k]) for k in DETERMINISTIC})
    _same_flight(s, clean, sent["kernel_drops"])
    rejected = {k: v for k, v in s.items() if k.startswith("signing_rejected_")}
    print(rejected, "bad frames", s["bad_frames"], "dropped", s["telemetry_dropped"])
    assert s["signing_rejected_unsigned"] > 5000 and s["signing_rejected_bad_signature"] > 500
    assert clean["signing_rejected_unsigned"] == clean["signing_rejected_bad_signature"] == 0


LOST_STEP_MS = 81_000  # the vehicle's time at the fastest stretch of the paper mission (30 m/s)


def _carries_position_at(t_boot_ms: int):
    """drop(datagram) for Relay: True for the vehicle's datagram with its GLOBAL_POSITION_INT of
    ``t_boot_ms`` (in lockstep the step's whole reply: its telemetry, its truth and its ACK)."""

    def drop(data: bytes) -> bool:
        msgs = mav2.MAVLink(None).parse_buffer(data) or []
        return any(
            m.get_type() == "GLOBAL_POSITION_INT" and m.time_boot_ms == t_boot_ms for m in msgs
        )

    return drop


def test_a_lost_step_of_telemetry_is_not_scored_as_error(tmp_path, clean_unsigned):
    """One step's reply lost on the way: its tick has no truth of its own (SIM_STATE carries no
    time), and the previous step's truth, 3 m behind at 30 m/s, would be scored against the tick's
    reference and estimate (measured so: tracking 0.8605 and EKF 0.261 m against the clean 0.8516
    and 0.230 m). The tick goes unscored instead, and the EKF misses one fix. Expected: that
    tick's tracking error (0.24 m, below the RMS) leaves the mean square of the other 623, up by
    0.07 %; bound 0.2 % on both RMS figures, 1e-4 on the flown secrecy (the truth's track)."""
    rc0, text0, clean, _ = clean_unsigned
    assert rc0 == 0 and clean["status"] == "completed", text0
    rc, text, s, sent = _fly_through_relay(tmp_path, drop=_carries_position_at(LOST_STEP_MS))
    assert rc == 0 and s["status"] == "completed", (text, s["reason"])
    assert sent["relay_dropped"] == 1, sent  # one datagram, which the resent SIM_STEP's re-ACK
    assert s["received_by_type"]["GLOBAL_POSITION_INT"] == (  # does not carry again
        clean["received_by_type"]["GLOBAL_POSITION_INT"] - 1
    )
    print({k: (s[k], clean[k]) for k in DETERMINISTIC})
    assert s["tracking_rmse_m"] == pytest.approx(clean["tracking_rmse_m"], rel=2e-3)
    assert s["ekf_rmse_m"] == pytest.approx(clean["ekf_rmse_m"], rel=2e-3)
    flown, clean_flown = s["avg_secrecy_flown_bps_hz"], clean["avg_secrecy_flown_bps_hz"]
    assert flown == pytest.approx(clean_flown, rel=1e-4)
