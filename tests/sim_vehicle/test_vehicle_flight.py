"""Flights over real UDP in lockstep: determinism, GUIDED setpoints, timeouts, failsafe, RTL."""

from __future__ import annotations

import math

import pytest
from sim_vehicle_harness import GUIDED, LAND, mavlink, running_vehicle

A = mavlink
ACCEPTED = A.MAV_RESULT_ACCEPTED
NOISY = (
    "--param",
    "SIM_WIND_TURB=1.0",
    "--param",
    "SIM_GUST_RATE=0.2",
    "--param",
    "SIM_WIND_SPD=4",
    "--param",
    "SIM_GPS1_DROP_P=0.05",
)


def _of(msgs, mtype):
    return [m for m in msgs if m.get_type() == mtype]


def takeoff(gcs, alt_m=10.0, seconds=6):
    gcs.heartbeat()
    assert gcs.command(A.MAV_CMD_DO_SET_MODE, 1, GUIDED)[0].result == ACCEPTED
    assert gcs.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == ACCEPTED
    assert gcs.command(A.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)[0].result == ACCEPTED
    msgs = []
    for _ in range(seconds):
        gcs.heartbeat()
        msgs += gcs.step(1.0)
    return msgs


def velocity(gcs, vn, ve, vd, *, frame=1, mask=3527, yaw=0.0, seconds=1.0):
    msgs = []
    for _ in range(int(round(seconds / 0.1))):
        gcs.mav.set_position_target_local_ned_send(
            0, 1, 1, frame, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, yaw, 0
        )
        msgs += gcs.step(0.1)
    gcs.heartbeat()
    return msgs


def scripted_flight(*extra):
    with running_vehicle("--seed", "11", *NOISY, *extra) as (_, gcs):
        msgs = takeoff(gcs, 8.0, 4)
        msgs += velocity(gcs, 3.0, -2.0, 0.0, seconds=3.0)
        gcs.command(A.MAV_CMD_NAV_LAND)
        for _ in range(3):
            gcs.heartbeat()
            msgs += gcs.step(1.0)
        return [(m.get_type(), bytes(m.get_payload())) for m in msgs]


def test_same_seed_same_commands_bit_identical_telemetry():
    a, b = scripted_flight(), scripted_flight()
    assert len(a) > 500
    assert a == b
    c = scripted_flight("--seed", "12")
    assert [t for t, _ in c] != [] and a != c


