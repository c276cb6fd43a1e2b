"""Raw pymavlink protocol tests over real UDP against `python -m sim_vehicle` (lockstep)."""

from __future__ import annotations

import math
from collections import Counter

import pytest
from sim_vehicle_harness import GUIDED, LAND, SIM_STEP, mavlink, running_vehicle

A = mavlink
ACCEPTED, DENIED, UNSUPPORTED, FAILED = (
    A.MAV_RESULT_ACCEPTED,
    A.MAV_RESULT_DENIED,
    A.MAV_RESULT_UNSUPPORTED,
    A.MAV_RESULT_FAILED,
)


def _of(msgs, mtype):
    return [m for m in msgs if m.get_type() == mtype]


@pytest.fixture(scope="module")
def vehicle():
    """One lockstep vehicle for tests that leave it on the ground and disarmed."""
    with running_vehicle("--home", "-35.0,149.0,600,90") as (proc, gcs):
        yield proc, gcs


def test_heartbeat_identity_and_mavlink2(vehicle):
    _, gcs = vehicle
    hb = gcs.wait("HEARTBEAT", 3.0)
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.mavlink_version) == (2, 3, 0, 3)
    assert hb.base_mode == 1 | 16 | 64 and hb.system_status == A.MAV_STATE_STANDBY
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 magic


def test_command_results(vehicle):
    _, gcs = vehicle
    ack, _ = gcs.command(12345)
    assert ack.result == UNSUPPORTED
    assert ack.target_system == 255 and ack.target_component == 190
    ack, _ = gcs.command(A.MAV_CMD_DO_SET_MODE, 0, GUIDED)  # no CUSTOM_MODE_ENABLED
    assert ack.result == DENIED
    ack, msgs = gcs.command(A.MAV_CMD_DO_SET_MODE, 1, 99)
    assert ack.result == DENIED
    assert gcs.wait("STATUSTEXT", 2.0, cond=lambda m: "mode" in m.text) is not None
    ack, _ = gcs.command(A.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)  # STABILIZE, disarmed
    assert ack.result == FAILED
    ack, _ = gcs.command(A.MAV_CMD_DO_SET_MODE, 1, LAND)
    assert ack.result == ACCEPTED
    ack, _ = gcs.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # LAND is not armable
    assert ack.result == FAILED
    gcs.mav.set_mode_send(1, 1, 0)  # SET_MODE (11) back to STABILIZE
    ack = gcs.wait("COMMAND_ACK", 2.0, cond=lambda m: m.command == 11)
    assert ack is not None and ack.result == ACCEPTED
    gcs.step(1.0)
    hb = gcs.wait("HEARTBEAT", 3.0)
    assert hb.custom_mode == 0
    # COMMAND_INT is dispatched like COMMAND_LONG.
    gcs.mav.command_int_send(1, 1, 0, A.MAV_CMD_DO_SET_MODE, 0, 0, 1, GUIDED, 0, 0, 0, 0, 0)
    ack = gcs.wait("COMMAND_ACK", 2.0, cond=lambda m: m.command == A.MAV_CMD_DO_SET_MODE)
    assert ack.result == ACCEPTED
    gcs.command(A.MAV_CMD_DO_SET_MODE, 1, 0)
    # A command for another system is ignored (no ACK).
    gcs.mav.command_long_send(7, 1, 12345, 0, 0, 0, 0, 0, 0, 0, 0)
    assert gcs.wait("COMMAND_ACK", 0.5, cond=lambda m: m.command == 12345) is None


