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


def bind_listening_address(address: str) -> socket.socket | None:
    """For ``--connect udpin:HOST:PORT`` (or pymavlink's ``udp:``, which also listens): the UDP
    socket bound to it now, with the link's receive buffer, for ``MavlinkLink(...,
    udp_socket=)`` to adopt once the plan is computed; None for any other address (TCP, serial,
    ``udpout:``: nothing arrives before we send). Bound before planning so that what a sender
    already running (MAVProxy's ``--out``, a vehicle) sends meanwhile waits in the buffer instead
    of meeting a closed port (ICMP port unreachable, which MAVProxy's output counts as an
    error). Raises OSError with one line naming the address."""
    for prefix in ("udpin:", "udp:"):
        if address.startswith(prefix):
            break
    else:
        return None
    host, sep, port = address[len(prefix) :].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise OSError(
            f"--connect {address!r}: cannot open the link (expected {prefix}HOST:PORT, "
            "PORT 0-65535)"
        )
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        # as pymavlink's own udpin (mavutil.mavudp): SO_REUSEADDR, then bind
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
        sock.bind((host, int(port)))
    except OSError as e:
        sock.close()
        raise OSError(f"--connect {address!r}: cannot open the link ({e})") from None
    return sock


def drain_stale(sock: socket.socket) -> int:
    """Discard what waits in a socket bound before planning (``bind_listening_address``): a real-
    time flight starts from telemetry sent now, not seconds of it queued while the plan was
    computed (read as fresh, it would move the flight's first vehicle time back by the planning's
    length). The sender keeps sending, so nothing the link needs is lost. Returns how many
    datagrams were dropped."""
    sock.setblocking(False)
    n = 0
    while True:
        try:
            sock.recv(65535)
        except (BlockingIOError, InterruptedError):
            return n
        except OSError:  # an ICMP error queued on the socket: read past it
            pass
        n += 1
