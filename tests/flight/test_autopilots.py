"""The autopilot layer: PX4's mode encodings and names, its truth link, its limits check, and the
choice of the autopilot object from the heartbeat."""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")
import numpy as np
import pytest
from fakes import FRAME, FakeClock, FakeLink, ListSink
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from groundstation.adapters import GpsPassthrough
from groundstation.flight import FlightConfig, FlightLog, Pacing, Session, limits
from groundstation.flight.autopilots.ardupilot import ARDUPILOT
from groundstation.flight.autopilots.modes import mode_name
from groundstation.flight.autopilots.px4 import PX4
from groundstation.flight.autopilots.select import for_autopilot
from groundstation.flight.limits import Envelope
from groundstation.link import codec, px4


def _hb(autopilot: int, custom_mode: int) -> codec.Heartbeat:
    return codec.Heartbeat(
        t_s=None,
        armed=False,
        custom_mode=custom_mode,
        base_mode=0x1D,
        system_status=3,
        autopilot=autopilot,
        vehicle_type=2,
    )


def test_px4_custom_modes_as_the_heartbeat_carries_them():
    # observed on PX4 SITL (../shared/px4-sitl/README.md, item 4): boots in 0x03040000 (AUTO
    # main 4, LOITER sub 3), OFFBOARD is 0x00060000; main << 16 | sub << 24
    assert px4.custom_mode("LOITER") == 0x03040000
    assert px4.custom_mode("OFFBOARD") == 0x00060000
    assert px4.custom_mode("LAND") == 4 << 16 | 6 << 24
    assert px4.custom_mode("TAKEOFF") == 4 << 16 | 2 << 24
    for name in ("LOITER", "OFFBOARD", "LAND", "TAKEOFF", "POSCTL", "RTL", "MISSION"):
        assert px4.mode_name(px4.custom_mode(name)) == name
    assert px4.mode_numbers("OFFBOARD") == (6, 0)
    assert px4.mode_numbers("LOITER") == (4, 3)


def test_mode_names_follow_the_heartbeats_autopilot():
    p4 = mavlink2.MAV_AUTOPILOT_PX4
    ap = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mode_name(_hb(p4, 0x03040000)) == "LOITER"
    assert mode_name(_hb(p4, 0x00060000)) == "OFFBOARD"
    assert mode_name(_hb(ap, mavlink2.COPTER_MODE_GUIDED)) == "GUIDED"
    # the same number means different modes: ArduCopter's 6 is RTL
    assert mode_name(_hb(ap, 6)) == "RTL"


def test_the_autopilot_object_is_chosen_from_the_heartbeat():
    assert for_autopilot(mavlink2.MAV_AUTOPILOT_PX4) is PX4
    assert for_autopilot(mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA) is ARDUPILOT
    assert for_autopilot(mavlink2.MAV_AUTOPILOT_GENERIC) is ARDUPILOT
    assert PX4.flight_mode == "OFFBOARD" and ARDUPILOT.flight_mode == "GUIDED"
    assert "MPC_XY_VEL_MAX" in PX4.limits.read and "WPNAV_ACCEL" in ARDUPILOT.limits.read


def _hil_state(lat_deg, lon_deg, alt_m, v_ned_mps) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)
    msg = mavlink2.MAVLink_hil_state_quaternion_message(
        0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        round(lat_deg * 1e7),
        round(lon_deg * 1e7),
        round(alt_m * 1e3),
        *(round(v * 100) for v in v_ned_mps),
        0,
        0,
        0,
        0,
        0,
    )
    return msg.pack(mav)


def test_truth_listener_decodes_sih_hil_state_quaternion_over_real_udp():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    listener = px4.TruthListener(port)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(
                _hil_state(47.397742, 8.545594, 509.4, (4.4, -1.25, 0.3)), ("127.0.0.1", port)
            )
            tx.sendto(b"\xfd\x01junk", ("127.0.0.1", port))  # not MAVLink: ignored
        recs: list = []
        end = time.monotonic() + 2.0
        while not recs and time.monotonic() < end:
            recs = listener.poll()
            time.sleep(0.01)
    finally:
        listener.close()
    (rec,) = recs
    assert isinstance(rec, codec.TrueState)
    assert rec.lat_deg == pytest.approx(47.397742, abs=1e-7)
    assert rec.lon_deg == pytest.approx(8.545594, abs=1e-7)
    assert rec.alt_msl_m == pytest.approx(509.4, abs=1e-3)
    np.testing.assert_allclose(rec.v_ned_mps, [4.4, -1.25, 0.3], atol=1e-9)
    assert px4.truth_port(2) == 19411  # instance 1 (MAV_SYS_ID 2)


STOCK = {
    "MPC_XY_VEL_MAX": 12.0,
    "MPC_TILTMAX_AIR": 45.0,
    "MPC_Z_VEL_MAX_UP": 3.0,
    "COM_OF_LOSS_T": 10.0,
    "MPC_Z_V_AUTO_DN": 1.5,
    "MPC_LAND_SPEED": 0.7,
}


def _env(accel=4.0, speed=10.0, climb=2.5, dt=0.1) -> Envelope:
    return Envelope(
        accel_mps2=("vehicle.accel_max_mps2", accel),
        climb_mps=("vehicle.climb_mps", climb),
        dt_s=("control.dt_s", dt),
        speed_mps=("vehicle.command_limit_mps", speed),
    )