def test_autopilot_version_home_and_timesync(vehicle):
    _, gcs = vehicle
    for cmd, p1 in ((A.MAV_CMD_REQUEST_MESSAGE, 148), (520, 1)):
        ack, _ = gcs.command(cmd, p1)
        assert ack.result == ACCEPTED
        av = gcs.wait("AUTOPILOT_VERSION", 2.0)
        for bit in (8192, 128, 131072, A.MAV_PROTOCOL_CAPABILITY_COMMAND_INT):
            assert av.capabilities & bit
    ack, _ = gcs.command(A.MAV_CMD_GET_HOME_POSITION)
    assert ack.result == ACCEPTED
    home = gcs.wait("HOME_POSITION", 2.0)
    assert (home.latitude, home.longitude, home.altitude) == (-350000000, 1490000000, 600000)
    gcs.mav.timesync_send(0, 123456789)
    ts = gcs.wait("TIMESYNC", 2.0, cond=lambda m: m.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    ack, _ = gcs.command(A.MAV_CMD_REQUEST_MESSAGE, 9999)
    assert ack.result == DENIED


def test_message_intervals_and_data_streams(vehicle):
    _, gcs = vehicle
    ack, _ = gcs.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_ATTITUDE, 20_000)
    assert ack.result == ACCEPTED
    ack, _ = gcs.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_SIM_STATE, -1)
    assert ack.result == ACCEPTED
    ack, _ = gcs.command(A.MAV_CMD_GET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_ATTITUDE)
    mi = gcs.wait("MESSAGE_INTERVAL", 2.0)
    assert (mi.message_id, mi.interval_us) == (30, 20_000)
    gcs.mav.request_data_stream_send(1, 1, A.MAV_DATA_STREAM_POSITION, 2, 1)
    msgs = gcs.step(1.0)
    msgs += gcs.step(1.0)
    assert len(_of(msgs, "ATTITUDE")) == 100
    assert len(_of(msgs, "SIM_STATE")) == 0
    assert len(_of(msgs, "GLOBAL_POSITION_INT")) == 4
    assert len(_of(msgs, "LOCAL_POSITION_NED")) == 4
    assert len(_of(msgs, "HEARTBEAT")) == 2
    ack, _ = gcs.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 1000)
    assert ack.result == DENIED
    for mid in (30, 108):
        gcs.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 0)  # back to defaults
    gcs.mav.request_data_stream_send(1, 1, A.MAV_DATA_STREAM_POSITION, 10, 1)
    msgs = gcs.step(1.0)
    assert len(_of(msgs, "ATTITUDE")) == len(_of(msgs, "SIM_STATE")) == 10


