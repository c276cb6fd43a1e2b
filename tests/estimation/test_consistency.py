"""Monte-Carlo consistency (50 runs on the simulator's pure cores), accuracy and wind drift."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.estimation import rmse
from tests.estimation.harness import Scenario, config_for, consistency, run_filter, simulate

pytestmark = pytest.mark.slow  # Monte-Carlo runs of the filter

N_RUNS = 50
SCENARIO = Scenario()


@pytest.fixture(scope="module")
def records():
    return [simulate(seed, SCENARIO) for seed in range(N_RUNS)]


def test_nees_and_nis_inside_their_95_percent_bands(records):
    c = consistency([run_filter(r, config_for(SCENARIO)) for r in records])
    print(c)
    assert c.n_runs >= 50
    assert c.passes(0.9), c


@pytest.mark.parametrize("scale", [0.1, 10.0])
def test_the_check_has_teeth_wrong_process_noise_fails(records, scale):
    c = consistency(
        [run_filter(r, config_for(SCENARIO, process_noise_scale=scale)) for r in records]
    )
    print(scale, c)
    assert not c.passes(0.9), c
    # and it fails in the expected direction: overconfident (0.1) or pessimistic (10)
    if scale < 1.0:
        assert c.nees_mean > c.nees_band[1]
    else:
        assert c.nees_mean < c.nees_band[0]


def test_position_rmse_is_below_half_the_gps_sigma_in_steady_flight():
    """Constant 5 m/s command, steady 3 m/s wind with light Dryden turbulence; after 10 s."""
    sc = Scenario(
        duration_s=40.0,
        steady_wind_ne_mps=(2.0, -2.2),
        commands=lambda t: np.array([5.0, 0.0]),
    )
    errs, gps_errs = [], []
    for seed in range(5):
        rec = simulate(100 + seed, sc)
        run = run_filter(rec, config_for(sc))
        keep = run.t_s >= 10.0
        errs.append(run.err[keep, :2])
        gps_errs.append(rec.gps_p_ne_m[10 * 5 :] - rec.truth_p_ne_m[10 * 5 : len(rec.gps_p_ne_m)])
    e = rmse(np.concatenate(errs))
    g = rmse(np.concatenate(gps_errs))
    print(f"EKF horizontal RMSE {e:.3f} m, raw GPS {g:.3f} m")
    assert g > 1.2  # the raw fixes really are sqrt(2) * 1 m off (horizontal norm)
    assert e <= 0.5 * SCENARIO.gps.pos_sigma_h_m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_drift_under_5_mps_steady_wind_within_0p5_within_20_s(seed):
    """Wind 5 m/s from the north-east while flying legs upwind, crosswind, downwind."""
    legs = [np.array([4.0, 0.0]), np.array([0.0, -3.0]), np.array([-2.0, 2.0])]
    sc = Scenario(
        duration_s=45.0,
        sigma_w_mps=0.0,
        steady_wind_ne_mps=(-5.0 / np.sqrt(2), -5.0 / np.sqrt(2)),
        commands=lambda t: legs[int(t // 15.0) % 3],
    )
    rec = simulate(200 + seed, sc)
    run = run_filter(rec, config_for(sc))
    after = run.t_s >= 20.0
    drift_err = np.linalg.norm(run.err[after, 4:6], axis=1)
    truth_drift = np.linalg.norm(rec.truth_drift_ne_mps, axis=1)
    wind_err = np.linalg.norm(run.wind_err_ne_mps[after], axis=1)
    print(f"max drift error {drift_err.max():.3f} m/s, max wind error {wind_err.max():.3f} m/s")
    assert truth_drift.max() > 1.0  # a zero estimate would fail
    assert drift_err.max() <= 0.5
    # the wind itself (drift / g, 7.7x the drift error) within 20 % of its 5 m/s
    assert wind_err.max() <= 1.0


@pytest.mark.xfail(
    strict=True,
    reason="known gap: through 10-16 m/s steps the ensemble NEES is ~6.6-6.7 (81 % in band over"
    " 20 runs, 72 % over 50); NIS stays consistent. Not the sim's Euler step (same at 2 ms), not"
    " the clipped-path Q, not the clipped-path integration (cut at the clip boundary: unchanged);"
    " suspected: the first-order turbulence model at high airspeed.",
)
def test_consistent_through_saturating_steps():
    """Step commands of 10 m/s (|Kp dv| = 20 > a_max = 9.8 m/s^2: the clipped, RK4 path):
    20 runs, the same ensemble check with the 20-run bands."""
    legs = [
        np.array([0.0, 0.0]),
        np.array([10.0, 0.0]),
        np.array([10.0, 8.0]),
        np.array([-6.0, 0.0]),
    ]
    sc = Scenario(duration_s=30.0, commands=lambda t: legs[int(t // 7.5) % 4])
    runs = [run_filter(simulate(300 + seed, sc), config_for(sc)) for seed in range(20)]
    c = consistency(runs)
    print(c)
    assert c.passes(0.9), c
