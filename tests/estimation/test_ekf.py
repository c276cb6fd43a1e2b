"""DriftEkf behaviour: initialisation, status, gating, duplicates, out-of-sequence, PSD covariance."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.estimation import DriftEkf, EkfConfig, EstimatorStatus, UpdateStatus

ORIGIN = (-35.363261, 149.165230, 584.0)


def _geo(p_ned):
    lat, lon, alt = pymap3d.ned2geodetic(*p_ned, *ORIGIN)
    return float(lat), float(lon), float(alt)


def _fixes(n, seed=0, v=(3.0, -1.0), period_s=0.2):
    """Noisy fixes of a vehicle at constant velocity v (no wind), 30 m up."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = 1.0 + period_s * k
        p = np.array([v[0] * t, v[1] * t, -30.0])
        pm = p + rng.normal(0.0, [1.0, 1.0, 1.5])
        vm = np.array(v) + rng.normal(0.0, 0.1, 2)
        out.append((t, *_geo(pm), vm))
    return out


def _feed(ekf, fixes, v_cmd=(3.0, -1.0)):
    ekf.command(0.0, np.array(v_cmd))
    return [ekf.update_gps(t, lat, lon, alt, v_ned_mps=v) for t, lat, lon, alt, v in fixes]


def test_initialises_from_first_fix_then_ok():
    ekf = DriftEkf(EkfConfig(), *ORIGIN)
    assert ekf.estimate(0.0).status is EstimatorStatus.INITIALISING
    assert np.all(np.isnan(ekf.estimate(0.0).p_ne_m))
    fixes = _fixes(10)
    res = _feed(ekf, fixes)
    assert res[0].status is UpdateStatus.INITIALISED
    assert all(r.status is UpdateStatus.ACCEPTED for r in res[1:])
    # first fix: position = the fix, through pymap3d
    ekf1 = DriftEkf(EkfConfig(), *ORIGIN)
    _feed(ekf1, fixes[:1])
    est1 = ekf1.estimate(fixes[0][0])
    n, e, _ = pymap3d.geodetic2ned(*fixes[0][1:4], *ORIGIN)
    np.testing.assert_allclose(est1.p_ne_m, [n, e], atol=1e-6)
    assert est1.status is EstimatorStatus.INITIALISING  # fewer than init_min_fixes
    est = ekf.estimate(fixes[-1][0])
    assert est.status is EstimatorStatus.OK
    truth = np.array([3.0, -1.0]) * fixes[-1][0]
    assert np.linalg.norm(est.p_ne_m - truth) < 1.5
    assert est.covariance.shape == (10, 10)
    assert math.isfinite(est.nis)


def test_degraded_when_fixes_stop_and_recovers():
    cfg = EkfConfig(degraded_timeout_s=1.0)
    ekf = DriftEkf(cfg, *ORIGIN)
    fixes = _fixes(20)
    _feed(ekf, fixes[:10])
    t_last = fixes[9][0]
    assert ekf.estimate(t_last + 0.9).status is EstimatorStatus.OK
    est = ekf.estimate(t_last + 1.5)
    assert est.status is EstimatorStatus.DEGRADED
    # the prediction keeps flying the command and the covariance grows
    assert est.covariance[0, 0] > ekf.estimate(t_last).covariance[0, 0]
    for t, lat, lon, alt, v in fixes[15:]:
        ekf.update_gps(t, lat, lon, alt, v_ned_mps=v)
    assert ekf.estimate(fixes[-1][0]).status is EstimatorStatus.OK


def test_duplicates_are_ignored_by_time_and_by_value():
    ekf = DriftEkf(EkfConfig(), *ORIGIN)
    fixes = _fixes(6)
    _feed(ekf, fixes)
    before = ekf.estimate(fixes[-1][0])
    t, lat, lon, alt, v = fixes[-1]
    assert ekf.update_gps(t, lat, lon, alt, v_ned_mps=v).status is UpdateStatus.DUPLICATE
    # the same fix repeated by a 10 Hz message stamped later (GLOBAL_POSITION_INT)
    assert ekf.update_gps(t + 0.1, lat, lon, alt, v_ned_mps=v).status is UpdateStatus.DUPLICATE
    after = ekf.estimate(fixes[-1][0])
    np.testing.assert_array_equal(before.p_ne_m, after.p_ne_m)
    np.testing.assert_array_equal(before.covariance, after.covariance)


def test_outlier_is_gated_and_persistent_jump_reinitialises():
    cfg = EkfConfig(reinit_after_gated=3)
    ekf = DriftEkf(cfg, *ORIGIN)
    fixes = _fixes(12)
    _feed(ekf, fixes[:8])
    t, lat, lon, alt, v = fixes[8]
    jump = _geo(pymap3d.geodetic2ned(lat, lon, alt, *ORIGIN) + np.array([40.0, 0.0, 0.0]))
    r = ekf.update_gps(t, *jump, v_ned_mps=v)
    assert r.status is UpdateStatus.GATED and r.nis > r.gate
    assert np.linalg.norm(ekf.estimate(t).p_ne_m - np.array([3.0, -1.0]) * t) < 2.0
    # a GPS that really moved by 40 m: after 3 gated fixes the filter restarts on it
    statuses = []
    for t, lat, lon, alt, v in fixes[9:12]:
        p = np.array(pymap3d.geodetic2ned(lat, lon, alt, *ORIGIN)) + np.array([40.0, 0.0, 0.0])
        statuses.append(ekf.update_gps(t, *_geo(p), v_ned_mps=v).status)
    assert statuses == [UpdateStatus.GATED, UpdateStatus.INITIALISED, UpdateStatus.ACCEPTED]


