"""`fly --connect` through MAVProxy to a sim-vehicle whose own link loses 10 % of its datagrams
both ways and delays them 50 ms: the parameter exchange (PARAM_REQUEST_READ, PARAM_SET read
back, restored), every COMMAND_LONG and the stream requests get through by their retries and
waits that follow the round trips seen; the loss MAVProxy passes on shows in the sequence
numbers of the vehicle's frames (MAVProxy forwards them as they are)."""

from __future__ import annotations

import pytest
from flying import MAVPROXY, fly, free_running_vehicle, free_udp_port, mavproxy, stop

SPEEDUP = 5

pytestmark = [
    pytest.mark.flight,
    pytest.mark.skipif(
        MAVPROXY is None, reason="MAVProxy is not installed (pip install '.[interop]')"
    ),
]


# The tracking is not this test's subject: RMSE 19-117 m through MAVProxy on that link (the same
# link direct: 14 m), the MPC falling back on 62-193 of ~500 steps, the estimator holding 6-10
# times.
@pytest.mark.xfail(
    strict=False,
    reason="passes at load average 3-11 (5 of 5 runs, the flight 38-43 s of wall time), not under "
    "more: at load 11-15 the flight ended estimator_degraded (no usable position for 5 s) with "
    "20 % of the vehicle's frames lost in MAVProxy's own tlog against its link's 10 % (MAVProxy "
    "behind the vehicle's every-group output at 5x); with --streamrate=-1 at load 10, 2 of 3 "
    "(the third estimator_degraded too, 7 % lost)",
)
def test_fly_through_mavproxy_over_a_lossy_vehicle_link(tmp_path):
    vehicle_port, gs_port = free_udp_port(), free_udp_port()  # never 14550 (PX4 SITLs send there)
    vehicle_log = open(tmp_path / "vehicle.log", "w")  # noqa: SIM115 - closed with the process
    vehicle = free_running_vehicle(
        vehicle_port, SPEEDUP, "SIM_LINK_LOSS=10", "SIM_LINK_LAT_MS=50", log=vehicle_log
    )
    try:
        with mavproxy(
            tmp_path / "mavproxy",
            f"udpin:127.0.0.1:{vehicle_port}",
            f"udp:127.0.0.1:{gs_port}",
            "--streamrate=10",
        ):
            r, _, s = fly(
                tmp_path / "logs",
                "--connect",
                f"udpin:127.0.0.1:{gs_port}",
                "--clock",
                "speedup",
                "--speedup",
                str(SPEEDUP),
                "--set",
                "autopilot_params.WPNAV_ACCEL=800",
                timeout=400,
            )
    finally:
        stop(vehicle)
        vehicle_log.close()
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    # the parameter exchange through the proxy over the lossy link: set, verified, restored
    assert "param WPNAV_ACCEL: 250 -> 800" in s["events"]
    assert "param WPNAV_ACCEL: restored 250" in s["events"]
    # every stream the loop uses came (the truth included), none unavailable but those the
    # vehicle refuses
    assert s["streams"]["SIM_STATE"].startswith("interval"), s["streams"]
    assert set(s["streams_unavailable"]) <= {"EKF_STATUS_REPORT", "SIMSTATE"}, s
    assert s["tracking_rmse_m"] is not None and s["avg_secrecy_flown_bps_hz"] is not None
    # the vehicle's 10 % shows in its frames' sequence numbers (its truth is never lost, so a
    # little less), nothing duplicated
    down = s["link"]["down"]
    assert 0.03 < down["loss_ratio"] < 0.15, down
    assert down["duplicated"] == 0
