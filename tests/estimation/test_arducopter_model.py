"""The EKF's ArduCopter variant (issue 12): no drag (drift_gain 0), fixes stamped on receipt
(gps_stamp_lag_s), commands acting late (command_delay_s); each against an independent
computation (expm, DOP853, the same events shifted by hand)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sl

from groundstation.estimation import DriftEkf, EkfConfig, linear, vertical
from groundstation.frames import LocalFrame
from tests.estimation.test_clipped import _vertical_reference

# the EKF config ekf_config_for gives missions/arducopter.toml, less the adapter
CFG = EkfConfig(
    velocity_gain_per_s=1.0,
    drag_per_s=0.0,
    accel_max_mps2=5.0,
    accel_noise_density_mps2_rthz=1.0,
    turbulence_sigma_mps=0.05,
    turbulence_length_scale_m=None,
    turbulence_time_constant_s=30.0,
    gps_horizontal_sigma_m=0.05,
)
ORIGIN = (-35.36438756, 149.165230, 584.0)


@pytest.mark.parametrize("dt_s", [0.1, 0.2, 1.7])
def test_no_drag_transition_is_the_first_order_loop(dt_s):
    """g = 0: v' = Kp (c - v), drift and turbulence decoupled (expm of that system)."""
    a = np.array([[0, 1, 0, 0], [0, -1.0, 1.0, 0], [0, 0, 0, 0], [0, 0, 0, -1 / 30.0]])
    np.testing.assert_allclose(
        linear.transition_matrix_axis(dt_s, CFG), sl.expm(a * dt_s), atol=1e-12
    )
    aug = np.zeros((5, 5))
    aug[:4, :4] = a
    aug[1, 4] = 1.0
    np.testing.assert_allclose(
        linear._input_axis(dt_s, CFG), sl.expm(aug * dt_s)[:4, 4], atol=1e-12
    )
    q = linear.process_noise_axis(dt_s, CFG)
    assert q[2, 2] == 0.0 and q[0, 2] == 0.0  # no drift noise: the drift stays put
    assert q[1, 1] > 0.0  # the unmodelled acceleration


@pytest.mark.parametrize("v0, c", [(-4.9, 0.0), (0.5, -3.0), (0.2, 0.0)])
@pytest.mark.parametrize("dt_s", [0.1, 0.5, 2.0])
def test_vertical_flow_without_drag_matches_dop853(v0, c, dt_s):
    """The clipped piece without drag is constant acceleration (no 1/k)."""
    x_ref, q_ref, _ = _vertical_reference(-100.0, v0, c, dt_s, CFG)
    x, _, q = vertical.vertical_flow(-100.0, v0, c, dt_s, CFG)
    np.testing.assert_allclose(x, x_ref, atol=1e-9)
    np.testing.assert_allclose(q, q_ref, rtol=1e-7, atol=1e-12)


def _flight(ekf: DriftEkf, fix_shift_s: float, cmd_shift_s: float) -> list:
    """A turn at 8 m/s: commands at 10 Hz, fixes at 5 Hz, each fix delivered 0.26 s late."""
    frame = LocalFrame(lat_deg=ORIGIN[0], lon_deg=ORIGIN[1], alt_m=ORIGIN[2])
    out, events = [], []
    for k in range(100):
        t = 0.1 * k
        events.append((t, "cmd", t, np.array([8.0 * math.cos(0.1 * t), 8.0 * math.sin(0.1 * t)])))
    for k in range(50):
        t = 0.2 * k
        p = np.array([8.0 * t, 0.4 * t * t, -30.0])
        lat, lon, alt = frame.to_geodetic(*p)
        events.append((t + 0.26, "fix", t, (lat, lon, alt, np.array([8.0, 0.8 * t]))))
    for _, kind, t, x in sorted(events, key=lambda e: e[0]):
        if kind == "cmd":
            ekf.command(t + cmd_shift_s, x)
        else:
            r = ekf.update_gps(t + fix_shift_s, *x[:3], v_ned_mps=x[3])
            out.append((r.t_s, r.status, r.nis))
    e = ekf.estimate(10.0)
    return out, np.concatenate([e.p_ne_m, e.v_ne_mps, e.covariance.ravel()])


def test_stamp_lag_and_command_delay_are_pure_time_shifts():
    """A fix stamped L late with gps_stamp_lag_s = L, and a command acting D late with
    command_delay_s = D, give the filter fed the shifted times by hand (to rounding: t + L - L
    is not t in floating point)."""
    shifted = DriftEkf(replace(CFG, gps_stamp_lag_s=0.1, command_delay_s=0.165), *ORIGIN)
    by_hand = DriftEkf(CFG, *ORIGIN)
    a, xa = _flight(shifted, fix_shift_s=0.1, cmd_shift_s=0.0)
    b, xb = _flight(by_hand, fix_shift_s=0.0, cmd_shift_s=0.165)
    assert [s for _, s, _ in a] == [s for _, s, _ in b]
    np.testing.assert_allclose([t for t, _, _ in a], [t for t, _, _ in b], atol=1e-12)
    np.testing.assert_allclose([n for _, _, n in a[1:]], [n for _, _, n in b[1:]], rtol=1e-6)
    np.testing.assert_allclose(xa, xb, rtol=1e-7, atol=1e-9)
    assert a[0][0] == 0.0  # results carry the sample time


def test_hovering_noise_free_gps_repeats_are_fixes_not_duplicates():
    """ArduPilot SITL's GPS has no noise: hovering, every fix has the same values."""
    for by_value, expect in ((True, "duplicate"), (False, "accepted")):
        ekf = DriftEkf(replace(CFG, duplicate_by_value=by_value), *ORIGIN)
        statuses = [
            ekf.update_gps(0.2 * k, ORIGIN[0], ORIGIN[1], 614.0).status.value for k in range(6)
        ]
        assert statuses[0] == "initialised" and set(statuses[1:]) == {expect}


def test_wind_is_not_observable_without_drag():
    ekf = DriftEkf(CFG, *ORIGIN)
    ekf.update_gps(0.0, ORIGIN[0], ORIGIN[1], 614.0)
    e = ekf.estimate(0.1)
    assert np.all(np.isnan(e.wind_ne_mps)) and np.all(np.isfinite(e.p_ne_m))
