"""The ground station's UDP socket before the link exists (standard library only, so `fly` can
reserve it and start its child vehicle before planning without importing pymavlink)."""

from __future__ import annotations

import socket

UDP_RCVBUF_BYTES = 4 << 20  # Linux caps it at net.core.rmem_max (4 MiB here; 208 KiB default)
"""The receive buffer: a burst of junk (20,000 datagrams, tests/link/test_fuzz_mission.py) at the
default 208 KiB pushed a SIM_STEP ACK out; and while `fly` plans, nothing reads the socket."""


def reserve_udp_port() -> socket.socket:
    """A UDP socket bound to a free loopback port with the link's receive buffer, for the child's
    ``--out`` before the link exists (``MavlinkLink(..., udp_socket=)`` adopts it: nothing the
    child sends while the plan is computed is lost)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
    sock.bind(("127.0.0.1", 0))
    return sock
