"""The EKF's lean predict / update (``ekf.LeanKalman``, issue 14) against filterpy's own
ExtendedKalmanFilter, the whole DriftEkf run on recorded and replayed inputs with each.

The reference kernel below is filterpy's ``predict`` (with ``predict_x`` set to the same process
model) and filterpy's ``update`` (its own ``inv(S)``, gain and Joseph form, its residual), so the
only thing shared is the model. Measured largest difference over both inputs: 9e-16 relative
(rounding of S^-1 by Cholesky against inv); the tolerance is 1e-12, as issue 14 asks.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from groundstation.adapters import EkfEstimator, ekf_config_for
from groundstation.bench import ekf as bench_ekf
from groundstation.estimation import DriftEkf, EkfConfig
from groundstation.estimation.state import N_STATE
from groundstation.frames import LocalFrame
from groundstation.link import codec
from groundstation.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "arducopter" / "ekf_flight.json"
RTOL = 1e-12


class FilterpyKernel:
    """DriftEkf's kernel protocol on filterpy's ExtendedKalmanFilter."""

    def __init__(self) -> None:
        self.kf = ExtendedKalmanFilter(dim_x=N_STATE, dim_z=3)
        self.calls = 0

    def predict(self, x, p, propagate_fn):
        kf = self.kf
        kf.x, kf.P = x.copy(), p.copy()

        def predict_x(u=0):
            kf.x, kf.F, kf.Q = propagate_fn(kf.x)

        kf.predict_x = predict_x
        kf.predict()
        self.calls += 1
        return kf.x, kf.P

    def update(self, x, p, z, h_mat, z_pred, r_mat):
        kf = self.kf
        kf.x, kf.P = x.copy(), p.copy()
        kf.update(z, HJacobian=lambda _x: h_mat, Hx=lambda _x: z_pred, R=r_mat)
        self.calls += 1
        return kf.x, kf.P, float(kf.y @ kf.SI @ kf.y)


def _assert_same(a, b, what):
    assert a.status is b.status, what
    sa, sb = a.state, b.state
    fin = np.isfinite(sa)
    np.testing.assert_array_equal(fin, np.isfinite(sb), err_msg=what)
    scale = max(1.0, float(np.abs(sa[fin]).max(initial=0.0)))
    np.testing.assert_allclose(sb[fin], sa[fin], rtol=RTOL, atol=RTOL * scale, err_msg=what)
    c_scale = float(np.abs(a.covariance).max())
    np.testing.assert_allclose(
        b.covariance, a.covariance, rtol=RTOL, atol=RTOL * c_scale, err_msg=what
    )
    if np.isfinite(a.nis):
        assert abs(a.nis - b.nis) <= RTOL * max(1.0, abs(a.nis)), what


def test_lean_kernel_equals_filterpy_on_recorded_arducopter_telemetry():
    """tests/data/arducopter/ekf_flight.json: every GPS_RAW_INT and command of a SITL flight,
    in arrival order, through the flight's estimator (clipped loop, vertical commands, lag)."""
    mission = load_mission(ROOT / "missions" / "arducopter.toml", [])
    o = mission.origin
    frame = LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    cfg = ekf_config_for(mission)
    lean, ref = EkfEstimator(frame, cfg), EkfEstimator(frame, cfg)
    reference = FilterpyKernel()
    ref.ekf = DriftEkf(cfg, o.lat_deg, o.lon_deg, o.alt_m, kernel=reference)
    d = json.loads(DATA.read_text())
    events = [(g[7], 1, g) for g in d["gps"]] + [(c[0], 0, c) for c in d["cmd"]]
    events += [(t, 0, None) for t in d["autopilot_s"]]
    compared = 0
    for t, kind, x in sorted(events, key=lambda e: (e[0], e[1])):
        for est in (lean, ref):
            if kind == 0:
                est.on_command(t, np.array(x[1:])) if x is not None else est.on_autopilot(t)
            else:
                rec = codec.GpsFix(t_s=x[0] * 1e-6, fix_type=x[1], lat_deg=x[2] * 1e-7,
                                   lon_deg=x[3] * 1e-7, alt_msl_m=x[4] * 1e-3, eph_m=None,
                                   epv_m=None, ground_speed_mps=x[5] * 1e-2,
                                   course_deg=x[6] * 1e-2, satellites=None)  # fmt: skip
                est.on_record(rec, None)
        a, b = lean.ekf.estimate(t), ref.ekf.estimate(t)
        _assert_same(a, b, f"t = {t}")
        compared += np.isfinite(a.p_ne_m).all()
    assert compared > 300 and reference.calls > 1000  # the flight, not its first fix


@pytest.mark.parametrize("lagged", [False, True])
def test_lean_kernel_equals_filterpy_on_the_bench_fixes(lagged):
    """The bench's 5 Hz fixes; lagged: each fix arrives after the command that followed its
    sample time, so every fix replays that command (the out-of-order path)."""
    cfg = EkfConfig()
    lean = DriftEkf(cfg, *bench_ekf._ORIGIN)
    ref = DriftEkf(cfg, *bench_ekf._ORIGIN, kernel=FilterpyKernel())
    v_cmd = np.array([5.0, 0.0])
    for ekf in (lean, ref):
        ekf.command(0.0, v_cmd)
    statuses = set()
    for t, lat, lon, alt, v in bench_ekf._fixes(300, 3):
        results = []
        for ekf in (lean, ref):
            if lagged:
                ekf.command(t + 0.1, v_cmd * (1.0 + 0.1 * np.sin(t)))
            results.append(ekf.update_gps(t, lat, lon, alt, v_ned_mps=v))
        assert results[0].status is results[1].status
        statuses.add(results[0].status.value)
        _assert_same(lean.estimate(t + 0.05), ref.estimate(t + 0.05), f"t = {t}")
    assert "accepted" in statuses
