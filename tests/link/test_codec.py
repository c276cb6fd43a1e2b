"""codec.decode against messages built and parsed by pymavlink itself (not by our codec): every
scaling, the "unknown" sentinels, SIM_STATE's two position encodings, WIND's "from" direction,
and time_boot_ms across its uint32 wrap-around. A convention error shared by our two processes
would be invisible to a loopback flight; these check the wire format as the spec defines it."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from groundstation.link import codec

_mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)


def wire(msg):
    """Pack with pymavlink and parse the bytes back: a real received message object."""
    buf = msg.pack(_mav)
    parser = mav2.MAVLink(None)
    out = parser.parse_buffer(buf)
    assert out and len(out) == 1, out
    return out[0]


def test_gps_raw_int_scalings_and_unknown_sentinels():
    known = codec.decode(
        wire(
            _mav.gps_raw_int_encode(
                12_345_678, 3, -353621160, 1491668600, 584090, 121, 200, 1234, 9000, 10
            )
        ),
        None,
    )
    assert known.t_s == pytest.approx(12.345678)
    assert (known.lat_deg, known.lon_deg) == pytest.approx((-35.3621160, 149.1668600), abs=1e-9)
    assert known.alt_msl_m == pytest.approx(584.09)
    assert (known.eph_m, known.epv_m) == pytest.approx((1.21, 2.00))
    assert known.ground_speed_mps == pytest.approx(12.34) and known.course_deg == pytest.approx(90)
    assert known.v_ned_mps == pytest.approx([0.0, 12.34], abs=1e-9)  # course 90 deg = east
    assert known.satellites == 10
    unknown = codec.decode(
        wire(_mav.gps_raw_int_encode(0, 0, 0, 0, 0, 65535, 65535, 65535, 65535, 255)), None
    )
    assert unknown.eph_m is None and unknown.epv_m is None
    assert unknown.ground_speed_mps is None and unknown.course_deg is None
    assert unknown.satellites is None and unknown.v_ned_mps is None


def test_global_position_int_scalings_and_unknown_heading():
    rec = codec.decode(
        wire(
            _mav.global_position_int_encode(
                4_000, 473977420, 85455940, 500_250, 100_125, 150, -250, 75, 27_000
            )
        ),
        None,
    )
    assert rec.t_s == pytest.approx(4.0)
    assert (rec.lat_deg, rec.lon_deg) == pytest.approx((47.3977420, 8.5455940), abs=1e-9)
    assert (rec.alt_msl_m, rec.rel_alt_m) == pytest.approx((500.25, 100.125))
    assert rec.v_ned_mps == pytest.approx([1.5, -2.5, 0.75])
    assert rec.heading_deg == pytest.approx(270.0)
    no_hdg = codec.decode(wire(_mav.global_position_int_encode(0, 0, 0, 0, 0, 0, 0, 0, 65535)), 0)
    assert math.isnan(no_hdg.heading_deg)


def _sim_state(lat, lon, lat_int, lon_int):
    return _mav.sim_state_encode(
        1,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        lat,
        lon,
        584.5,
        0,
        0,
        3.0,
        -4.0,
        0.5,
        lat_int,
        lon_int,
    )


def test_sim_state_prefers_the_integer_position_when_sent():
    # ArduPilot sends lat/lon as float degE7 AND lat_int/lon_int: the integers are exact.
    rec = codec.decode(wire(_sim_state(-353621152.0, 1491668608.0, -353621160, 1491668600)), 7.5)
    assert (rec.lat_deg, rec.lon_deg) == pytest.approx((-35.3621160, 149.1668600), abs=1e-9)
    assert rec.alt_msl_m == pytest.approx(584.5) and rec.t_s == 7.5
    assert rec.v_ned_mps == pytest.approx([3.0, -4.0, 0.5])


def test_sim_state_without_the_integer_fields_reads_float_degrees():
    rec = codec.decode(wire(_sim_state(47.25, 8.5, 0, 0)), None)
    assert (rec.lat_deg, rec.lon_deg) == pytest.approx((47.25, 8.5))


def test_simstate_164_is_truth_with_position_only():
    rec = codec.decode(
        wire(_mav.simstate_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, -353621160, 1491668600)), 3.0
    )
    assert isinstance(rec, codec.TrueState) and rec.t_s == 3.0
    assert (rec.lat_deg, rec.lon_deg) == pytest.approx((-35.3621160, 149.1668600), abs=1e-9)
    assert math.isnan(rec.alt_msl_m) and np.all(np.isnan(rec.v_ned_mps))


@pytest.mark.parametrize(
    ("from_deg", "towards_ne"),
    [(0.0, (-1.0, 0.0)), (90.0, (0.0, -1.0)), (180.0, (1.0, 0.0)), (270.0, (0.0, 1.0))],
)
def test_wind_direction_is_where_it_comes_from(from_deg, towards_ne):
    rec = codec.decode(wire(_mav.wind_encode(from_deg, 3.0, 0.5)), 1.0)
    assert rec.wind_ned_mps[:2] == pytest.approx(3.0 * np.array(towards_ne), abs=1e-6)
    assert rec.wind_ned_mps[2] == pytest.approx(-0.5)  # speed_z up -> NED down negative


def test_heartbeat_ack_landed_status_text():
    hb = codec.decode(wire(_mav.heartbeat_encode(2, 3, 1 | 128, 4, 4, 3)), 2.0)
    assert hb.armed and hb.mode_name == "GUIDED" and hb.autopilot == 3
    assert not codec.decode(wire(_mav.heartbeat_encode(2, 3, 1, 9, 3, 3)), 2.0).armed
    assert codec.decode(wire(_mav.heartbeat_encode(2, 3, 1, 99, 3, 3)), 0).mode_name == "MODE99"
    ack = codec.decode(wire(_mav.command_ack_encode(400, 2)), None)
    assert (ack.command, ack.result_name) == (codec.Cmd.COMPONENT_ARM_DISARM, "DENIED")
    landed = codec.decode(wire(_mav.extended_sys_state_encode(0, 1)), 1.0)
    assert landed.on_ground
    assert not codec.decode(wire(_mav.extended_sys_state_encode(0, 2)), 1.0).on_ground
    text = codec.decode(wire(_mav.statustext_encode(4, b"PreArm: GPS not ready")), None)
    assert text.text == "PreArm: GPS not ready" and text.severity == 4


def test_sys_status_prearm_and_ekf_flags():
    pre = codec.MAV_SYS_STATUS_PREARM_CHECK
    ok = codec.decode(
        wire(_mav.sys_status_encode(pre | 1, pre | 1, pre | 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)), 1.0
    )
    failing = codec.decode(
        wire(_mav.sys_status_encode(pre, pre, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)), 1.0
    )
    silent = codec.decode(wire(_mav.sys_status_encode(1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)), 1)
    assert ok.prearm_ok and not failing.prearm_ok and silent.prearm_ok
    assert not silent.prearm_reported
    # 831: what ArduCopter SITL reports once its EKF uses GPS (measured); 0xA7: constant
    # position mode before GPS (attitude, velocities, vertical, CONST_POS_MODE).
    assert codec.decode(wire(_mav.ekf_status_report_encode(831, 0, 0, 0, 0, 0)), 1.0).uses_gps
    assert not codec.decode(wire(_mav.ekf_status_report_encode(0xA7, 0, 0, 0, 0, 0)), 1).uses_gps
    glitch = 831 | codec.EKF_GPS_GLITCHING
    assert not codec.decode(wire(_mav.ekf_status_report_encode(glitch, 0, 0, 0, 0, 0)), 1).uses_gps


def test_param_value_name_and_value():
    rec = codec.decode(wire(_mav.param_value_encode(b"WPNAV_ACCEL", 250.0, 9, 1200, 17)), None)
    assert (rec.name, rec.value, rec.index, rec.count) == ("WPNAV_ACCEL", 250.0, 17, 1200)
    full = codec.decode(wire(_mav.param_value_encode(b"ABCDEFGHIJKLMNOP", 1.0, 9, 1, 0)), None)
    assert full.name == "ABCDEFGHIJKLMNOP"  # 16 characters: no terminating NUL on the wire


def test_time_boot_ms_unwraps_across_the_uint32_wrap():
    wrap = 2**32
    before = (wrap - 100) * 1e-3
    assert codec.unwrap_boot_ms(wrap - 100, None) == pytest.approx(before)
    assert codec.unwrap_boot_ms(5, before) == pytest.approx((wrap + 5) * 1e-3)
    # a slightly late (reordered) message just before the wrap stays before it
    assert codec.unwrap_boot_ms(wrap - 200, (wrap + 5) * 1e-3) == pytest.approx((wrap - 200) * 1e-3)
    # a second wrap
    assert codec.unwrap_boot_ms(7, (2 * wrap - 3) * 1e-3) == pytest.approx((2 * wrap + 7) * 1e-3)
    # the unwrapped time reaches the record
    rec = codec.decode(
        wire(_mav.global_position_int_encode(5, 0, 0, 0, 0, 0, 0, 0, 0)),
        None,
        boot_s=codec.unwrap_boot_ms(5, before),
    )
    assert rec.t_s == pytest.approx((wrap + 5) * 1e-3)


def test_velocity_setpoint_fields_are_velocity_only_local_ned():
    f = codec.velocity_setpoint_fields(12.3456, (1.0, -2.0, 0.5))
    assert f["coordinate_frame"] == mav2.MAV_FRAME_LOCAL_NED
    assert f["type_mask"] == 3527  # MAVLINK.md: velocity only
    ignore = (
        mav2.POSITION_TARGET_TYPEMASK_X_IGNORE
        | mav2.POSITION_TARGET_TYPEMASK_Y_IGNORE
        | mav2.POSITION_TARGET_TYPEMASK_Z_IGNORE
        | mav2.POSITION_TARGET_TYPEMASK_AX_IGNORE
        | mav2.POSITION_TARGET_TYPEMASK_AY_IGNORE
        | mav2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | mav2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        | mav2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    )
    assert f["type_mask"] == ignore
    assert (f["vx"], f["vy"], f["vz"]) == (1.0, -2.0, 0.5)
    assert f["time_boot_ms"] == 12346
    assert codec.velocity_setpoint_fields(2**32 * 1e-3 + 1.0, (0, 0, 0))["time_boot_ms"] == 1000