def test_parameter_protocol(vehicle):
    _, gcs = vehicle
    gcs.mav.param_request_list_send(1, 1)
    seen = {}
    while True:
        pv = gcs.wait("PARAM_VALUE", 1.0)
        if pv is None:
            break
        seen[pv.param_index] = pv
        if len(seen) == pv.param_count:
            break
    count = next(iter(seen.values())).param_count
    assert sorted(seen) == list(range(count)) and count >= 30
    names = {p.param_id for p in seen.values()}
    for n in (
        "SIM_WIND_SPD",
        "SIM_WIND_DIR",
        "SIM_GPS1_NOISE",
        "GUID_TIMEOUT",
        "DISARM_DELAY",
        "RTL_ALT_M",
        "PSC_VELXY_P",
        "ANGLE_MAX",
        "SIM_SPEEDUP",
    ):
        assert n in names
    gcs.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    pv = gcs.wait("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "GUID_TIMEOUT")
    assert pv.param_value == pytest.approx(3.0) and pv.param_type == A.MAV_PARAM_TYPE_REAL32
    gcs.mav.param_request_read_send(1, 1, b"", pv.param_index)
    again = gcs.wait("PARAM_VALUE", 2.0)
    assert again.param_id == "GUID_TIMEOUT"
    gcs.mav.param_set_send(1, 1, b"SIM_WIND_SPD", 4.5, A.MAV_PARAM_TYPE_REAL32)
    pv = gcs.wait("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "SIM_WIND_SPD")
    assert pv.param_value == pytest.approx(4.5)
    msgs = gcs.step(1.0)
    assert _of(msgs, "WIND")[-1].speed == pytest.approx(4.5)
    start = len(gcs.received)
    gcs.mav.param_set_send(1, 1, b"DISARM_DELAY", 1e6, A.MAV_PARAM_TYPE_INT32)  # out of range
    pv = gcs.wait("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "DISARM_DELAY")
    assert pv.param_value == 10.0 and pv.param_type == A.MAV_PARAM_TYPE_INT32
    texts = [m.text for m in _of(gcs.received[start:], "STATUSTEXT")]
    assert any("DISARM_DELAY" in t for t in texts), texts
    gcs.mav.param_set_send(1, 1, b"SIM_WIND_SPD", 0.0, A.MAV_PARAM_TYPE_REAL32)


def test_sim_step_rejects_bad_dt(vehicle):
    _, gcs = vehicle
    for dt in (0.0, -1.0, 1.5, math.nan):
        ack, _ = gcs.command(SIM_STEP, dt)
        assert ack.result == DENIED, dt


def test_streams_carry_sim_time_and_units(vehicle):
    _, gcs = vehicle
    # A step first: the module's vehicle may be fresh (xdist spreads this module's tests over its
    # workers, each with its own), and a fresh one's position streams start with its first GPS
    # fix delivered (GLOBAL_POSITION_INT from t = 0.3 s: 8 in the first 1 s step, not 10)
    gcs.step(1.0)
    msgs = gcs.step(1.0)
    gpi, sim = _of(msgs, "GLOBAL_POSITION_INT"), _of(msgs, "SIM_STATE")
    t0 = gpi[0].time_boot_ms
    assert [m.time_boot_ms - t0 for m in gpi] == list(range(0, 1000, 100))
    assert abs(gpi[-1].lat - (-350000000)) < 200 and abs(gpi[-1].alt - 600000) < 10000
    assert gpi[-1].hdg == 9000  # home heading 90 deg
    assert sim[-1].lat == pytest.approx(-35.0, abs=1e-7) and sim[-1].alt == pytest.approx(600.0)
    raw = _of(msgs, "GPS_RAW_INT")
    assert len(raw) == 5 and all(r.fix_type == 3 and r.satellites_visible == 10 for r in raw)
    # time_usec is the fix's sample time: delivered 100 ms (SIM_GPS1_LAG_MS) after it.
    sys_status = _of(msgs, "SYS_STATUS")[-1]
    assert sys_status.onboard_control_sensors_health & 0x1000002F == 0x1000002F
    assert _of(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == A.MAV_LANDED_STATE_ON_GROUND
    assert raw[-1].time_usec // 1000 <= gpi[-1].time_boot_ms - 100


def test_realtime_vehicle_denies_sim_step():
    with running_vehicle(clock="realtime") as (_, gcs):
        ack, _ = gcs.command(SIM_STEP, 0.1)
        assert ack.result == DENIED
        a = gcs.wait("SIM_STATE", 2.0)
        b = gcs.wait("HEARTBEAT", 2.0)
        c = gcs.wait("SIM_STATE", 2.0)
        assert a is not None and b is not None and c is not None


def test_gps_raw_int_one_per_fix_at_the_gps_rate_or_slower():
    with running_vehicle("--param", "SIM_GPS1_HZ=10", "--param", "SIM_GPS1_LAG_MS=0") as (_, gcs):
        msgs = gcs.step(1.0)
        raw = _of(msgs, "GPS_RAW_INT")
        assert len(raw) == 10
        assert [r.time_usec for r in raw] == [100_000 * k for k in range(1, 11)]
        gcs.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_GPS_RAW_INT, 500_000)
        assert len(_of(gcs.step(1.0), "GPS_RAW_INT")) == 2


def test_gps_raw_int_asked_faster_than_the_gps_repeats_each_fix():
    """As ArduCopter SITL: asked for 10 Hz with a 5 Hz GPS it sends each fix twice (the same
    time_usec); 15 Hz three times; and repeats nothing once the GPS stops."""
    with running_vehicle("--param", "SIM_GPS1_LAG_MS=0") as (_, gcs):
        gcs.step(0.5)
        for interval_us, copies in ((100_000, 2), (66_667, 3)):
            gcs.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_GPS_RAW_INT, interval_us)
            gcs.step(0.4)
            msgs = gcs.step(1.0) + gcs.step(1.0)
            stamps = [r.time_usec for r in _of(msgs, "GPS_RAW_INT")]
            counts = Counter(stamps)
            inner = sorted(counts)[1:-1]  # the window's edges may hold part of a fix's copies
            assert sorted(stamps) == stamps and len(inner) >= 8, stamps
            assert all(counts[t] == copies for t in inner), (interval_us, stamps)
            assert {b - a for a, b in zip(inner[:-1], inner[1:], strict=True)} == {200_000}
        gcs.mav.param_set_send(1, 1, b"SIM_GPS1_DISABLE", 1, A.MAV_PARAM_TYPE_INT32)
        gcs.wait("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "SIM_GPS1_DISABLE")
        gcs.step(0.5)
        assert _of(gcs.step(1.0), "GPS_RAW_INT") == []


def test_px4_flavour_sends_each_fix_once_at_any_asked_rate():
    """As PX4 (its SITL asked for 20 Hz sends its fixes once each: measured; PX4's stream sends
    on a sensor_gps update): an 8 Hz GPS gives 8 GPS_RAW_INT a second, default or asked 20 Hz."""
    extra = ("--flavour", "px4", "--param", "SIM_GPS1_HZ=8", "--param", "SIM_GPS1_LAG_MS=0")
    with running_vehicle(*extra) as (_, gcs):
        gcs.step(0.5)
        for interval_us in (0, 50_000):
            if interval_us:
                gcs.command(
                    A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_GPS_RAW_INT, interval_us
                )
            gcs.step(0.5)
            stamps = [r.time_usec for r in _of(gcs.step(1.0) + gcs.step(1.0), "GPS_RAW_INT")]
            assert len(stamps) == len(set(stamps)) == 16, (interval_us, stamps)


def test_mavftp_requests_are_nakked(vehicle):
    import struct

    _, gcs = vehicle
    req = struct.pack("<HBBBBBBI", 41, 0, 4, 5, 0, 0, 0, 0) + b"@PARAM/param.pck"
    gcs.mav.file_transfer_protocol_send(0, 1, 1, list(req) + [0] * (251 - len(req)))
    m = gcs.wait("FILE_TRANSFER_PROTOCOL", 2.0)
    seq, _, opcode, size, req_opcode = struct.unpack_from("<HBBBB", bytes(m.payload), 0)
    assert (seq, opcode, size, req_opcode, m.payload[12]) == (42, 129, 1, 4, 10)
    assert (m.target_system, m.target_component) == (255, 190)


def test_gps_loss_stops_position_messages_and_clears_health(vehicle):
    _, gcs = vehicle
    gcs.mav.param_set_send(1, 1, b"SIM_GPS1_DISABLE", 1, A.MAV_PARAM_TYPE_INT32)
    gcs.wait("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "SIM_GPS1_DISABLE")
    # The last fix can still be in flight (GPS lag) when the GPS is disabled, and position
    # messages stop once the latest fix is more than 1 s old: look from 1.5 s after the loss on.
    gcs.step(1.0)
    gcs.step(0.5)
    msgs = gcs.step(1.0)
    assert _of(msgs, "GLOBAL_POSITION_INT") == _of(msgs, "LOCAL_POSITION_NED") == []
    assert _of(msgs, "GPS_RAW_INT") == []
    assert not _of(msgs, "SYS_STATUS")[-1].onboard_control_sensors_health & 32
    assert len(_of(msgs, "SIM_STATE")) == 10  # the truth keeps flowing
    gcs.mav.param_set_send(1, 1, b"SIM_GPS1_DISABLE", 0, A.MAV_PARAM_TYPE_INT32)
    gcs.wait("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "SIM_GPS1_DISABLE")
    msgs = gcs.step(1.0)
    assert len(_of(msgs, "GLOBAL_POSITION_INT")) >= 8
    assert _of(msgs, "SYS_STATUS")[-1].onboard_control_sensors_health & 32


def test_timesync_answer_at_boot_is_not_a_request():
    # a lockstep vehicle that has not stepped is at sim time 0; an answer with tc1 = 0 would read
    # as a request (MAVLink TIMESYNC) and the ground station's first round-trip probe waited 5 s
    with running_vehicle() as (_, gcs):
        gcs.mav.timesync_send(0, 42)
        ts = gcs.wait("TIMESYNC", 2.0, cond=lambda m: m.ts1 == 42)
        assert ts is not None and ts.tc1 > 0
