"""GPS sensor: white noise with the documented sigmas, rate, latency, dropouts, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from sim_vehicle.dynamics import VehicleState
from sim_vehicle.sensors import GpsParams, GpsSensor

TICK = 0.01


def run(params: GpsParams, seconds: float, seed: int = 0, tick: float = TICK):
    gps = GpsSensor(params, np.random.default_rng(seed))
    fixes, truth = [], {}
    for k in range(1, int(round(seconds / tick)) + 1):
        t = k * tick
        s = VehicleState(
            p_ned_m=(3.0 * t, -2.0 * t, -50.0),
            v_ned_mps=(3.0, -2.0, 0.0),
            landed=False,
        )
        truth[round(t, 6)] = s
        for f in gps.poll(t, s):
            fixes.append((t, f))
    return fixes, truth


def test_noise_is_white_gaussian_with_documented_sigmas():
    p = GpsParams()  # defaults: 1.0 m horizontal, 1.5 m vertical, 0.1 / 0.15 m/s
    fixes, truth = run(p, 2000.0, tick=0.05)
    dp = np.array([np.subtract(f.p_ned_m, truth[round(f.t_sample_s, 6)].p_ned_m) for _, f in fixes])
    dv = np.array(
        [np.subtract(f.v_ned_mps, truth[round(f.t_sample_s, 6)].v_ned_mps) for _, f in fixes]
    )
    assert len(fixes) == pytest.approx(5.0 * 2000.0, abs=2)
    assert np.allclose(dp.std(axis=0), [1.0, 1.0, 1.5], rtol=0.05)
    assert np.allclose(dv.std(axis=0), [0.1, 0.1, 0.15], rtol=0.05)
    assert np.all(np.abs(dp.mean(axis=0)) < 0.05)
    lag1 = np.corrcoef(dp[:-1, 0], dp[1:, 0])[0, 1]
    assert abs(lag1) < 0.05  # white
    assert np.allclose(np.diag(p.cov_pos_ned_m2), [1.0, 1.0, 2.25])


def test_rate_and_latency():
    fixes, _ = run(GpsParams(rate_hz=10.0, lag_s=0.25), 10.0)
    samples = np.array([f.t_sample_s for _, f in fixes])
    assert np.allclose(np.diff(samples), 0.1, atol=1e-9)
    for t_delivered, f in fixes:
        assert f.t_available_s == pytest.approx(f.t_sample_s + 0.25)
        assert t_delivered == pytest.approx(f.t_available_s, abs=TICK / 2)


def test_dropouts_remove_fixes_for_their_duration():
    fixes, _ = run(GpsParams(dropout_prob=0.05, dropout_s=1.0), 400.0)
    t = np.array([f.t_sample_s for _, f in fixes])
    gaps = np.diff(t)
    outages = gaps[gaps > 0.3]
    # An outage drops its trigger fix and the next 4 (1 s at 5 Hz); outages can chain.
    m = (outages - 0.2) / 1.0
    assert len(outages) > 10 and np.allclose(m, np.round(m), atol=1e-6) and np.all(m >= 1 - 1e-6)
    # Renewal argument: per normal slot, deliver w.p. 1 - p, else lose 5 slots.
    p = 0.05
    assert len(t) / 2000.0 == pytest.approx((1 - p) / ((1 - p) + 5 * p), rel=0.05)


def test_scheduled_outage_removes_exactly_the_fixes_sampled_in_its_window():
    fixes, _ = run(GpsParams(outage_start_s=3.0, outage_s=5.0), 12.0)
    t = np.array([f.t_sample_s for _, f in fixes])
    inside = (t >= 3.0 - 1e-9) & (t < 8.0 - 1e-9)
    assert not np.any(inside)
    ref = np.array([f.t_sample_s for _, f in run(GpsParams(), 12.0)[0]])
    expected = ref[(ref < 3.0 - 1e-9) | (ref >= 8.0 - 1e-9)]
    assert np.allclose(t, expected, atol=1e-9)  # every fix outside the window still comes


def test_disabled_gps_and_reproducibility():
    assert run(GpsParams(enabled=False), 5.0)[0] == []
    a, _ = run(GpsParams(), 5.0, seed=4)
    b, _ = run(GpsParams(), 5.0, seed=4)
    c, _ = run(GpsParams(), 5.0, seed=5)
    assert all(np.array_equal(x.p_ned_m, y.p_ned_m) for (_, x), (_, y) in zip(a, b, strict=True))
    assert not np.array_equal(a[0][1].p_ned_m, c[0][1].p_ned_m)


def test_bad_params_name_the_field():
    with pytest.raises(ValueError, match="rate_hz"):
        GpsParams(rate_hz=0.0)
    with pytest.raises(ValueError, match="pos_sigma_h_m"):
        GpsParams(pos_sigma_h_m=-1.0)
