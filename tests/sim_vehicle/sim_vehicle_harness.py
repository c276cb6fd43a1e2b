"""Test harness: start `sim-vehicle` as a subprocess and talk to it with raw pymavlink over UDP."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from contextlib import contextmanager

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

SIM_STEP = 31010
GUIDED = 4
LAND = 9


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Gcs:
    """A raw pymavlink ground station listening (udpin) on a free port."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}",
            source_system=255,
            source_component=190,
            dialect="ardupilotmega",
        )
        self.mav: mavlink.MAVLink = self.conn.mav
        self.received: list = []
        self.target_system = 1

    def recv(self, timeout_s: float = 0.5):
        msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        if msg is not None and msg.get_type() != "BAD_DATA":
            self.received.append(msg)
        return msg

    def wait(self, mtype: str, timeout_s: float = 5.0, cond=None):
        """Next message of type mtype (satisfying cond) within wall timeout_s, or None."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.recv(min(0.2, max(end - time.monotonic(), 0.01)))
            if m is not None and m.get_type() == mtype and (cond is None or cond(m)):
                return m
        return None

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(self, cmd: int, *params: float, timeout_s: float = 3.0):
        """COMMAND_LONG; returns (ack, messages received before the ack)."""
        p = list(params) + [0.0] * (7 - len(params))
        start = len(self.received)
        self.mav.command_long_send(self.target_system, 1, cmd, 0, *p)
        ack = self.wait("COMMAND_ACK", timeout_s, cond=lambda m: m.command == cmd)
        return ack, self.received[start:-1] if ack is not None else self.received[start:]

    def step(self, dt_s: float):
        """One lockstep SIM_STEP; returns the messages the vehicle emitted before its ACK."""
        ack, msgs = self.command(SIM_STEP, dt_s)
        assert ack is not None, "no ACK for SIM_STEP"
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
        return msgs

    def close(self) -> None:
        self.conn.close()


class Observer:
    """Records everything the vehicle sends to one UDP port, in a background thread."""

    def __init__(self, port: int) -> None:
        import threading

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.log: list[tuple[float, object]] = []  # (wall time, message)
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, OSError):
                continue
            now = time.monotonic()
            for m in self.parser.parse_buffer(data) or []:
                self.log.append((now, m))

    def since(self, wall_s: float, mtype: str) -> list:
        return [m for t, m in list(self.log) if t >= wall_s and m.get_type() == mtype]

    def wait(self, mtype: str, timeout_s: float, cond=lambda m: True, since_s: float = 0.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for m in self.since(since_s, mtype):
                if cond(m):
                    return m
            time.sleep(0.05)
        return None

    def close(self) -> None:
        self._stop = True
        self._thread.join(1.0)
        self.sock.close()


@contextmanager
def running_vehicle(*extra: str, clock: str = "lockstep"):
    """Start sim-vehicle (python -m sim_vehicle) sending to a free port; yield (proc, Gcs)."""
    port = free_udp_port()
    gcs = Gcs(port)
    cmd = [sys.executable, "-m", "sim_vehicle", "--out", f"127.0.0.1:{port}", "--clock", clock]
    proc = subprocess.Popen([*cmd, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        hb = gcs.wait("HEARTBEAT", 10.0)
        assert hb is not None, "no heartbeat from sim-vehicle"
        yield proc, gcs
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        gcs.close()
