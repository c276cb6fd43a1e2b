"""Metric helpers against explicit formulas; the EKF benchmark rows."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.bench import ekf as bench_ekf
from groundstation.estimation import nees, rmse


def test_nees_equals_explicit_inverse():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(7, 4, 4))
    p = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(4)
    e = rng.normal(size=(7, 4))
    ref = np.array([ei @ np.linalg.inv(pi) @ ei for ei, pi in zip(e, p, strict=True)])
    np.testing.assert_allclose(nees(e, p), ref, rtol=1e-10)
    assert nees(e[0], p[0]) == pytest.approx(ref[0], rel=1e-10)
    with pytest.raises(ValueError, match="shape"):
        nees(e, p[:, :3, :3])


def test_rmse_equals_explicit_formula():
    e = np.array([[3.0, 4.0], [0.0, 0.0], [1.0, 0.0]])
    assert rmse(e) == pytest.approx(np.sqrt((25.0 + 0.0 + 1.0) / 3.0))
    assert rmse(np.array([1.0, -1.0, 2.0])) == pytest.approx(np.sqrt(2.0))
    with pytest.raises(ValueError, match="empty"):
        rmse(np.zeros((0, 2)))


def test_bench_rows_have_median_and_p99():
    import argparse

    p = argparse.ArgumentParser()
    bench_ekf.add_arguments(p)
    rows = bench_ekf.run(p.parse_args(["--fixes", "30", "--warmup", "5"]))
    assert {r["name"] for r in rows} == {
        "in_order",
        "lagged",
        "filterpy_predict",
        "filterpy_update",
    }
    for r in rows:
        assert r["n"] == 30
        assert 0.0 < r["median_us"] <= r["p99_us"]
    assert isinstance(bench_ekf.HELP, str) and bench_ekf.HELP


@pytest.mark.parametrize("airspeed_mps", [0.0, 0.5, 3.0, 7.3, 40.0])
def test_scheduled_variant_is_replace_without_the_checks(airspeed_mps):
    import dataclasses

    from groundstation.estimation import EkfConfig

    for cfg in (EkfConfig(), EkfConfig(drag_per_s=0.05, gate_probability=0.99)):
        tau = cfg.turbulence_time_constant_at(airspeed_mps)
        want = dataclasses.replace(
            cfg, turbulence_time_constant_s=tau, turbulence_length_scale_m=None
        )
        got = cfg.scheduled_variant(tau)
        assert type(got) is EkfConfig
        assert got == want and hash(got) == hash(want)
        names = [f.name for f in dataclasses.fields(EkfConfig)]  # _gate_thresholds included
        assert [getattr(got, n) for n in names] == [getattr(want, n) for n in names]
        assert (got.drift_gain, got.response_rate_per_s) == (
            want.drift_gain,
            want.response_rate_per_s,
        )
        assert got.turbulence_length_scale_m is None and got.turbulence_time_constant_s == tau
    with pytest.raises(ValueError, match="turbulence_time_constant_s"):
        EkfConfig().scheduled_variant(0.1)  # 1/tau beyond (Kp + k_drag) / 2