def test_guided_setpoints_timeout_body_frame_and_rejection():
    with running_vehicle() as (_, gcs):
        # Setpoints are ignored on the ground (ArduCopter: take off first).
        gcs.heartbeat()
        gcs.command(A.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        gcs.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        msgs = velocity(gcs, 0.0, 0.0, -2.0, seconds=1.0)
        assert _of(msgs, "SIM_STATE")[-1].alt == pytest.approx(584.0)
        assert gcs.command(A.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)[0].result == ACCEPTED
        for _ in range(6):
            gcs.heartbeat()
            gcs.step(1.0)
        # Body frame (8) with yaw 90 deg (MAVSDK-style mask 2503 sets the yaw): forward = east.
        msgs = velocity(gcs, 0.0, 0.0, 0.0, mask=2503, yaw=math.pi / 2, seconds=3.0)
        assert abs(_of(msgs, "ATTITUDE")[-1].yaw - math.pi / 2) < 0.02
        msgs = velocity(gcs, 4.0, 0.0, 0.0, frame=8, seconds=4.0)
        s = _of(msgs, "SIM_STATE")[-1]
        assert s.ve == pytest.approx(2.0 * 4.0 / 2.3, abs=0.05) and abs(s.vn) < 0.05
        echo = _of(msgs, "POSITION_TARGET_LOCAL_NED")[-1]
        assert echo.vy == pytest.approx(4.0, abs=1e-3) and abs(echo.vx) < 0.05  # actual yaw
        assert echo.type_mask & 0b111 == 0b111 and echo.coordinate_frame == 1
        # GUID_TIMEOUT (3 s): no new setpoint -> stop and hold, still GUIDED.
        msgs = []
        for _ in range(5):
            gcs.heartbeat()
            msgs += gcs.step(1.0)
        s = _of(msgs, "SIM_STATE")
        assert s[20].ve > 1.0  # still going 2 s after the last setpoint
        assert abs(s[-1].ve) < 0.1 and _of(msgs, "HEARTBEAT")[-1].custom_mode == GUIDED
        # NaN or absurd velocity: rejected with a STATUSTEXT, stop and hold.
        velocity(gcs, 5.0, 0.0, 0.0, seconds=2.0)
        start = len(gcs.received)
        msgs = velocity(gcs, math.nan, 0.0, 0.0, seconds=0.1)
        msgs += velocity(gcs, 2000.0, 0.0, 0.0, seconds=2.0)
        texts = [m.text for m in _of(gcs.received[start:], "STATUSTEXT")]
        assert any("rejected" in t for t in texts), texts
        assert abs(_of(msgs, "SIM_STATE")[-1].vn) < 0.2
        # Over-limit velocities are clamped (SIM_VEL_MAX = 30 m/s).
        msgs = velocity(gcs, 100.0, 0.0, 0.0, seconds=0.5)
        assert _of(msgs, "POSITION_TARGET_LOCAL_NED")[-1].vx == pytest.approx(100.0)  # echo
        s = _of(msgs, "SIM_STATE")[-1]
        assert s.vn < 30.0 * 2.0 / 2.3 + 0.1


def test_position_target_and_rtl_land_disarm():
    with running_vehicle("--param", "RTL_ALT_M=15") as (_, gcs):
        takeoff(gcs, 10.0, 5)
        # Position-only target 30 m north of home (frame 1, mask 0xDF8), no timeout.
        msgs = []
        for _ in range(12):
            gcs.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 0xDF8, 30, 0, -12, 0, 0, 0, 0, 0, 0, 0, 0
            )
            gcs.heartbeat()
            msgs += gcs.step(1.0)
        lpn = _of(msgs, "LOCAL_POSITION_NED")[-1]
        assert abs(lpn.x - 30.0) < 4.0 and abs(lpn.z + 12.0) < 4.0  # noisy GPS fix
        ack, _ = gcs.command(A.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert ack.result == ACCEPTED
        msgs = []
        for _ in range(60):
            gcs.heartbeat()
            msgs += gcs.step(1.0)
        sims = _of(msgs, "SIM_STATE")
        assert max(s.alt for s in sims) == pytest.approx(584.0 + 15.0, abs=0.6)
        hb = _of(msgs, "HEARTBEAT")[-1]
        assert hb.custom_mode == 6 and not hb.base_mode & 128  # RTL, landed and disarmed
        ess = _of(msgs, "EXTENDED_SYS_STATE")
        assert ess[-1].landed_state == A.MAV_LANDED_STATE_ON_GROUND
        assert A.MAV_LANDED_STATE_LANDING in {m.landed_state for m in ess}


def test_gcs_loss_failsafe_lands():
    with running_vehicle() as (_, gcs):
        takeoff(gcs, 10.0, 5)
        msgs = []
        for _ in range(7):  # no heartbeats from now on
            msgs += gcs.step(1.0)
        texts = [m.text for m in _of(msgs, "STATUSTEXT")]
        assert any("GCS Failsafe" in t for t in texts), texts
        hb = _of(msgs, "HEARTBEAT")[-1]
        assert hb.custom_mode == LAND and hb.system_status == A.MAV_STATE_CRITICAL
        heartbeats = _of(msgs, "HEARTBEAT")
        assert heartbeats[3].custom_mode == GUIDED  # 4 s < FS_GCS_TIMEOUT = 5 s


def test_auto_disarm_after_disarm_delay_and_force_disarm():
    with running_vehicle("--param", "DISARM_DELAY=2") as (_, gcs):
        gcs.heartbeat()
        gcs.command(A.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        gcs.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        msgs = gcs.step(1.0)
        assert _of(msgs, "HEARTBEAT")[-1].base_mode & 128
        gcs.heartbeat()
        msgs = gcs.step(0.9)
        assert _of(msgs, "HEARTBEAT") == [] or _of(msgs, "HEARTBEAT")[-1].base_mode & 128
        msgs = gcs.step(0.2)  # 2 s after arming on the ground
        texts = [m.text for m in _of(msgs, "STATUSTEXT")]
        assert any("disarm" in t.lower() for t in texts), texts
        msgs = gcs.step(1.0)
        assert not _of(msgs, "HEARTBEAT")[-1].base_mode & 128
        takeoff(gcs, 10.0, 3)
        ack, _ = gcs.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # normal disarm in the air
        assert ack.result == A.MAV_RESULT_FAILED
        ack, _ = gcs.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # forced: falls
        assert ack.result == ACCEPTED
        msgs = gcs.step(1.0)
        assert _of(msgs, "SIM_STATE")[-1].vd > 5.0


def test_ground_station_dies_in_lockstep_vehicle_lands_by_itself():
    import time

    args = ("--lockstep-timeout", "0.3", "--param", "FS_GCS_TIMEOUT=2", "--param", "LAND_SPEED=200")
    with running_vehicle(*args) as (_, gcs):
        takeoff(gcs, 5.0, 3)
        t0 = time.monotonic()  # from now on: no SIM_STEP, no HEARTBEAT (a crashed GCS)
        hb = gcs.wait(
            "HEARTBEAT", 20.0, cond=lambda m: m.custom_mode == LAND and not m.base_mode & 128
        )
        assert hb is not None, "the vehicle did not land and disarm by itself"
        texts = [m.text for m in _of(gcs.received, "STATUSTEXT")]
        assert any("realtime" in t for t in texts) and any("GCS Failsafe" in t for t in texts)
        assert time.monotonic() - t0 < 15.0
