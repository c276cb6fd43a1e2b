"""MavlinkLink over a real UDP socket on loopback, against a peer made of pymavlink alone."""

from __future__ import annotations

import os
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from groundstation.link import codec
from groundstation.link.mavlink_link import LinkError, MavlinkLink


@pytest.fixture
def pair():
    link = MavlinkLink("udpin:127.0.0.1:0")
    peer = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{link.local_port}", source_system=1, source_component=1
    )
    yield link, peer
    link.close()
    peer.close()


def poll_until(link, n, timeout_s=2.0):
    out, deadline = [], time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out += link.poll(0.05)
    return out


def recv(peer, kind, timeout_s=2.0):
    msg = peer.recv_match(type=kind, blocking=True, timeout=timeout_s)
    assert msg is not None, f"no {kind}"
    return msg


def test_only_the_vehicle_is_heard_and_its_clock_unwraps(pair):
    link, peer = pair
    other_gcs = mav2.MAVLink(None, srcSystem=200, srcComponent=190)
    peer.write(
        other_gcs.heartbeat_encode(6, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3).pack(other_gcs)
    )
    peer.mav.heartbeat_send(2, 3, 1, 0, 3)
    other_vehicle = mav2.MAVLink(None, srcSystem=7, srcComponent=1)
    peer.write(
        other_vehicle.global_position_int_encode(1, 0, 0, 0, 0, 0, 0, 0, 0).pack(other_vehicle)
    )
    wrap = 2**32
    peer.mav.global_position_int_send(wrap - 50, 10, 20, 30, 40, 0, 0, 0, 0)
    peer.mav.global_position_int_send(30, 10, 20, 30, 40, 0, 0, 0, 0)
    recs = poll_until(link, 3)
    assert [type(r).__name__ for r in recs] == ["Heartbeat", "GlobalPosition", "GlobalPosition"]
    assert link.vehicle_sysid == 1
    assert recs[1].t_s == pytest.approx((wrap - 50) * 1e-3)
    assert recs[2].t_s == pytest.approx((wrap + 30) * 1e-3)  # continuous across the wrap
    assert link.latest_t_s == pytest.approx((wrap + 30) * 1e-3)
    assert link.stats.received == {"HEARTBEAT": 1, "GLOBAL_POSITION_INT": 2}
    assert link.last_heartbeat_wall_s is not None


def test_what_the_link_sends_is_what_the_spec_says(pair):
    link, peer = pair
    peer.mav.heartbeat_send(2, 3, 1, 0, 3)
    poll_until(link, 1)
    link.set_mode("GUIDED")
    m = recv(peer, "COMMAND_LONG")
    assert (m.command, m.param1, m.param2) == (mav2.MAV_CMD_DO_SET_MODE, 1, 4)
    assert (m.target_system, m.target_component) == (1, 1)
    assert (m.get_srcSystem(), m.get_srcComponent()) == (255, 190)
    link.arm(True, force=True)
    m = recv(peer, "COMMAND_LONG")
    assert (m.command, m.param1, m.param2) == (mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989)
    link.takeoff(42.0)
    m = recv(peer, "COMMAND_LONG")
    assert (m.command, m.param7) == (mav2.MAV_CMD_NAV_TAKEOFF, 42.0)
    link.request_message_interval(mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0.1)
    m = recv(peer, "COMMAND_LONG")
    assert (m.command, m.param1, m.param2) == (mav2.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 100000)
    link.request_data_stream(codec.DataStream.POSITION, 10)
    m = recv(peer, "REQUEST_DATA_STREAM")
    assert (m.req_stream_id, m.req_message_rate, m.start_stop) == (6, 10, 1)
    link.param_read("WPNAV_ACCEL")
    m = recv(peer, "PARAM_REQUEST_READ")
    assert (m.param_id, m.param_index) == ("WPNAV_ACCEL", -1)
    link.param_set("ANGLE_MAX", 4500)
    m = recv(peer, "PARAM_SET")
    assert (m.param_id, m.param_value, m.param_type) == ("ANGLE_MAX", 4500.0, 9)
    link.send_velocity(3.25, (1.0, -2.0, 0.5))
    m = recv(peer, "SET_POSITION_TARGET_LOCAL_NED")
    assert (m.coordinate_frame, m.type_mask, m.time_boot_ms) == (1, 3527, 3250)
    assert (m.vx, m.vy, m.vz) == (1.0, -2.0, 0.5)
    assert link.stats.sent["COMMAND_LONG"] == 4


def test_a_bad_address_is_a_link_error_naming_it():
    with pytest.raises(LinkError, match="--connect 'udpin:999.1.1.1:1'"):
        MavlinkLink("udpin:999.1.1.1:1")


