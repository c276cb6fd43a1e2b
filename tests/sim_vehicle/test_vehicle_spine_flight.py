"""Milestone-1 end-to-end: take off, fly a velocity, land and auto-disarm in lockstep over UDP."""

from __future__ import annotations

import math

from sim_vehicle_harness import GUIDED, mavlink, running_vehicle

RAD_TO_DEG = 180.0 / math.pi


def _of(msgs, mtype):
    return [m for m in msgs if m.get_type() == mtype]


def test_takeoff_velocity_land_lockstep():
    with running_vehicle("--seed", "3") as (proc, gcs):
        gcs.heartbeat()
        ack, _ = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        ack, _ = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        ack, _ = gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        msgs = []
        for _ in range(8):  # 8 s of sim time: climb to 10 m at <= 5 m/s
            gcs.heartbeat()
            msgs += gcs.step(1.0)
        sims = _of(msgs, "SIM_STATE")
        assert len(sims) == 80  # 10 Hz of sim time, all emitted before the ACKs
        assert abs(sims[-1].alt - (584.0 + 10.0)) < 0.5
        hbs = _of(msgs, "HEARTBEAT")
        assert hbs[-1].custom_mode == GUIDED and hbs[-1].base_mode & 128
        # Fly north at 5 m/s for 10 s, streaming setpoints at 10 Hz.
        lat0 = sims[-1].lat
        msgs = []
        for _ in range(100):
            gcs.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 3527, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0
            )
            msgs += gcs.step(0.1)
            if len(msgs) % 50 == 0:
                gcs.heartbeat()
        sim = _of(msgs, "SIM_STATE")[-1]
        # Steady state of the P velocity loop against drag, no wind: Kp v_cmd / (Kp + k_drag).
        v_expected = 2.0 * 5.0 / (2.0 + 0.3)
        assert abs(sim.vn - v_expected) < 0.01 and abs(sim.ve) < 0.01
        north_m = (sim.lat - lat0) * math.pi / 180.0 * 6.3567e6
        assert v_expected * 10.0 - 3.0 < north_m < v_expected * 10.0
        lpn = _of(msgs, "LOCAL_POSITION_NED")
        assert len(lpn) == 100
        times = [m.time_boot_ms for m in lpn]
        assert times == sorted(times) and times[1] - times[0] == 100
        # Land: descend at 3 m/s then 0.5 m/s below 10 m... here already at 10 m.
        ack, _ = gcs.command(mavlink.MAV_CMD_NAV_LAND)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        msgs = []
        for _ in range(30):
            gcs.heartbeat()
            msgs += gcs.step(1.0)
        ess = _of(msgs, "EXTENDED_SYS_STATE")
        assert ess[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        hb = _of(msgs, "HEARTBEAT")[-1]
        assert hb.custom_mode == 9 and not hb.base_mode & 128  # LAND, disarmed
        texts = [m.text for m in _of(msgs, "STATUSTEXT")]
        assert any("isarm" in t for t in texts)
        proc.terminate()
        assert proc.wait(5) == 0