def test_out_of_order_equals_in_order():
    """Fixes and commands delivered late and shuffled (inside the history window) give exactly
    the estimate of in-order delivery."""
    fixes = _fixes(30, seed=3)
    cmds = [(0.5 + 0.1 * k, np.array([3.0 + 0.5 * math.sin(0.3 * k), -1.0])) for k in range(60)]
    events = [("c", t, c) for t, c in cmds] + [("f", f[0], f) for f in fixes]
    in_order = sorted(events, key=lambda e: e[1])
    rng = np.random.default_rng(0)
    lagged = sorted(events, key=lambda e: e[1] + (rng.uniform(0.0, 0.5) if e[0] == "f" else 0.0))

    def run(evs):
        ekf = DriftEkf(EkfConfig(), *ORIGIN)
        for kind, t, payload in evs:
            if kind == "c":
                ekf.command(t, payload)
            else:
                ekf.update_gps(t, *payload[1:4], v_ned_mps=payload[4])
        return ekf.estimate(6.5)

    a, b = run(in_order), run(lagged)
    assert lagged != in_order
    np.testing.assert_allclose(b.p_ne_m, a.p_ne_m, atol=1e-9)
    np.testing.assert_allclose(b.drift_ne_mps, a.drift_ne_mps, atol=1e-9)
    np.testing.assert_allclose(b.covariance, a.covariance, atol=1e-12)


def test_fix_older_than_history_is_stale():
    ekf = DriftEkf(EkfConfig(history_s=1.0), *ORIGIN)
    fixes = _fixes(20)
    _feed(ekf, fixes[10:])
    t, lat, lon, alt, v = fixes[0]
    assert ekf.update_gps(t, lat, lon, alt, v_ned_mps=v).status is UpdateStatus.STALE


def test_estimate_in_the_past_comes_from_history():
    ekf = DriftEkf(EkfConfig(), *ORIGIN)
    fixes = _fixes(10)
    ekf.command(0.0, np.array([3.0, -1.0]))
    snaps = []
    for t, lat, lon, alt, v in fixes:
        ekf.update_gps(t, lat, lon, alt, v_ned_mps=v)
        snaps.append(ekf.estimate(t))
    past = ekf.estimate(fixes[7][0])
    np.testing.assert_allclose(past.p_ne_m, snaps[7].p_ne_m)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(t_s=math.nan, lat_deg=0.0, lon_deg=0.0, alt_m=0.0), "t_s"),
        (dict(t_s=1.0, lat_deg=91.0, lon_deg=0.0, alt_m=0.0), "lat_deg"),
        (dict(t_s=1.0, lat_deg=0.0, lon_deg=0.0, alt_m=0.0, v_ned_mps=[1.0]), "v_ned_mps"),
    ],
)
def test_bad_input_raises_naming_the_field(kwargs, field):
    ekf = DriftEkf(EkfConfig(), *ORIGIN)
    with pytest.raises(ValueError, match=field):
        ekf.update_gps(**kwargs)
    with pytest.raises(ValueError, match="v_cmd_ned_mps"):
        ekf.command(0.0, [np.inf, 0.0])


_event = st.one_of(
    st.tuples(st.just("c"), st.floats(0.0, 3.0), st.floats(-15.0, 15.0), st.floats(-15.0, 15.0)),
    st.tuples(
        st.just("f"),
        st.floats(0.0, 3.0),
        st.floats(-200.0, 200.0),
        st.floats(-200.0, 200.0),
        st.one_of(st.none(), st.floats(-20.0, 20.0)),
    ),
)


@settings(max_examples=25, deadline=None)
@given(st.lists(_event, min_size=1, max_size=20), st.floats(0.0, 30.0))
def test_covariance_stays_symmetric_positive_definite(events, t_query):
    """Any sequence of commands and fixes (outliers, saturating commands, out of order, gaps)."""
    ekf = DriftEkf(EkfConfig(), *ORIGIN)
    for ev in events:
        if ev[0] == "c":
            ekf.command(ev[1], np.array([ev[2], ev[3]]))
        else:
            v = None if ev[4] is None else np.array([ev[4], -ev[4]])
            ekf.update_gps(ev[1], *_geo((ev[2], ev[3], -30.0)), v_ned_mps=v)
        for t in (ev[1], t_query):
            est = ekf.estimate(t)
            if est.status is EstimatorStatus.INITIALISING and np.isnan(est.covariance).all():
                continue
            p = est.covariance
            np.testing.assert_array_equal(p, p.T)
            assert np.linalg.eigvalsh(p).min() > 0.0


