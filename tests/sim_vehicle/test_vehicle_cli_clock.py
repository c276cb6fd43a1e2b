"""The process as a user runs it: flags, errors, signals, clocks, several ground stations."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

import pytest
from sim_vehicle_harness import SIM_STEP, Gcs, free_udp_port, mavlink, running_vehicle

from sim_vehicle.cli import build_parser


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sim_vehicle", *args], capture_output=True, text=True, timeout=30
    )


def test_help_documents_every_flag_and_parameter():
    r = _run("--help")
    assert r.returncode == 0
    actions = [a for a in build_parser()._actions if a.option_strings]
    assert len(actions) >= 12
    for action in actions:  # every flag the parser has, documented with a help text
        assert action.help and action.help.strip(), action.option_strings
        for flag in action.option_strings:
            assert flag in r.stdout, flag
    for name in ("SIM_WIND_SPD", "SIM_GPS1_NOISE", "GUID_TIMEOUT", "PSC_VELXY_P", "FS_GCS_ENABLE"):
        assert name in r.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (("--clock", "fast"), "--clock"),
        (("--speedup", "abc", "--clock", "speedup"), "--speedup"),
        (("--out", "nohostport"), "--out"),
        (("--out", "127.0.0.1:70000"), "--out"),
        (("--home", "1,2,3"), "--home"),
        (("--home", "95,0,0,0"), "--home"),
        (("--param", "NOPE=1"), "NOPE"),
        (("--param", "SIM_WIND_SPD=-3"), "SIM_WIND_SPD"),
        (("--seed", "-1"), "--seed"),
        (("--sysid", "0"), "--sysid"),
        (("--lockstep-timeout", "nan"), "--lockstep-timeout"),
        (("--bind", "203.0.113.1:5000"), "--bind"),  # not a local address
    ],
)
def test_bad_flags_one_line_exit_2(args, needle):
    r = _run(*args)
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_exit_cleanly(sig):
    with running_vehicle(clock="realtime") as (proc, _):
        proc.send_signal(sig)
        assert proc.wait(5) == 0


def test_lockstep_idle_heartbeats_and_fallback_to_realtime():
    with running_vehicle("--lockstep-timeout", "0.5") as (_, gcs):
        t0 = time.monotonic()
        hbs = 0
        while time.monotonic() - t0 < 3.2:  # one per wall second: >= 2 even if one is late
            m = gcs.wait("HEARTBEAT", 0.3)
            hbs += m is not None
        assert 2 <= hbs <= 5  # one per wall second before the first SIM_STEP, not a stream
        assert gcs.wait("SIM_STATE", 0.3) is None  # sim time is frozen
        gcs.step(0.5)
        text = gcs.wait("STATUSTEXT", 3.0, cond=lambda m: "realtime" in m.text)
        assert text is not None
        start = len(gcs.received)
        t_wall = time.monotonic()
        while time.monotonic() - t_wall < 1.5:
            gcs.recv(0.05)
        t_wall = time.monotonic() - t_wall
        t_ms = [m.time_boot_ms for m in gcs.received[start:] if m.get_type() == "ATTITUDE"]
        # Running by itself in real time: sim time advances (a loaded 2-core machine may slow
        # it, never speed it up), and never faster than the wall clock (+ one 0.1 s stream
        # period of receipt jitter).
        span_s = (max(t_ms) - min(t_ms)) / 1000.0
        assert 0.3 <= span_s <= t_wall + 0.1, (span_s, t_wall)
        start = len(gcs.received)
        gcs.step(0.1)  # a new SIM_STEP resumes lockstep
        texts = [m.text for m in gcs.received[start:] if m.get_type() == "STATUSTEXT"]
        assert any("resumed" in t for t in texts), texts


def test_speedup_clock_runs_k_times_wall():
    with running_vehicle("--speedup", "8", clock="speedup") as (_, gcs):
        gcs.wait("ATTITUDE", 1.0)
        while gcs.recv(0.0) is not None:  # drain what queued up during start-up
            pass
        start = len(gcs.received)
        t_wall = time.monotonic()
        while time.monotonic() - t_wall < 2.5:
            gcs.recv(0.05)
        t_wall = time.monotonic() - t_wall
        t_ms = [m.time_boot_ms for m in gcs.received[start:] if m.get_type() == "ATTITUDE"]
        ratio = (max(t_ms) - min(t_ms)) / 1000.0 / t_wall
        # Never ahead of 8x wall (the pacer's promise; + 0.1 s sim of receipt jitter over the
        # window); a machine that cannot keep up slows sim time down (by design), so the lower
        # bound only asks for "clearly faster than real time" (measured 7.9x idle).
        assert 2.0 < ratio <= 8.0 + 0.1 / t_wall, ratio


def test_several_ground_stations_with_their_own_rates():
    port_b = free_udp_port()
    gcs_b = Gcs(port_b)
    try:
        with running_vehicle("--out", f"127.0.0.1:{port_b}", "--sysid", "3") as (_, gcs_a):
            assert gcs_b.wait("HEARTBEAT", 3.0).get_srcSystem() == 3
            gcs_a.target_system = 3
            # A third client that only sends (its own socket) is added to the endpoints.
            c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            c.settimeout(0.5)
            mav_c = mavlink.MAVLink(None, srcSystem=200, srcComponent=1)
            hb = mav_c.heartbeat_encode(6, 8, 0, 0, 0).pack(mav_c)
            addr = next(iter(gcs_a.conn.clients))  # the vehicle's socket
            c.sendto(hb, addr)
            gcs_a.mav.command_long_send(3, 1, 511, 0, 30, 50_000, 0, 0, 0, 0, 0)  # A: 20 Hz
            gcs_a.wait("COMMAND_ACK", 2.0)
            gcs_a.received.clear()
            gcs_b.received.clear()
            ack, _ = gcs_a.command(SIM_STEP, 1.0)
            assert ack is not None and ack.result == 0
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                gcs_b.recv(0.05)
            n_a = sum(m.get_type() == "ATTITUDE" for m in gcs_a.received)
            n_b = sum(m.get_type() == "ATTITUDE" for m in gcs_b.received)
            assert (n_a, n_b) == (20, 10)
            got = []
            parser = mavlink.MAVLink(None)
            try:
                while True:
                    got += parser.parse_buffer(c.recv(65535)) or []
            except TimeoutError:
                pass
            assert sum(m.get_type() == "ATTITUDE" for m in got) == 10
            c.close()
    finally:
        gcs_b.close()
