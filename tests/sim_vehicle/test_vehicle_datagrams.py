"""What the vehicle makes of the datagrams it receives, in process over real UDP (lockstep):
a step's datagram (the setpoint and its SIM_STEP, as ``fly`` sends it) is answered by one
datagram, the ACK last; junk, a cut frame and a frame with a bad CRC are dropped and counted by
pymavlink's parser, and the steps around them go on."""

from __future__ import annotations

import select
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_vehicle.clock import ClockMode
from sim_vehicle.config import VehicleConfig
from sim_vehicle.mavlink_server import MAV_CMD_SIM_STEP, VehicleServer


class _Gcs:
    """A ground station of pymavlink alone (system 255, component 190) with its own socket."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)

    def frame(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def step(self, seq: int) -> bytes:
        return self.frame(
            self.mav.command_long_encode(1, 1, MAV_CMD_SIM_STEP, 0, 0.1, seq, 0, 0, 0, 0, 0)
        )

    def setpoint(self, t_ms: int) -> bytes:
        return self.frame(
            self.mav.set_position_target_local_ned_encode(
                t_ms, 1, 1, 1, 3527, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0
            )
        )

    def exchange(self, server: VehicleServer, data: bytes) -> list[list]:
        """Send one datagram; the datagrams the vehicle answers with, each parsed."""
        self.sock.sendto(data, server.local_addr)
        select.select([server.sock], [], [], 1.0)
        server._drain_socket()  # noqa: SLF001 - poll_once without its wall-clock heartbeats
        out = []
        while select.select([self.sock], [], [], 0)[0]:
            out.append(self.parser.parse_buffer(self.sock.recv(65535)) or [])
        return out


@pytest.fixture
def vehicle():
    gcs = _Gcs()
    cfg = VehicleConfig(outs=(gcs.sock.getsockname(),), clock=ClockMode.LOCKSTEP, seed=3)
    server = VehicleServer(cfg)
    yield server, gcs
    server.close()
    gcs.sock.close()


def test_a_steps_datagram_is_answered_by_one_datagram_with_the_ack_last(vehicle):
    server, gcs = vehicle
    seqs = []
    for k in range(1, 31):
        (reply,) = gcs.exchange(server, gcs.setpoint(100 * k) + gcs.step(k))
        kinds = [m.get_type() for m in reply]
        ack = reply[-1]
        assert ack.get_type() == "COMMAND_ACK", kinds
        assert (ack.command, ack.result, ack.result_param2) == (MAV_CMD_SIM_STEP, 0, k)
        assert (ack.target_system, ack.target_component) == (255, 190)
        (att,) = [m for m in reply if m.get_type() == "ATTITUDE"]  # 10 Hz: one per step
        assert att.time_boot_ms == 100 * k
        assert "SIM_STATE" in kinds and kinds.count("COMMAND_ACK") == 1
        seqs += [m.get_seq() for m in reply]
    assert {(b - a) % 256 for a, b in zip(seqs, seqs[1:], strict=False)} == {1}
    assert server.steps_executed == 30 and server.setpoints_received == 30
    assert server.parser.total_receive_errors == 0


def test_junk_cut_frames_and_bad_crcs_are_dropped_and_counted_and_the_steps_go_on(vehicle):
    server, gcs = vehicle
    assert len(gcs.exchange(server, gcs.step(1))) == 1
    # a cut frame: the parser reads the stream on into the next datagram (as ArduPilot's does),
    # so the setpoint after it is lost with it; the SIM_STEP after that is read and executed
    assert gcs.exchange(server, gcs.setpoint(150)[:20]) == []
    assert server.steps_executed == 1
    (reply,) = gcs.exchange(server, gcs.setpoint(200) + gcs.step(2))
    assert reply[-1].result_param2 == 2 and server.steps_executed == 2
    assert server.setpoints_received == 0
    errors = server.parser.total_receive_errors
    assert errors >= 1
    bad = bytearray(gcs.setpoint(300))
    bad[12] ^= 0xFF  # a payload byte: the CRC no longer matches
    (reply,) = gcs.exchange(server, bytes(bad) + gcs.step(3))
    assert reply[-1].result_param2 == 3 and server.steps_executed == 3
    assert server.setpoints_received == 0  # the bad frame was not handled
    assert server.parser.total_receive_errors == errors + 1
    (reply,) = gcs.exchange(server, b"\x00junk\xff" * 7 + gcs.setpoint(400) + gcs.step(4))
    assert reply[-1].result_param2 == 4 and server.steps_executed == 4
    assert server.setpoints_received == 1