def test_vehicle_clock_reset_restarts_the_filter():
    """time_boot goes back (the vehicle rebooted): the filter restarts instead of calling every
    later fix stale."""
    ekf = DriftEkf(EkfConfig(clock_reset_s=10.0), *ORIGIN)
    late = [(t + 100.0, *rest) for t, *rest in _fixes(10)]
    _feed(ekf, late)
    assert ekf.estimate(late[-1][0]).status is EstimatorStatus.OK
    fresh = _fixes(5, seed=9)
    res = [ekf.update_gps(t, lat, lon, alt, v_ned_mps=v) for t, lat, lon, alt, v in fresh]
    assert res[0].status is UpdateStatus.INITIALISED
    assert all(r.status is UpdateStatus.ACCEPTED for r in res[1:])
    assert ekf.estimate(fresh[-1][0]).status is EstimatorStatus.OK


def test_first_command_resets_the_drift_to_the_wind_prior():
    """Fixes before any command (the vehicle on its own take-off controller): the drift learnt
    then is void; the first command puts drift and turbulence back to the wind prior, later
    commands only translate the drift (covariance unchanged)."""
    cfg = EkfConfig()
    ekf = DriftEkf(cfg, *ORIGIN)
    for t, lat, lon, alt, v in _fixes(40, v=(0.0, 0.0)):
        ekf.update_gps(t, lat, lon, alt, v_ned_mps=v)
    t_last = _fixes(40, v=(0.0, 0.0))[-1][0]
    before = ekf.estimate(t_last + 0.1).covariance
    g = cfg.drift_gain
    var_w = cfg.wind_prior_sigma_mps**2 + cfg.turbulence_sigma_mps**2
    assert before[4, 4] < 0.5 * g * g * var_w  # it did learn something
    c = np.array([3.0, -1.0])
    ekf.command(t_last + 0.1, c)
    est = ekf.estimate(t_last + 0.1)
    np.testing.assert_allclose(est.drift_ne_mps, -g * c)
    np.testing.assert_allclose(est.covariance[4, 4], g * g * var_w)
    np.testing.assert_allclose(est.covariance[6, 6], cfg.turbulence_sigma_mps**2)
    np.testing.assert_allclose(est.covariance[4, :4], 0.0)
    np.testing.assert_allclose(est.covariance[:4, :4], before[:4, :4])  # p, v kept
    ekf.command(t_last + 0.2, c + 1.0)
    est2 = ekf.estimate(t_last + 0.2)
    # no second reset: the v-d correlation the 0.1 s of prediction built is kept
    assert abs(est2.covariance[2, 4]) > 1e-4
    np.testing.assert_allclose(est2.drift_ne_mps - est.drift_ne_mps, -g, atol=1e-6)


def _climb_then_stop(vertical_commands: bool) -> tuple[list, float]:
    """Truth from sim_vehicle.dynamics: climb at 4.5 m/s for 10 s, then command 0 (the loop
    stops the climb at its 5 m/s^2 clip); 5 Hz GPS with 100 ms lag. Returns the update
    results after the stop and the largest altitude error there."""
    from sim_vehicle.dynamics import DynamicsParams, VehicleState, step
    from sim_vehicle.sensors import GpsParams, GpsSensor

    dyn = DynamicsParams()
    gps = GpsSensor(GpsParams(), np.random.default_rng(5))
    cfg = EkfConfig(
        vertical_velocity_gain_per_s=dyn.vertical_velocity_gain_per_s,
        vertical_accel_max_mps2=dyn.accel_z_max_mps2,
    )
    ekf = DriftEkf(cfg, *ORIGIN)
    state = VehicleState(p_ned_m=np.array([0.0, 0.0, -30.0]), landed=False)
    results, err = [], 0.0
    for k in range(1601):
        t = 0.01 * k
        c = np.array([0.0, 0.0, -4.5 if t < 10.0 else 0.0])
        if k % 10 == 0:
            ekf.command(t, c if vertical_commands else c[:2])
        for fix in gps.poll(t, state):
            res = ekf.update_gps(fix.t_sample_s, *_geo(fix.p_ned_m), v_ned_mps=fix.v_ned_mps[:2])
            if fix.t_sample_s > 10.0:
                results.append(res)
        if t > 10.0 and k % 20 == 0:
            err = max(err, abs(ekf.estimate(t).p_down_m - state.p_ned_m[2]))
        state = step(state, c, np.zeros(3), dyn, 0.01)
    return results, err


def test_vertical_commands_follow_the_end_of_a_climb():
    """With the vertical command the filter predicts the stop; nearly-constant velocity
    (2-D commands) overshoots by metres and gates fixes (the flight's t = 24 s event)."""
    res3, err3 = _climb_then_stop(vertical_commands=True)
    res2, err2 = _climb_then_stop(vertical_commands=False)
    assert all(r.status is UpdateStatus.ACCEPTED for r in res3)
    assert err3 < 1.5  # within ~1 sigma of the 1.5 m vertical GPS noise
    assert err2 > 2.0 * err3
