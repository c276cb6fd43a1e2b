"""Lockstep: the frames one SIM_STEP causes (that period's telemetry, then its ACK) leave the
vehicle as one UDP datagram; in real time every frame is its own datagram (issue 14)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from sim_vehicle.mavlink_server import BATCH_MAX_BYTES  # noqa: E402


def _vehicle(port: int, clock: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "sim_vehicle", "--clock", clock, "--out", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
    )


def _socket() -> socket.socket:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5.0)
    return rx


def test_a_lockstep_step_is_one_datagram_with_its_ack_last():
    rx = _socket()
    proc = _vehicle(rx.getsockname()[1], "lockstep")
    try:
        _, addr = rx.recvfrom(65535)  # the idle heartbeat says where the vehicle is
        mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        parser = mavlink.MAVLink(None)
        sizes = []
        for k in range(30):
            step = mav.command_long_encode(1, 1, 31010, 0, 0.1, 0, 0, 0, 0, 0, 0)
            rx.sendto(step.pack(mav), addr)
            datagrams = []
            while not datagrams or datagrams[-1][-1].get_type() != "COMMAND_ACK":
                data, _ = rx.recvfrom(65535)
                sizes.append(len(data))
                datagrams.append(parser.parse_buffer(data) or [])
            kinds = [m.get_type() for m in datagrams[-1]]
            assert datagrams[-1][-1].command == 31010, kinds
            if k > 0:  # (the first step may also send a boot STATUSTEXT on its own)
                assert len(datagrams) == 1, [[m.get_type() for m in d] for d in datagrams]
                assert {"ATTITUDE", "SIM_STATE"} <= set(kinds) and len(kinds) >= 3, kinds
        assert max(sizes) <= BATCH_MAX_BYTES + 280  # a frame is never split
        rx.settimeout(0.3)
        try:  # nothing left over: the ACK was the last frame of the step
            extra, _ = rx.recvfrom(65535)
            assert parser.parse_buffer(extra)[0].get_type() == "HEARTBEAT"  # idle, 1 s later
        except TimeoutError:
            pass
    finally:
        proc.terminate()
        proc.wait(5)
        rx.close()


def test_real_time_frames_are_one_per_datagram():
    rx = _socket()
    proc = _vehicle(rx.getsockname()[1], "realtime")
    try:
        parser = mavlink.MAVLink(None)
        rx.recvfrom(65535)  # up and streaming
        end = time.monotonic() + 1.0
        n = 0
        while time.monotonic() < end:
            data, _ = rx.recvfrom(65535)
            assert len(parser.parse_buffer(data) or []) == 1
            n += 1
        assert n > 10
    finally:
        proc.terminate()
        proc.wait(5)
        rx.close()
