"""The spine over a lossy, slow link (issue 13 item 3): `groundstation fly` with its sim-vehicle
child, lockstep, `[link]` loss 20 % and latency 100 ms (sim-vehicle's SIM_LINK_*).

Lockstep survives it: lost SIM_STEPs and lost ACKs are retried with the same sequence number and
the vehicle executes each step once, so its step count equals the ground station's; the flown
secrecy stays within 2 % of the clean flight's (the issue's goal).
"""

from __future__ import annotations

import re

import pytest
from flying import ROOT, fly

# Clean lockstep flight of missions/paper.toml (tests/test_fly_loopback.py, README): flown
# 2.7574 bps/Hz; seed 0 flies 2.7538 over this link (99.87 %), seed 7 2.7497 (99.72 %).
CLEAN_FLOWN_BPS_HZ = 2.7574
LINK_RE = re.compile(
    r"link: setpoints received (\d+); lockstep steps executed (\d+), repeats re-ACKed (\d+), "
    r"last seq (\d+); link impairment: received offered (\d+), delivered (\d+), lost (\d+)"
)
# the vehicle's own counts of what it sent (the downlink): sim_vehicle/impairment.py
SENT_RE = re.compile(
    r"; sent offered (\d+), delivered (\d+), lost (\d+), blackout (\d+), duplicated (\d+), "
    r"reordered (\d+)"
)


# Tracking RMSE of each seed's flight (lockstep: the same on a quiet or a loaded machine): seed 0
# 0.80 m, seed 7 1.85 m. Bound: 1.5 times that.
RMSE_M_BY_SEED = {0: 0.80, 7: 1.85}


