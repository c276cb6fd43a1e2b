"""Spine integration: fly missions/paper.toml end to end over real UDP on loopback, in lockstep.

Two real processes (the ground station and its sim-vehicle child) and real MAVLink 2 frames; the
test checks the flight completed, the vehicle landed and disarmed, the recording reads back and
agrees with the summary, and the tracking error is bounded.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from flying import ROOT, fly

from groundstation.telemetry.replay import load

LATENCY_WRITABLE = os.access("/dev/cpu_dma_latency", os.W_OK)  # groundstation/cpu_latency.py

# Measured (lockstep, deterministic: the same on every run), missions/paper.toml with the
# feasible planner's defaults: see the bounds in each test (the issue's, or the measured figure
# plus a stated margin, so a regression of that size fails).


def test_mission_completes_lands_and_disarms(paper_flight):
    r, run_dir, s = paper_flight
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed", s
    assert s["landed"] and s["disarmed"]
    assert s["vehicle_exit_code"] == 0
    assert s["setpoints_sent"] >= round(60.0 / 0.1)  # the mission, then settling on the end
    assert s["telemetry_received"] > 1000
    for key in (
        "mission",
        "duration_s",
        "wall_s",
        "speedup",
        "setpoints_sent",
        "telemetry_received",
        "tracking_rmse_m",
        "avg_secrecy_planned_bps_hz",
        "avg_secrecy_flown_bps_hz",
    ):
        assert key in s
    assert s["mission"] == "paper" and s["duration_s"] == 60.0


def test_tracking_is_bounded_and_secrecy_is_close_to_plan(paper_flight):
    _, _, s = paper_flight
    # issue 10: the default plan is within the vehicle's limits, so flown = planned (measured
    # 0.85 m and 99.89 %, docs/control.md; the bounds are the issue's)
    assert s["tracking_rmse_m"] <= 1.5, s["tracking_rmse_m"]
    assert s["avg_secrecy_flown_bps_hz"] >= 0.99 * s["avg_secrecy_planned_bps_hz"] > 0
    assert s["ekf_rmse_m"] <= 0.3  # 0.226 m measured, GPS sigma 1 m


# Figures of a flight that depend only on the mission and the seed (not on wall time).
DETERMINISTIC = (
    "status",
    "tracking_rmse_m",
    "ekf_rmse_m",
    "ekf_nees_mean",
    "avg_secrecy_planned_bps_hz",
    "avg_secrecy_flown_bps_hz",
    "mission_start_sim_s",
    "mission_ticks",
    "setpoints_sent",
    "sim_s",
    "landed",
    "disarmed",
    "events",
)


def test_the_same_mission_and_seed_give_the_same_flight(paper_flight, tmp_path):
    """Lockstep is deterministic: a second flight reproduces every figure exactly. (Before the
    flight-core refactor, `fly missions/paper.toml` gave the same tracking, EKF and secrecy
    figures to the last digit as after it; docs/architecture.md records both.)"""
    _, _, first = paper_flight
    r, _, again = fly(tmp_path, "--no-cpu-latency-hold")  # and the wake-up request changes none
    assert r.returncode == 0, r.stdout + r.stderr
    assert {k: again[k] for k in DETERMINISTIC} == {k: first[k] for k in DETERMINISTIC}
    assert again["cpu_latency_hold"] == "off"
    if LATENCY_WRITABLE:
        assert first["cpu_latency_hold"] == "held"
    else:
        assert first["cpu_latency_hold"].startswith("unavailable: /dev/cpu_dma_latency: ")


def test_raw_gps_and_the_proportional_tracker_fly_the_mission(tmp_path):
    """GpsPassthrough (estimation.method = "raw") and ProportionalTracker (control.controller =
    "pid"), flown once. Measured with the feasible default plan (thrust model, 9 m/s^2): tracking RMSE 5.38 m, flown
    0.9896 of planned."""
    r, _, s = fly(tmp_path, "--set", "estimation.method=raw", "--set", "control.controller=pid")
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"]
    assert s["tracking_rmse_m"] <= 1.20 * 5.38, s["tracking_rmse_m"]
    ratio = s["avg_secrecy_flown_bps_hz"] / s["avg_secrecy_planned_bps_hz"]
    assert ratio >= 0.9896 - 0.005, ratio
    # unavailable, with why: no EKF ran (GpsPassthrough has no covariance)
    assert s["ekf_rmse_m"] is None and "covariance" in s["ekf_rmse_m_unavailable"]


def test_recording_reads_back_and_agrees_with_summary(paper_flight):
    _, run_dir, s = paper_flight
    rec = load(run_dir / "recording.rrd")
    for entity in (
        "world/truth/position",
        "world/telemetry/global_position",
        "world/reference/position",
        "control/setpoint/v_north_mps",
        "world/plan/path",
        "world/scene/eve",
    ):
        assert entity in rec, entity
    ref = rec["world/reference/position"]
    assert len(ref.t_s) == s["setpoints_sent"]
    assert np.all(np.diff(ref.t_s) > 0)
    assert ref.t_s[-1] - ref.t_s[0] >= 60.0 - 0.1 - 1e-6
    truth = rec["world/truth/position"].array()
    assert truth[:, 2].min() < -95.0  # it really flew at altitude (NED: down is negative)


def test_a_run_never_overwrites_another(tmp_path):
    from groundstation.vehicle_child import new_run_dir

    a = new_run_dir(tmp_path, "paper")
    b = new_run_dir(tmp_path, "paper")
    assert a != b and a.is_dir() and b.is_dir()


@pytest.mark.slow
@pytest.mark.parametrize(
    "mission",
    sorted(p for p in (ROOT / "missions").glob("*.toml") if p.name != "paper.toml"),
    ids=lambda p: p.name,
)
def test_every_other_mission_file_flies(mission, tmp_path):
    r, _, s = fly(tmp_path, mission=mission)
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"]
    # issue 10's bounds; measured: paper-crosswind and arducopter (on sim-vehicle) in docs
    assert s["avg_secrecy_flown_bps_hz"] >= 0.98 * s["avg_secrecy_planned_bps_hz"]
    assert s["tracking_rmse_m"] <= 3.0, s["tracking_rmse_m"]