def test_px4_limits_pass_the_mission_and_refuse_each_excess_in_one_line():
    assert limits.refusals(_env(), STOCK, limits.PX4) == []
    g_tan45 = 9.80665 * math.tan(math.radians(45.0))  # 9.80665 (to rounding)
    assert limits.refusals(_env(accel=g_tan45 - 1e-6), STOCK, limits.PX4) == []
    (line,) = limits.refusals(_env(accel=10.0), STOCK, limits.PX4)
    assert line.startswith("vehicle.accel_max_mps2 = 10: above g tan(MPC_TILTMAX_AIR) = 9.81")
    (line,) = limits.refusals(_env(speed=15.0), STOCK, limits.PX4)
    assert line == (
        "vehicle.command_limit_mps = 15: above the vehicle's MPC_XY_VEL_MAX = 12 m/s; lower it "
        "or set autopilot_params.MPC_XY_VEL_MAX"
    )
    assert limits.refusals(_env(speed=12.0), STOCK, limits.PX4) == []
    (line,) = limits.refusals(_env(climb=3.5), STOCK, limits.PX4)
    assert "MPC_Z_VEL_MAX_UP = 3 m/s" in line
    (line,) = limits.refusals(_env(dt=4.0), STOCK, limits.PX4)
    assert "COM_OF_LOSS_T = 10 s" in line
    assert (
        limits.refusals(_env(accel=20.0, speed=20.0, climb=9.0, dt=5.0), {}, limits.PX4) == []
    )  # unread
    assert (
        len(limits.refusals(_env(accel=20.0, speed=20.0, climb=9.0, dt=5.0), STOCK, limits.PX4))
        == 4
    )


def test_px4_touchdown_timeout_from_its_landing_speeds():
    # 20 m: 10 m at MPC_Z_V_AUTO_DN 1.5 m/s + 10 m at MPC_LAND_SPEED 0.7 m/s, doubled, + 30 s
    expected = 2.0 * (10.0 / 1.5 + 10.0 / 0.7) + 30.0
    assert limits.touchdown_timeout_s(20.0, STOCK, limits.PX4) == pytest.approx(expected)
    # measured: 25-26 s from 20 m to "Landing detected" (../shared/px4-sitl/README.md, item 10)
    assert limits.touchdown_timeout_s(20.0, STOCK, limits.PX4) > 26.0


def test_the_setpoint_stream_repeats_the_last_setpoint_through_waits_until_stopped():
    clock = FakeClock()
    link = FakeLink(clock)
    s = Session(
        link,
        FlightConfig(pacing=Pacing.REALTIME),
        FRAME,
        ListSink(),
        GpsPassthrough(),
        FlightLog(),
        clock=clock,
    )

    def velocities() -> list:
        return [a for k, a in link.sent if k == "velocity"]

    def wait(wall_s: float) -> None:  # a wait of the session: 10 ms pumps of wall time
        for _ in range(round(wall_s / 0.01)):
            clock.t += 0.01
            s.pump(0.0)

    wait(1.0)
    assert velocities() == []  # no stream before it is started
    s.start_setpoint_stream()
    wait(1.0)
    first = velocities()
    # every 0.1 s of wall time at least (the vehicle's clock does not move here): 10 in 1 s,
    # zero velocity before any setpoint of the loop's
    assert 9 <= len(first) <= 11, len(first)
    assert all(v[1] == (0.0, 0.0, 0.0) for v in first)
    s.send_setpoint(s.t_s, (3.0, -1.0, 0.5))  # the loop's
    n = len(velocities())
    wait(0.05)
    assert len(velocities()) == n  # fresh: nothing repeated yet
    wait(1.0)
    repeated = velocities()[n:]
    assert 9 <= len(repeated) <= 11 and all(v[1] == (3.0, -1.0, 0.5) for v in repeated)
    s.stop_setpoint_stream()
    n = len(velocities())
    wait(1.0)
    assert len(velocities()) == n


def test_px4_disarmed_before_the_climb_is_known_from_its_text_or_a_later_heartbeat():
    from groundstation.flight.autopilots.px4 import HEARTBEAT_AFTER_S, disarmed_on_the_ground

    def hb(t_s, armed):
        return dataclasses.replace(_hb(px4.MAV_AUTOPILOT_PX4, 0x03040000), t_s=t_s, armed=armed)

    told_s = 100.0
    later = told_s + HEARTBEAT_AFTER_S
    # PX4's text (observed: "Disarmed by auto preflight disarming\t") is enough
    assert disarmed_on_the_ground(["Disarmed by auto preflight disarming\t"], None, told_s)
    # without it: a heartbeat late enough after the take-off that says disarmed
    assert disarmed_on_the_ground([], hb(later, False), told_s)
    # not one sent before PX4 could have said armed, nor an armed one, nor one with no time
    assert not disarmed_on_the_ground([], hb(later - 0.1, False), told_s)
    assert not disarmed_on_the_ground([], hb(later + 5.0, True), told_s)
    assert not disarmed_on_the_ground([], hb(None, False), told_s)
    assert not disarmed_on_the_ground(["Armed by external command"], None, told_s)
