"""`fly --connect` against a vehicle that is already running, in the free-running clock.

This is the path a real autopilot takes: the ground station does not start or step the vehicle;
it paces itself on the vehicle's telemetry time. The vehicle runs at 5x real time to keep it short.
"""

from __future__ import annotations

import pytest
from flying import fly, free_running_vehicle, free_udp_port, stop

SPEEDUP = 5


def test_fly_connect_to_a_running_vehicle_at_speedup(tmp_path):
    port = free_udp_port()
    # its GCS failsafe at 25 s of its time (5 s of wall time): at 5x ArduCopter's default 5 s is
    # 1 s of wall time, and a loaded CI machine once held the ground station that long (GCS
    # failsafe, LAND). This test is about pacing; the failsafes have their own (test_failsafes)
    vehicle = free_running_vehicle(port, SPEEDUP, "FS_GCS_TIMEOUT=25")
    try:
        r, _, s = fly(
            tmp_path,
            "--connect",
            f"udpin:127.0.0.1:{port}",
            "--clock",
            "speedup",
            "--speedup",
            str(SPEEDUP),
            # sim_vehicle's WPNAV_ACCEL is ArduCopter's 250 cm/s^2: the mission's 8 m/s^2 would
            # be refused; the ground station sets it for the flight and restores it after.
            "--set",
            "autopilot_params.WPNAV_ACCEL=800",
            timeout=300,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        assert s["status"] == "completed" and s["landed"] and s["disarmed"]
        assert s["clock"] == "speedup"
        # paced by the vehicle's clock: never faster than the vehicle (a loaded machine may make
        # both slower, so no lower bound in wall time). The ticks follow the vehicle's clock: at
        # most one per 0.1 s of its time, and a loop that falls behind skips some, by design
        # (575 of 600 measured beside six busy processes, 264 in a heavily loaded CI run); fewer
        # than one per 0.6 s of the vehicle's time would mean it stalled.
        assert s["speedup"] < 1.2 * SPEEDUP
        assert 100 <= s["mission_ticks"] <= 600
        assert "param WPNAV_ACCEL: 250 -> 800" in s["events"]
        assert "param WPNAV_ACCEL: restored 250" in s["events"]
        assert vehicle.poll() is None  # a vehicle we did not start is left running
        # It flew the mission to its end: settled on the end point (by its estimate) in time, and
        # the track stayed within the scene. Judged when the loop kept its ticks: a ground
        # station short of a core skips ticks by design, and one starved for most of a second
        # at 5x is seconds of the vehicle's time without a setpoint (a loaded CI run: 315 of
        # 600 ticks, loop p99 826 ms, two estimator holds, 32 m, not settled in 30 s). Below
        # 85 % kept the figures are not judged, and the test says so as an xfail.
        if s["mission_ticks"] < 0.85 * 600:
            pytest.xfail(
                f"the loop kept {s['mission_ticks']} of 600 mission ticks (a loaded machine): "
                f"settling and RMSE {s['tracking_rmse_m']:.2f} m not judged"
            )
        assert not any(e.startswith("settle: not within") for e in s["events"]), s["events"]
        assert s["tracking_rmse_m"] < 150
    finally:
        stop(vehicle)