# seed 7: its first SIM_STATE request was lost and never made again, so no truth came and the
# figures were NaN under "completed"; the streams step now asks again until it comes
@pytest.mark.parametrize("seed", [0, 7])
def test_lockstep_at_20_pct_loss_and_100_ms_completes_and_never_steps_twice(tmp_path, seed):
    r, run_dir, s = fly(
        tmp_path,
        "--set",
        "link.loss_pct=20",
        "--set",
        "link.latency_ms=100",
        "--set",
        f"wind.seed={seed}",
        timeout=400,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    m = LINK_RE.findall((run_dir / "vehicle.log").read_text())
    assert m, "no link report in vehicle.log"
    received, executed, repeats, last_seq, up_offered, _, up_lost = map(int, m[-1])
    # no double step, none skipped: every sequence number executed once, and as many steps as
    # the ground station had acknowledged
    assert executed == last_seq == s["lockstep"]["steps"], (m[-1], s["lockstep"])
    # the loss was real and the retry exercised: the SIM_STEP's copies (one per setpoint copy)
    # and the retries after lost ACKs were repeats, re-ACKed without stepping
    assert repeats > s["lockstep"]["step_retries"] > 0
    assert 0.15 < up_lost / up_offered < 0.25
    # setpoints go out in copies over a lossy link: few are lost altogether (measured 3 of 622)
    assert received >= 0.97 * s["setpoints_sent"], (received, s["setpoints_sent"])
    # the goal: within 2 % of the clean flight's flown secrecy
    assert s["avg_secrecy_flown_bps_hz"] >= 0.98 * CLEAN_FLOWN_BPS_HZ, s
    assert s["tracking_rmse_m"] <= 1.5 * RMSE_M_BY_SEED[seed], s["tracking_rmse_m"]
    assert not [
        k for k in s if k.endswith("_unavailable") and k != "streams_unavailable" and s[k]
    ], s
    assert s["streams"]["SIM_STATE"].startswith("interval")
    # the ground station's loss count (sequence gaps) against the vehicle's own count of the
    # datagrams it lost sending: equal but for the few lost before the ground station knew the
    # vehicle or after it closed (measured: 1311 against 1310)
    (sent_m,) = SENT_RE.findall((run_dir / "vehicle.log").read_text())[-1:]
    _, _, v_lost, v_blackout, v_dup, _ = map(int, sent_m)
    down = s["link"]["down"]
    assert abs(down["lost"] - (v_lost + v_blackout)) <= 5, (down, sent_m)
    assert down["duplicated"] == v_dup == 0
    assert 0.1 < down["loss_ratio"] < 0.25 and s["link_loss_ratio"] == pytest.approx(
        down["lost"] / (down["lost"] + s["telemetry_received"]), rel=0.02
    )


def test_at_40_pct_loss_and_300_ms_the_fixes_come_in_copies_and_the_loop_never_holds(tmp_path):
    """Three fixes lost in a row leave the EKF a second without one at 300 ms latency (degraded:
    the loop holds, and at 26 m/s a hold costs metres). Over this link the ground station asks for
    each fix three times (GPS_RAW_INT at 15 Hz, the vehicle repeating its 5 Hz fixes as
    ArduCopter does): one fix in 16 is lost instead of 2 in 5. Measured: 1.54 m, 99.53 % of the
    clean flight's secrecy, no hold; one of each fix: 32.7 m, 93.8 %, 17 holds."""
    r, run_dir, s = fly(
        tmp_path, "--set", "link.loss_pct=40", "--set", "link.latency_ms=300", timeout=400
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    assert s["streams"]["GPS_RAW_INT"].endswith("3 copies of each fix in flight"), s["streams"]
    assert "fixes: 3 copies of each" in r.stdout
    assert not [e for e in s["events"] if "estimator degraded" in e], s["events"]
    assert s["tracking_rmse_m"] <= 2.0, s["tracking_rmse_m"]
    assert s["avg_secrecy_flown_bps_hz"] >= 0.99 * CLEAN_FLOWN_BPS_HZ, s


def test_px4_is_asked_for_no_copies_of_its_fixes(tmp_path):
    """PX4 sends only new fixes (its SITL asked for 20 Hz sends each once), so over the same
    link the ground station asks it for none; the flight completes (measured 1.28 m, 99.83 %, one hold)."""
    r, _, s = fly(
        tmp_path,
        "--set",
        "link.loss_pct=40",
        "--set",
        "link.latency_ms=300",
        mission=ROOT / "missions" / "px4.toml",
        timeout=400,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    assert "copies" not in s["streams"]["GPS_RAW_INT"], s["streams"]
    assert not [e for e in s["events"] if e.startswith("fixes:")], s["events"]
    assert s["tracking_rmse_m"] <= 2.5, s["tracking_rmse_m"]


def test_the_link_section_maps_to_the_vehicle_and_bad_values_get_one_line():

    from groundstation.mission import MissionError, load_mission
    from groundstation.vehicle_child import vehicle_params

    clean = load_mission(ROOT / "missions" / "paper.toml")
    assert not [p for p in vehicle_params(clean) if p.startswith(("SIM_LINK", "SIM_GPS1_OUT"))]
    m = load_mission(
        ROOT / "missions" / "paper.toml",
        [
            "link.loss_pct=20",
            "link.latency_ms=100",
            "link.jitter_ms=5",
            "link.dup_pct=1",
            "link.reorder_pct=2",
            "link.outage_start_s=40",
            "link.outage_s=10",
            "sensors.gps_outage_start_s=45",
            "sensors.gps_outage_s=10",
        ],
    )
    got = [p for p in vehicle_params(m) if p.startswith(("SIM_LINK", "SIM_GPS1_OUT"))]
    assert got == [
        "SIM_LINK_LOSS=20",
        "SIM_LINK_LAT_MS=100",
        "SIM_LINK_JIT_MS=5",
        "SIM_LINK_DUP=1",
        "SIM_LINK_REORD=2",
        "SIM_LINK_OUT_T=40",
        "SIM_LINK_OUT_S=10",
        "SIM_GPS1_OUT_T=45",
        "SIM_GPS1_OUT_S=10",
    ]
    with pytest.raises(MissionError) as e:
        load_mission(ROOT / "missions" / "paper.toml", ["link.loss_pct=120"])
    assert str(e.value) == (
        "link.loss_pct = 120: expected a datagram loss in percent within [0, 100]"
    )
    with pytest.raises(MissionError, match=r"^link.latency: unknown key; expected one of"):
        load_mission(ROOT / "missions" / "paper.toml", ["link.latency=5"])
