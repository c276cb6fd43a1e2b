"""planner.wind = "learned": sim_vehicle flies in a wind the mission does not announce to the
planner; the ground station learns it in a hover at the start and plans in it."""

from __future__ import annotations

import math

import pytest

from groundstation.planning.problem import wind_ne_mps
from tests.flying import ROOT, fly

pytestmark = pytest.mark.flight

WIND_TOL_MPS = 0.3
"""A steady wind (no turbulence) from the hover's attitude: sim_vehicle's ATTITUDE maps the
commanded acceleration to roll and pitch as ``atan(a / g)`` each, the estimator inverts the
rigid-body rotation, 0.06 m/s apart at 8 m/s (docs/control.md)."""


def test_learned_wind_on_sim_vehicle(tmp_path):
    r, run_dir, s = fly(
        tmp_path,
        "--set", "planner.wind=learned",
        "--set", "wind.speed_mps=8", "--set", "wind.from_deg=120", "--set", "wind.turbulence_mps=0",
        timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    w = s["wind"]
    assert w["planner_wind"] == "learned" and w["outcome"].startswith("planned in it"), w
    assert w["true"]["speed_mps"] == pytest.approx(8.0)
    assert w["error_mps"] <= WIND_TOL_MPS, w
    assert math.dist(w["estimated"]["wind_ne_mps"], w["true"]["wind_ne_mps"]) == pytest.approx(
        w["error_mps"], abs=1e-3
    )
    assert any(e.startswith("wind learnt: 8.0") for e in s["events"]), s["events"]
    # the flight's figures (issue targets: RMSE <= 1.5 m, flown >= 99 % of planned)
    assert s["tracking_rmse_m"] <= 1.5, s["tracking_rmse_m"]
    ratio = s["avg_secrecy_flown_bps_hz"] / s["avg_secrecy_planned_bps_hz"]
    assert ratio >= 0.99, ratio


ARDUCOPTER = ROOT / "missions" / "arducopter.toml"
STEP = [
    "--set", "planner.wind=learned",
    "--set", "wind.change_at_s=15", "--set", "wind.change_speed_mps=8",
    "--set", "wind.change_from_deg=120",
]  # fmt: skip
"""Still air at the hover (nothing to learn: the still-air plan is kept), then 8 m/s from 120
deg from 15 s of the mission on (5.66 m/s at 30 m on the ArduCopter flavour's profile), during
the hover at Bob and before the dash to the end into it."""


def test_a_wind_that_changes_mid_mission_is_replanned_in(tmp_path):
    r, _, s = fly(tmp_path / "on", *STEP, mission=ARDUCOPTER, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    r0, _, s0 = fly(
        tmp_path / "off", *STEP, "--set", "planner.wind_replan_mps=inf", mission=ARDUCOPTER,
        timeout=600,
    )  # fmt: skip
    assert r0.returncode == 0, r0.stdout + r0.stderr
    assert s["wind"]["outcome"].startswith("below") and s0["wind"]["outcome"].startswith("below")
    assert "in_flight" not in s0["wind"] and "wind_replans_applied" not in s0
    flight = s["wind"]["in_flight"]
    assert flight["wind_replans"] >= 1 and s["wind_replans_applied"] >= 1, flight
    first = flight["replans"][0]
    assert 15.0 < first["t_mission_s"] < 25.0, first  # noticed within its window
    assert all(e["moved_mps"] > flight["threshold_mps"] for e in flight["replans"])
    # the window's last estimate: the new wind at 30 m (the flavour's square-law profile)
    truth = wind_ne_mps(8.0 * math.sqrt(30.0 / 60.0), 120.0)
    assert math.dist(flight["last_estimate"]["wind_ne_mps"], truth) < 1.0, flight
    assert any(e.startswith("t=15.0 s: wind set to 8") for e in s["events"]), s["events"]
    # what it is for: the flight that replans tracks far better than the same without
    assert s["tracking_rmse_m"] < 0.5 * s0["tracking_rmse_m"], (
        s["tracking_rmse_m"],
        s0["tracking_rmse_m"],
    )
    ratio = s["avg_secrecy_flown_bps_hz"] / s["avg_secrecy_planned_bps_hz"]
    ratio0 = s0["avg_secrecy_flown_bps_hz"] / s0["avg_secrecy_planned_bps_hz"]
    assert ratio > ratio0, (ratio, ratio0)
