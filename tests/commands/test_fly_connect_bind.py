"""`fly --connect udpin:...` listens from before it plans: a sender already running (MAVProxy's
``--out``, a vehicle) never meets a closed port (ICMP port unreachable) while the plan is
computed, and what it sends meanwhile waits for the link (link.udp.bind_listening_address)."""

from __future__ import annotations

import errno
import socket
import subprocess
import threading
import time

import pytest
from flying import fly_command, free_udp_port

PLAN_LINE = "plan: "  # fly's line once the plan is computed (commands/fly.py _plan)
SHORT = ("--set", "mission.duration_s=25", "--no-plan-cache")  # 50 slots, planned: seconds


def _bound(port: int) -> bool:
    """Someone holds udp 127.0.0.1:port (a bind without SO_REUSEADDR is refused)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as e:
            return e.errno == errno.EADDRINUSE
        return False


@pytest.mark.slow  # waits for a whole planning (3-30 s, with the machine's load)
def test_the_listening_port_is_bound_before_the_plan_and_nothing_sent_meanwhile_is_refused(
    tmp_path,
):
    port = free_udp_port()
    proc = subprocess.Popen(
        fly_command(tmp_path, "--connect", f"udpin:127.0.0.1:{port}", *SHORT),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[tuple[float, str]] = []
    reader = threading.Thread(
        target=lambda: lines.extend((time.monotonic(), line) for line in proc.stdout), daemon=True
    )
    reader.start()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.connect(("127.0.0.1", port))  # a connected UDP socket is told of a refusal
    try:
        deadline = time.monotonic() + 60.0
        while not _bound(port):
            assert proc.poll() is None and time.monotonic() < deadline, lines
            time.sleep(0.01)
        t_bound = time.monotonic()
        planned_before_bind = [line for _, line in lines if line.startswith(PLAN_LINE)]
        assert not planned_before_bind, planned_before_bind
        sent = refused = 0
        while not any(line.startswith(PLAN_LINE) for _, line in lines):
            assert proc.poll() is None and time.monotonic() < deadline, lines
            try:
                sender.send(b"\xfd not a frame, only a datagram")
                sent += 1
            except ConnectionRefusedError:
                refused += 1
            time.sleep(0.02)
        t_plan = next(t for t, line in lines if line.startswith(PLAN_LINE))
        assert t_bound < t_plan
        assert sent > 0 and refused == 0, (sent, refused)
    finally:
        sender.close()
        proc.terminate()  # no vehicle: it waits for a heartbeat; SIGTERM ends it
        proc.wait(30)
        reader.join(5)


def test_a_listening_address_that_cannot_be_bound_is_one_line_before_planning(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:  # no SO_REUSEADDR: exclusive
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        r = subprocess.run(
            fly_command(tmp_path, "--connect", f"udpin:127.0.0.1:{port}"),
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.startswith(f"error: --connect 'udpin:127.0.0.1:{port}': cannot open the link")
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert PLAN_LINE not in r.stdout  # refused before the planning's seconds
    assert not list(tmp_path.iterdir())  # no run directory


def test_bind_listening_address_binds_only_listening_addresses():
    from groundstation.link.udp import UDP_RCVBUF_BYTES, bind_listening_address

    assert bind_listening_address("tcp:127.0.0.1:5760") is None
    assert bind_listening_address("udpout:127.0.0.1:14551") is None
    for address in ("udpin:127.0.0.1:0", "udp:127.0.0.1:0"):
        sock = bind_listening_address(address)
        try:
            host, port = sock.getsockname()
            assert host == "127.0.0.1" and port > 0
            # the link's buffer (Linux doubles the request, capped at net.core.rmem_max)
            rcvbuf = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
            assert rcvbuf >= min(UDP_RCVBUF_BYTES, 208 * 1024)
        finally:
            sock.close()
    for bad in ("udpin:127.0.0.1", "udpin::14551", "udpin:127.0.0.1:port", "udpin:1.2.3.4:70000"):
        try:
            bind_listening_address(bad)
        except OSError as e:
            assert str(e).startswith(f"--connect {bad!r}: cannot open the link"), e
        else:
            raise AssertionError(f"{bad!r} was bound")
