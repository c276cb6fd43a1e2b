"""A figure that cannot be computed is null in summary.json with the reason beside it
(groundstation/metrics.py ``with_reasons``), never NaN; the fly command's one line says so."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from groundstation import metrics
from groundstation.commands.fly import result_line
from groundstation.mission import load_mission

MISSION = load_mission(Path(__file__).resolve().parents[1] / "missions" / "paper.toml")


def _series(*, truth: bool) -> metrics.FlightSeries:
    k = 50
    t = np.arange(k) * 0.1
    ref = np.column_stack([t, np.zeros(k)])
    est = ref + 0.1
    track_t = t if truth else np.zeros(0)
    return metrics.FlightSeries(
        tick_t_s=t,
        tick_wall_s=t / 50,
        in_mission=np.ones(k, bool),
        truth_ne_m=ref + 0.3 if truth else np.full((k, 2), np.nan),
        reference_ne_m=ref,
        estimate_ne_m=est,
        covariance_ne_m2=np.tile([1.0, 0.0, 1.0], (k, 1)),
        t0_s=0.0,
        track_t_s=track_t,
        track_ne_m=(ref + 0.3) if truth else np.zeros((0, 2)),
        plan_t_s=np.arange(10) * 0.5,
        plan_ne_m=np.column_stack([np.arange(10) * 0.5, np.zeros(10)]),
        plan_power_w=np.ones(10),
        telemetry_age_s=np.full(k, 0.1),
    )


def _figures(series):
    m = MISSION
    return metrics.flight_figures(
        series, radio=m.radio, scene=m.scene, altitude_m=m.mission.altitude_m
    )


def test_without_the_truth_the_figures_that_need_it_are_null_with_the_reason():
    f = _figures(_series(truth=False))
    need_truth = (
        "tracking_rmse_m",
        "tracking_mse_m2",
        "estimate_rmse_m",
        "ekf_rmse_m",
        "ekf_nees_mean",
        "avg_secrecy_flown_bps_hz",
    )
    for k in need_truth:
        assert f[k] is None, k
        assert "SIM_STATE" in f[f"{k}_unavailable"], (k, f[f"{k}_unavailable"])
    assert f["avg_secrecy_planned_bps_hz"] > 0 and "avg_secrecy_planned_bps_hz_unavailable" not in f
    text = json.dumps(f, allow_nan=False)  # would raise on a NaN
    assert "NaN" not in text
    line = result_line("completed", {**f, "wall_s": 2.0, "speedup": 30.0})
    assert line.startswith(
        "completed: tracking RMSE unavailable (no true position (SIM_STATE / SIMSTATE) received"
    )
    assert "flown unavailable (no true track" in line
    assert line.endswith(
        "also unavailable: tracking_mse_m2, estimate_rmse_m, ekf_rmse_m, ekf_nees_mean"
    )


def test_with_the_truth_every_figure_is_a_number_and_no_reason_is_given():
    f = _figures(_series(truth=True))
    assert abs(f["tracking_rmse_m"] - 0.3 * np.sqrt(2)) < 1e-12  # 0.3 m off in both axes
    assert abs(f["ekf_rmse_m"] - 0.2 * np.sqrt(2)) < 1e-12  # estimate 0.1 off, truth 0.3
    assert not [k for k in f if k.endswith("_unavailable")]
    assert "also unavailable" not in result_line("completed", {**f, "wall_s": 2.0, "speedup": 30.0})
