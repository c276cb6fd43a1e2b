"""The vehicle's wire without pymavlink's objects (mavlink_wire) sends byte for byte what it sends
with pymavlink parsing and packing every frame (``VehicleServer(cfg, fast_wire=False)``, the
way it worked before): the same datagrams, in the same order, for the same script of datagrams
from a ground station over real UDP sockets: pre-flight requests, parameters (strings), FTP,
TIMESYNC, arming and take-off, lockstep steps with setpoints, repeats, and the datagrams that
must stay on pymavlink's path (junk, a cut frame and the datagram after it, MAVLink 1, a bad CRC,
a signed frame without a key). Over an impaired link (SIM_LINK_*) too, in lockstep."""

from __future__ import annotations

import select
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_vehicle.clock import ClockMode
from sim_vehicle.config import VehicleConfig
from sim_vehicle.mavlink_server import MAV_CMD_SIM_STEP, VehicleServer

GUIDED = 4


class _Gcs:
    """Packs the script's frames (pymavlink, system 255, component 190)."""

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def frame(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def cmd(self, command: int, *p: float) -> bytes:
        p = (*p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
        return self.frame(self.mav.command_long_encode(1, 1, command, 0, *p))

    def setpoint(self, t_ms: int, vn: float, ve: float) -> bytes:
        return self.frame(
            self.mav.set_position_target_local_ned_encode(
                t_ms, 1, 1, 1, 0b0000_1111_1100_0111, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0
            )
        )


def _script() -> list[bytes]:
    g = _Gcs()
    m = g.mav
    out = [g.frame(m.heartbeat_encode(6, 8, 0, 0, 4, 3))]
    for mid in (0, 1, 24, 30, 32, 33, 85, 108, 168, 242, 245):  # the streams the flight asks for
        out.append(g.cmd(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 100_000))
    out.append(g.cmd(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 24, -1))
    out.append(g.cmd(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 24, 0))
    out.append(g.cmd(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 33))
    out.append(g.cmd(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    out.append(g.cmd(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1))
    out.append(g.cmd(mavlink.MAV_CMD_GET_HOME_POSITION))
    out.append(g.frame(m.param_request_read_encode(1, 1, b"WPNAV_ACCEL", -1)))
    out.append(g.frame(m.param_request_read_encode(1, 1, b"", 3)))
    out.append(g.frame(m.param_set_encode(1, 1, b"WPNAV_ACCEL", 500.0, 9)))
    out.append(g.frame(m.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, 9)))
    out.append(g.frame(m.timesync_encode(0, 123_456_789)))
    req = bytes((0, 0, 0, 4, 0, 0, 0, 0, 0, 0, 0, 0))  # an FTP open: NAKed FileNotFound
    out.append(g.frame(m.file_transfer_protocol_encode(0, 1, 1, list(req) + [0] * 239)))
    out.append(g.frame(m.request_data_stream_encode(1, 1, 6, 10, 1)))
    out.append(g.cmd(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED))
    out.append(g.cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    out.append(g.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20.0))
    for k in range(1, 121):  # one datagram per step: the setpoint and its SIM_STEP, as fly sends
        step = g.cmd(MAV_CMD_SIM_STEP, 0.1, k)
        out.append(g.setpoint(100 * k, 3.0, -1.0) + step if k > 40 else step)
        if k % 10 == 0:
            out.append(g.frame(m.heartbeat_encode(6, 8, 0, 0, 4, 3)))
        if k == 50:
            out.append(step)  # a repeat: re-ACKed, not stepped
            out.append(b"\x00junk\xff" * 7)
            out.append(g.setpoint(5000, 1.0, 1.0)[:20])  # a cut frame: pymavlink keeps it ...
            out.append(g.cmd(MAV_CMD_SIM_STEP, 0.1, 0))  # ... and splices this one on
        if k == 60:
            bad = bytearray(g.setpoint(6000, 0.5, 0.5))
            bad[-1] ^= 0xFF  # a bad CRC
            out.append(bytes(bad) + g.cmd(MAV_CMD_SIM_STEP, 0.1, 0))
        if k == 70:
            v1 = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            v1.WIRE_PROTOCOL_VERSION = "1.0"
            out.append(v1.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(v1, force_mavlink1=True))
            signed = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            signed.signing.secret_key = bytes(range(32))
            signed.signing.sign_outgoing = True
            signed.signing.timestamp = 1
            out.append(signed.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(signed))
    out.append(g.cmd(mavlink.MAV_CMD_NAV_LAND))
    for k in range(121, 141):
        out.append(g.cmd(MAV_CMD_SIM_STEP, 0.1, k))
    return out


def _fly(fast_wire: bool, params: tuple = ()) -> tuple[list[bytes], VehicleServer]:
    """Every datagram the vehicle sends for the script, in order."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    cfg = VehicleConfig(outs=(rx.getsockname(),), clock=ClockMode.LOCKSTEP, seed=3, params=params)
    server = VehicleServer(cfg, fast_wire=fast_wire)
    got: list[bytes] = []
    try:
        for data in _script():
            rx.sendto(data, server.local_addr)
            select.select([server.sock], [], [], 1.0)
            server._drain_socket()  # noqa: SLF001 - poll_once without its wall-clock heartbeats
            while select.select([rx], [], [], 0)[0]:
                got.append(rx.recv(65535))
    finally:
        server.close()
        rx.close()
    return got, server


@pytest.mark.parametrize(
    "params",
    [
        (),
        (
            ("SIM_LINK_LOSS", 5.0),
            ("SIM_LINK_DUP", 5.0),
            ("SIM_LINK_LAT_MS", 30.0),
            ("SIM_LINK_SEED", 5),
        ),
    ],
)
def test_the_vehicle_sends_the_same_bytes_as_with_pymavlink(params, capsys):
    fast, fast_server = _fly(True, params)
    ref, ref_server = _fly(False, params)
    assert len(fast) == len(ref)
    for i, (a, b) in enumerate(zip(fast, ref, strict=True)):
        assert a == b, f"datagram {i} differs"
    frames = mavlink.MAVLink(None)
    kinds = {m.get_type() for d in ref for m in frames.parse_buffer(d) or []}
    assert {"COMMAND_ACK", "SIM_STATE", "ATTITUDE", "PARAM_VALUE", "STATUSTEXT", "TIMESYNC",
            "FILE_TRANSFER_PROTOCOL", "AUTOPILOT_VERSION", "HOME_POSITION", "MESSAGE_INTERVAL",
            "GLOBAL_POSITION_INT", "POSITION_TARGET_LOCAL_NED"} <= kinds  # fmt: skip
    # both counted the same steps and setpoints; the fast one left most frames to mavlink_wire
    assert fast_server.link_report() == ref_server.link_report()
    assert fast_server.steps_executed >= 130
    n_fast = fast_server.parser.total_packets_received
    n_ref = ref_server.parser.total_packets_received
    assert n_ref > 200 and n_fast < n_ref / 4, (n_fast, n_ref)