def test_an_adopted_socket_keeps_what_arrived_before_the_link_and_is_the_links_port():
    """``fly`` starts its child on a port reserved before the link exists (vehicle_child): the
    datagrams the child sends meanwhile (its first heartbeat) are read by the link, in order,
    and the link answers from that same port."""
    from groundstation.link.udp import reserve_udp_port

    sock = reserve_udp_port()
    port = sock.getsockname()[1]
    peer = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=1
    )
    try:
        peer.mav.heartbeat_send(2, 3, 1, 0, 3)  # before the link exists
        peer.mav.global_position_int_send(1500, 10, 20, 30, 40, 0, 0, 0, 0)
        time.sleep(0.05)
        link = MavlinkLink(f"udpin:127.0.0.1:{port}", udp_socket=sock)
        try:
            assert link.local_port == port and link.address == f"udpin:127.0.0.1:{port}"
            recs = poll_until(link, 2)
            assert [type(r).__name__ for r in recs] == ["Heartbeat", "GlobalPosition"]
            assert recs[1].t_s == pytest.approx(1.5)
            link.send_heartbeat()  # back to the peer from the adopted port
            assert recv(peer, "HEARTBEAT").get_srcSystem() != 1
        finally:
            link.close()
        assert sock.fileno() == -1  # closed with the link
    finally:
        peer.close()


def _frames_of(peer, msgs) -> bytes:
    out = b""
    for m in msgs:
        out += m.pack(peer.mav)
        peer.mav.seq = (peer.mav.seq + 1) % 256
    return out


def test_a_datagrams_frames_decode_in_order_and_a_sequence_gap_counts_as_lost(pair):
    """Datagrams of several frames as the vehicle batches them (telemetry, a STATUSTEXT, the
    step's ACK last): every frame becomes its record, in order; three frames missing from the
    vehicle's sequence numbers are three lost."""
    link, peer = pair
    e = peer.mav
    peer.write(_frames_of(peer, [e.heartbeat_encode(2, 3, 81, 4, 4, 3)]))
    for k in range(20):
        if k == 10:
            peer.mav.seq = (peer.mav.seq + 3) % 256  # three frames lost
        peer.write(
            _frames_of(
                peer,
                [
                    e.global_position_int_encode(
                        1000 + 100 * k, -353587547, 1491652300, 684020, 100000, 12, -45, 6, 9000
                    ),
                    e.gps_raw_int_encode(
                        (1000 + 100 * k) * 1000,
                        3,
                        -353587547,
                        1491652300,
                        684020,
                        100,
                        150,
                        223,
                        9000,
                        10,
                    ),
                    e.statustext_encode(6, b"hello"),
                    e.command_ack_encode(31010, 0, 0, k + 1, 255, 190),
                ],
            )
        )
    recs = poll_until(link, 1 + 20 * 4)
    kinds = ["GlobalPosition", "GpsFix", "StatusText", "CommandAck"]
    assert [type(r).__name__ for r in recs] == ["Heartbeat", *kinds * 20]
    gpi = [r for r in recs if isinstance(r, codec.GlobalPosition)]
    assert [r.t_s for r in gpi] == pytest.approx([1.0 + 0.1 * k for k in range(20)])
    assert gpi[0].lat_deg == pytest.approx(-35.3587547) and gpi[0].heading_deg == 90.0
    acks = [r for r in recs if isinstance(r, codec.CommandAck)]
    assert [a.result_param2 for a in acks] == list(range(1, 21))
    assert {r.text for r in recs if isinstance(r, codec.StatusText)} == {"hello"}
    assert link.stats.lost == 3
    assert link.stats.bad_frames == 0


def test_a_frame_with_a_bad_crc_is_counted_and_dropped_and_its_neighbours_decode(pair):
    link, peer = pair
    e = peer.mav
    peer.write(_frames_of(peer, [e.heartbeat_encode(2, 3, 81, 4, 4, 3)]))
    assert [type(r).__name__ for r in poll_until(link, 1)] == ["Heartbeat"]
    frames = [
        e.global_position_int_encode(t_ms, 10, 20, 30, 40, 0, 0, 0, 0).pack(e)
        for t_ms in (1000, 1100, 1200)
    ]
    bad = bytearray(frames[1])
    bad[12] ^= 0xFF  # a payload byte: the CRC no longer matches
    peer.write(frames[0] + bytes(bad) + frames[2])
    recs = poll_until(link, 2)
    assert [r.t_s for r in recs] == pytest.approx([1.0, 1.2])
    assert link.stats.bad_frames == 1
    assert link.stats.received["GLOBAL_POSITION_INT"] == 2


def test_held_sends_go_out_as_one_datagram_in_order(pair):
    """A lockstep step's setpoint and SIM_STEP: one datagram, the frames in the order sent."""
    import socket

    link, _ = pair
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(2.0)
    try:
        hb = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        vehicle.sendto(
            hb.heartbeat_encode(2, 3, 81, 4, 4, 3).pack(hb), ("127.0.0.1", link.local_port)
        )
        assert [type(r).__name__ for r in poll_until(link, 1)] == ["Heartbeat"]
        link.hold_sends()
        link.send_velocity(12.3, [1.0, 2.0, 0.5])
        link.sim_step(0.1, 7)
        link.release_sends()
        data, _ = vehicle.recvfrom(65535)
        rx = mav2.MAVLink(None)
        msgs = rx.parse_buffer(data)
        assert [m.get_type() for m in msgs] == ["SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG"]
        assert msgs[1].command == codec.SIM_STEP_COMMAND and msgs[1].param2 == 7
        assert msgs[1].get_seq() == (msgs[0].get_seq() + 1) % 256
        link.sim_step(0.1, 8)  # not held: at once, alone
        data, _ = vehicle.recvfrom(65535)
        assert [m.get_type() for m in rx.parse_buffer(data)] == ["COMMAND_LONG"]
    finally:
        vehicle.close()
