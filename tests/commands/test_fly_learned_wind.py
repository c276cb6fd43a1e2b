"""planner.wind = "learned": sim_vehicle flies in a wind the mission does not announce to the
planner; the ground station learns it in a hover at the start and plans in it."""

from __future__ import annotations

import math

import pytest

from tests.flying import fly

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
