"""Hostile or broken telemetry: counted by reason and ignored, never reaching the flight.

Each case is a real pymavlink-built frame sent over a real UDP socket on loopback to a
MavlinkLink (the path every sample takes: datagram -> parse -> vehicle filter -> codec.decode ->
sanity), followed by a genuine frame that must still come through. The pure rules are checked
on their own below, including the codec's own NaN markers that must pass.
"""

from __future__ import annotations

import math
import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from groundstation.link import codec, sanity
from groundstation.link.mavlink_link import (
    FOREIGN_SOURCE,
    MAX_DATAGRAM_BYTES,
    OVERSIZED_DATAGRAM,
    TRUNCATED_DATAGRAM,
    MavlinkLink,
)

LAT, LON = 30.0, 100.0  # degrees; any plausible place


def _sim_state(v, lat=LAT, lon=LON, alt=100.0, vn=0.0):
    return v.mav.sim_state_encode(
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
        lat=lat,
        lon=lon,
        alt=alt,
        std_dev_horz=0,
        std_dev_vert=0,
        vn=vn,
        ve=0,
        vd=0,
    )


class Vehicle:
    """A pymavlink 'vehicle' (system 1) with its own UDP socket."""

    def __init__(self, port: int, sysid: int = 1):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", port)
        self.mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)

    def send(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(buf, self.dest)
        return buf

    def raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def heartbeat(self):
        return self.send(self.mav.heartbeat_encode(2, 3, 1, 0, 3))

    def gpi(self, t_ms=1000, lat=LAT, lon=LON, alt_mm=100_000, vx=0):
        e = self.mav.global_position_int_encode
        return self.send(e(t_ms, int(lat * 1e7), int(lon * 1e7), alt_mm, 50_000, vx, 0, 0, 0))

    def close(self):
        self.sock.close()


@pytest.fixture
def link_and_vehicle():
    link = MavlinkLink("udpin:127.0.0.1:0")
    v = Vehicle(link.local_port)
    v.heartbeat()
    v.gpi(1000)
    recs = _poll(link, 2)
    assert [type(r).__name__ for r in recs] == ["Heartbeat", "GlobalPosition"]
    yield link, v
    v.close()
    link.close()


def _poll(link, n, timeout_s=2.0):
    out, deadline = [], time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out += link.poll(0.05)
    return out


def _only_genuine_after(link, v, reason, t_ms=1100):
    """After the hostile frame(s): a genuine GLOBAL_POSITION_INT still comes through, alone, and
    exactly one drop was counted under ``reason``."""
    v.gpi(t_ms)
    recs = _poll(link, 1)
    time.sleep(0.05)
    recs += link.poll(0.0)
    assert len(recs) == 1 and isinstance(recs[0], codec.GlobalPosition), recs
    assert recs[0].t_s == pytest.approx(t_ms * 1e-3) and recs[0].lat_deg == pytest.approx(LAT)
    assert dict(link.stats.dropped) == {reason: 1}, link.stats.dropped


def test_nan_local_position(link_and_vehicle):
    link, v = link_and_vehicle
    v.send(v.mav.local_position_ned_encode(1050, math.nan, 0, 0, 0, 0, 0))
    _only_genuine_after(link, v, sanity.NON_FINITE)


def test_infinite_velocity_in_sim_state(link_and_vehicle):
    link, v = link_and_vehicle
    v.send(_sim_state(v, vn=math.inf))
    _only_genuine_after(link, v, sanity.NON_FINITE)


def test_latitude_900_deg(link_and_vehicle):
    link, v = link_and_vehicle
    v.send(_sim_state(v, lat=900.0))  # float degrees: 900 is representable
    _only_genuine_after(link, v, sanity.LATITUDE)


def test_latitude_out_of_range_in_gps_raw_int(link_and_vehicle):
    link, v = link_and_vehicle  # int32 degE7 holds up to 214.7 deg
    v.send(
        v.mav.gps_raw_int_encode(1_050_000, 3, 2_000_000_000, int(LON * 1e7), 0, 100, 100, 0, 0, 10)
    )
    _only_genuine_after(link, v, sanity.LATITUDE)


def test_altitude_1e9_m(link_and_vehicle):
    link, v = link_and_vehicle
    v.send(_sim_state(v, alt=1e9))
    _only_genuine_after(link, v, sanity.ALTITUDE)


def test_altitude_beyond_any_vehicle_in_global_position_int(link_and_vehicle):
    link, v = link_and_vehicle
    v.gpi(1050, alt_mm=2_000_000_000)  # 2000 km
    _only_genuine_after(link, v, sanity.ALTITUDE)


def test_time_going_backwards(link_and_vehicle):
    link, v = link_and_vehicle
    time.sleep(0.2)  # 99 s of vehicle time in 0.2 s of wall time: within 1000x
    v.gpi(100_000)
    assert len(_poll(link, 1)) == 1
    v.gpi(50_000)  # 50 s back: not a wrap (the wrap is 2^32 ms), not reordering (1 s)
    _only_genuine_after(link, v, sanity.TIME_BACKWARDS, t_ms=100_100)
    assert link.latest_t_s == pytest.approx(100.1)


def test_small_reordering_passes_and_does_not_move_the_clock_back(link_and_vehicle):
    link, v = link_and_vehicle
    v.gpi(2000)
    v.gpi(1500)  # a reordered datagram 0.5 s older: kept, the clock stays at 2.0 s
    recs = _poll(link, 2)
    assert [r.t_s for r in recs] == pytest.approx([2.0, 1.5])
    assert link.latest_t_s == pytest.approx(2.0) and not link.stats.dropped


def test_time_jumping_far_ahead_cannot_make_genuine_messages_old(link_and_vehicle):
    link, v = link_and_vehicle
    v.gpi(4_000_000_000)  # 46 days ahead, a moment after 1 s of vehicle time
    _only_genuine_after(link, v, sanity.TIME_JUMP)


def test_gps_fix_stamped_far_from_the_vehicle_clock(link_and_vehicle):
    link, v = link_and_vehicle
    v.send(
        v.mav.gps_raw_int_encode(
            900_000_000, 3, int(LAT * 1e7), int(LON * 1e7), 100_000, 100, 100, 0, 0, 10
        )
    )  # 900 s vs 1 s
    _only_genuine_after(link, v, sanity.GPS_TIME)


def test_a_second_source_claiming_the_vehicles_id(link_and_vehicle):
    link, v = link_and_vehicle
    impostor = Vehicle(link.local_port, sysid=1)
    try:
        impostor.gpi(1050, lat=LAT + 1.0)  # plausible, but from another address
    finally:
        impostor.close()
    _only_genuine_after(link, v, FOREIGN_SOURCE)
    assert link.vehicle_addr == v.sock.getsockname()


def test_truncated_datagram_is_not_spliced_with_the_next(link_and_vehicle):
    link, v = link_and_vehicle
    frame = v.mav.global_position_int_encode(1050, 0, 0, 0, 0, 0, 0, 0, 0).pack(v.mav)
    v.raw(frame[: len(frame) // 2])
    _only_genuine_after(link, v, TRUNCATED_DATAGRAM)


def test_oversized_datagram(link_and_vehicle):
    link, v = link_and_vehicle
    frame = v.mav.global_position_int_encode(1050, 0, 0, 0, 0, 0, 0, 0, 0).pack(v.mav)
    v.raw(frame * (MAX_DATAGRAM_BYTES // len(frame) + 1))
    _only_genuine_after(link, v, OVERSIZED_DATAGRAM)


def test_several_frames_in_one_datagram_all_decode(link_and_vehicle):
    """Not every multi-frame datagram is oversized: ArduPilot packs frames into one datagram."""
    link, v = link_and_vehicle
    e = v.mav.global_position_int_encode
    buf = b"".join(
        e(1100 + i, int(LAT * 1e7), int(LON * 1e7), 0, 0, 0, 0, 0, 0).pack(v.mav) for i in range(5)
    )
    v.raw(buf)
    assert len(_poll(link, 5)) == 5 and not link.stats.dropped


# ------------------------------------------------------------------------ the pure rules
def _gpi(**kw):
    base = dict(
        t_s=1.0,
        lat_deg=LAT,
        lon_deg=LON,
        alt_msl_m=100.0,
        rel_alt_m=50.0,
        v_ned_mps=np.zeros(3),
        heading_deg=math.nan,
    )
    return codec.GlobalPosition(**{**base, **kw})


@pytest.mark.parametrize(
    "kw, reason",
    [
        ({}, None),  # NaN heading: the codec's "unknown" (hdg 65535)
        ({"lat_deg": 90.0}, None),
        ({"lat_deg": 90.0001}, sanity.LATITUDE),
        ({"lon_deg": -180.5}, sanity.LONGITUDE),
        ({"alt_msl_m": sanity.ALT_MAX_M + 1}, sanity.ALTITUDE),
        ({"alt_msl_m": -430.0}, None),
        ({"alt_msl_m": math.nan}, sanity.NON_FINITE),
        ({"rel_alt_m": math.inf}, sanity.NON_FINITE),
        ({"v_ned_mps": np.array([0.0, sanity.MAX_SPEED_MPS + 1, 0])}, sanity.SPEED),
        ({"v_ned_mps": np.array([0.0, -math.inf, 0])}, sanity.NON_FINITE),
        ({"t_s": math.nan}, sanity.NON_FINITE),
        ({"t_s": -1.0}, sanity.NON_FINITE),
        ({"heading_deg": math.inf}, sanity.NON_FINITE),
    ],
)
def test_global_position_rules(kw, reason):
    assert sanity.implausible(_gpi(**kw)) == reason


def test_simstate_nan_altitude_and_velocity_pass_but_not_infinities():
    ok = codec.TrueState(
        t_s=1.0, lat_deg=LAT, lon_deg=LON, alt_msl_m=math.nan, v_ned_mps=np.full(3, math.nan)
    )
    assert sanity.implausible(ok) is None  # ArduPilot's SIMSTATE has neither
    bad = codec.TrueState(
        t_s=1.0, lat_deg=LAT, lon_deg=LON, alt_msl_m=math.inf, v_ned_mps=np.zeros(3)
    )
    assert sanity.implausible(bad) == sanity.NON_FINITE
    assert (
        sanity.implausible(
            codec.TrueState(
                t_s=1.0,
                lat_deg=LAT,
                lon_deg=LON,
                alt_msl_m=1.0,
                v_ned_mps=np.array([0, math.nan, 0]),
            )
        )
        == sanity.NON_FINITE
    )


def test_other_records():
    fix = codec.GpsFix(
        t_s=1.0,
        fix_type=3,
        lat_deg=LAT,
        lon_deg=LON,
        alt_msl_m=100.0,
        eph_m=None,
        epv_m=None,
        ground_speed_mps=None,
        course_deg=None,
        satellites=None,
    )
    assert sanity.implausible(fix) is None
    assert sanity.gps_time_implausible(fix, latest_t_s=1.0) is None
    assert sanity.gps_time_implausible(fix, latest_t_s=1.0 + sanity.GPS_TIME_BEHIND_S + 0.1)
    assert sanity.gps_time_implausible(fix, latest_t_s=None) is None
    lp = codec.LocalPosition(
        t_s=1.0, p_ned_m=np.array([sanity.MAX_LOCAL_M * 2, 0, 0]), v_ned_mps=np.zeros(3)
    )
    assert sanity.implausible(lp) == sanity.POSITION
    wind = codec.TrueWind(t_s=1.0, wind_ned_mps=np.array([sanity.MAX_WIND_MPS + 1, 0, 0]))
    assert sanity.implausible(wind) == sanity.WIND
    assert sanity.implausible(codec.Home(lat_deg=900.0, lon_deg=0, alt_msl_m=0)) == sanity.LATITUDE
    assert (
        sanity.implausible(codec.ParamValue(name="X", value=math.nan, index=0, count=1))
        == sanity.NON_FINITE
    )
    assert sanity.implausible(codec.StatusText(severity=6, text="hello")) is None


def test_boot_time_rules_at_their_boundaries():
    f = sanity.boot_time_implausible
    tol = sanity.TIME_BACK_TOLERANCE_S
    assert f(10.0 - tol, 10.0, 0.0) is None
    assert f(10.0 - tol - 0.001, 10.0, 0.0) == sanity.TIME_BACKWARDS
    slack = sanity.TIME_JUMP_SLACK_S
    assert f(10.0 + slack, 10.0, 0.0) is None
    assert f(10.0 + slack + 0.001, 10.0, 0.0) == sanity.TIME_JUMP
    # a vehicle at 1000x for 2 wall seconds may be 2000 s ahead
    assert f(10.0 + 2000.0, 10.0, 2.0) is None
    assert f(1e9, None, 0.0) is None  # the first time heard sets the clock
