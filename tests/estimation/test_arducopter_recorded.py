"""The EKF on ArduCopter's own telemetry: a flight of missions/arducopter.toml on ArduPilot SITL
(10x, TCP; tests/data/arducopter/ekf_flight.json: every GPS_RAW_INT as received, the commands
the ground station sent, SIMSTATE truth) replayed through the flight's estimator
(adapters.EkfEstimator with ekf_config_for of the mission), fixes and commands in arrival order.

Measured on this flight (docs/estimation.md, "EKF on ArduCopter"): no fix gated; NIS mean 0.12
(5 dof: pessimistic, the accel noise is sized for the worst flight), position NEES 1.97 and
velocity NEES 0.14 (2 dof, against SIMSTATE stamped on receipt); position RMSE 0.087 m. With the
configuration main had before (fixes fused at their stamp, the drag model, R 0.3 m) 18 % of the
same fixes are gated and the position NEES is 45; fused at their stamp alone, NEES 115.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from groundstation.adapters import EkfEstimator, ekf_config_for
from groundstation.estimation import EkfConfig
from groundstation.frames import LocalFrame
from groundstation.link import codec
from groundstation.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "arducopter" / "ekf_flight.json"
MISSION = load_mission(ROOT / "missions" / "arducopter.toml", [])
O = MISSION.origin
FRAME = LocalFrame(lat_deg=O.lat_deg, lon_deg=O.lon_deg, alt_m=O.alt_m)


def _replay(cfg: EkfConfig) -> dict:
    d = json.loads(DATA.read_text())
    est = EkfEstimator(FRAME, cfg)
    truth = np.array(d["simstate"], float)
    t_true, idx = np.unique(truth[:, 0], return_index=True)
    p_true = np.array([FRAME.to_ned(r[1] * 1e-7, r[2] * 1e-7, O.alt_m)[:2] for r in truth[idx]])
    sv = np.array(d["sim_state_v"], float)
    t_cmd0, t_land = d["cmd"][0][0], d["autopilot_s"][0]
    events = [(g[7], 1, g) for g in d["gps"]] + [(c[0], 0, c) for c in d["cmd"]]
    events += [(t, 0, None) for t in d["autopilot_s"]]
    statuses, nis, nees_p, nees_v, err = [], [], [], [], []
    n_before = 0
    for t, kind, x in sorted(events, key=lambda e: (e[0], e[1])):
        if kind == 0:
            est.on_command(t, np.array(x[1:])) if x is not None else est.on_autopilot(t)
            continue
        rec = codec.GpsFix(
            t_s=x[0] * 1e-6,
            fix_type=x[1],
            lat_deg=x[2] * 1e-7,
            lon_deg=x[3] * 1e-7,
            alt_msl_m=x[4] * 1e-3,
            eph_m=None,
            epv_m=None,
            ground_speed_mps=x[5] * 1e-2,
            course_deg=x[6] * 1e-2,
            satellites=None,
        )
        n_before = len(est.ekf._events)
        est.on_record(rec, None)
        if not (t_cmd0 + 2.0 <= t <= t_land) or len(est.ekf._events) == n_before:
            continue  # the flight's own commands only; a repeated message is not a fix
        s = est.ekf._state
        e = est.estimate(t)
        statuses.append(s.n_gated > 0)
        if e is None:
            continue
        nis.append(s.nis)
        p_t = np.array([np.interp(t, t_true, p_true[:, i]) for i in range(2)])
        v_t = np.array([np.interp(t, sv[:, 0], sv[:, i]) for i in (1, 2)])
        cov = est.ekf.estimate(t).covariance
        ep, ev = e.p_ne_m - p_t, e.v_ne_mps - v_t
        nees_p.append(ep @ np.linalg.solve(cov[:2, :2], ep))
        nees_v.append(ev @ np.linalg.solve(cov[2:4, 2:4], ev))
        err.append(float(ep @ ep))
    return {
        "n": len(statuses),
        "gated_fraction": float(np.mean(statuses)),
        "nis": float(np.nanmean(nis)),
        "nees_p": float(np.mean(nees_p)),
        "nees_v": float(np.mean(nees_v)),
        "rmse_m": math.sqrt(float(np.mean(err))),
    }


def test_the_mission_ekf_is_consistent_on_arducopter_telemetry():
    r = _replay(ekf_config_for(MISSION))
    assert r["n"] > 250  # the whole 60 s mission at 5 Hz
    assert r["gated_fraction"] == 0.0, r
    # the measured figures (docstring) with margins: never overconfident on average (NIS below
    # its 5 dof, NEES below twice its 2 dof), and well inside the GPS-grade error
    assert 0.05 < r["nis"] < 5.0, r
    assert 1.0 < r["nees_p"] < 4.0, r
    assert 0.05 < r["nees_v"] < 2.0, r
    assert r["rmse_m"] < 0.15, r


def test_the_former_model_gates_arducopter_fixes():
    """Teeth: the EKF as it was (sim_vehicle's stamp and drag model, R from h_acc 0.3 m)."""
    v = MISSION.vehicle
    before = EkfConfig(
        velocity_gain_per_s=v.velocity_gain_per_s,
        drag_per_s=0.05,
        turbulence_sigma_mps=0.05,
        gps_horizontal_sigma_m=0.3,
    )
    r = _replay(before)
    assert r["gated_fraction"] > 0.1 and r["nees_p"] > 20.0, r
    # and the mission's config with each fix fused at its stamp instead of its sample time
    r_stamp = _replay(replace(ekf_config_for(MISSION), gps_stamp_lag_s=0.0))
    assert r_stamp["nees_p"] > 20.0 and r_stamp["rmse_m"] > 0.3, r_stamp


@pytest.mark.parametrize("field", ["gps_stamp_lag_s", "command_delay_s", "drag_per_s"])
def test_arducopter_config_rejects_negative_times(field):
    with pytest.raises(ValueError, match=field):
        EkfConfig(**{field: -0.1})
