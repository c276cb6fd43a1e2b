"""Process and measurement models against independent computations (expm, Van Loan, FD, pymap3d)."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
import scipy.linalg as sl

from groundstation.estimation import EkfConfig, clipped, linear, measurement, process, state
from groundstation.estimation.measurement import GeodeticOrigin

CFG = EkfConfig(
    turbulence_sigma_mps=1.2, turbulence_time_constant_s=20.0, accel_noise_density_mps2_rthz=0.2
)
ORIGIN = GeodeticOrigin(lat_deg=-35.363261, lon_deg=149.165230, alt_m=584.0)


def _axis_a(cfg: EkfConfig) -> np.ndarray:
    a, g, b = cfg.response_rate_per_s, cfg.drift_gain, 1.0 / cfg.turbulence_time_constant_s
    return np.array([[0, 1, 0, 0], [0, -a, a, 0], [0, 0, 0, -g * b], [0, 0, 0, -b]], float)


@pytest.mark.parametrize("dt_s", [0.01, 0.1, 0.2, 1.7, 6.0])
def test_transition_equals_matrix_exponential(dt_s):
    a = _axis_a(CFG)
    np.testing.assert_allclose(
        linear.transition_matrix_axis(dt_s, CFG), sl.expm(a * dt_s), atol=1e-12
    )
    # the command response: augmented expm with the command as a constant input on v
    aug = np.zeros((5, 5))
    aug[:4, :4] = a
    aug[1, 4] = CFG.response_rate_per_s
    np.testing.assert_allclose(
        linear._input_axis(dt_s, CFG), sl.expm(aug * dt_s)[:4, 4], atol=1e-12
    )


@pytest.mark.parametrize("dt_s", [0.05, 0.2, 1.0, 7.3])
def test_process_noise_equals_van_loan(dt_s):
    a = _axis_a(CFG)
    gq = linear.noise_density_axis(CFG)
    m = sl.expm(np.block([[-a, gq], [np.zeros((4, 4)), a.T]]) * dt_s)
    phi = m[4:, 4:].T
    q_ref = phi @ m[:4, 4:]
    q = linear.process_noise_axis(dt_s, CFG)
    np.testing.assert_allclose(q, q_ref, rtol=1e-8, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(linear.process_noise(dt_s, CFG)) > 0.0)


def test_noise_density_is_derived_from_physical_quantities():
    """Dryden intensity sigma and correlation time tau give the Gauss-Markov PSD
    factor * 2 sigma^2 / tau: the stationary variance of the modelled turbulence is factor sigma^2."""
    q_long = linear.process_noise_axis(400.0, CFG)  # >> tau: t forgets its initial value
    expected = CFG.turbulence_psd_factor * CFG.turbulence_sigma_mps**2
    assert q_long[3, 3] == pytest.approx(expected, rel=1e-6)


def _fd_jacobian(fun, x, eps=1e-6):
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = eps
        cols.append((fun(x + dx) - fun(x - dx)) / (2 * eps))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize(
    "v_ne, c_ne",
    [
        ((1.0, -0.5), (2.0, 0.3)),  # unsaturated: closed form
        ((0.0, 0.0), (12.0, -6.0)),  # saturated: |Kp (c - v)| = 26.8 > 9.8 m/s^2, RK4
        ((8.0, 3.0), (-1.0, 2.0)),  # saturated braking
        ((5.2, 0.0), (0.0, 0.0)),  # leaves the clip within 0.1 s: the switch is located
        ((0.0, 0.0), (6.0, 0.0)),  # leaves the clip between 0.1 and 0.35 s
        ((4.0, 0.0), (0.0, 0.3)),  # unsaturated at the start, enters the clip (strong drift)
    ],
)
def test_process_jacobian_equals_finite_differences(v_ne, c_ne):
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 1.0, state.N_STATE)
    x[2:4] = v_ne
    c = np.array(c_ne)
    for dt_s in (0.1, 0.35):
        jac = process.F(x, c, dt_s, CFG)
        fd = _fd_jacobian(lambda xx, dt_s=dt_s: process.f(xx, c, dt_s, CFG), x)
        np.testing.assert_allclose(jac, fd, atol=2e-7)


@pytest.mark.parametrize(
    "step_s, atol_phi, rtol_q",
    [
        (0.01, 1e-9, 1e-3),
        # RK4 at (a h) = 0.23: transition error ~ (a h)^4 / 120 per step, measured 1.0e-5
        (clipped.CLIP_STEP_S, 3e-5, 1e-3),
    ],
)
def test_trajectory_noise_integral_equals_closed_form_when_unsaturated(step_s, atol_phi, rtol_q):
    """The step-wise RK4 tangent and corrected-trapezoid Q of the clipped path, run on an
    unsaturated trajectory (the linear branch), equal the closed form and Van Loan's integral."""
    m = clipped._clip_model(CFG)
    x8 = np.zeros(8)
    x8[2:4] = (1.0, 0.5)
    c = np.array([1.5, 0.0])
    phi, q = np.eye(8), np.zeros((8, 8))
    n = round(0.4 / step_s)
    for _ in range(n):
        x8, phi, q = clipped._rk4_accumulate(x8, c, 0.4 / n, m, False, phi, q)
    np.testing.assert_allclose(phi, linear.transition_matrix(0.4, CFG)[:8, :8], atol=atol_phi)
    np.testing.assert_allclose(q, linear.process_noise(0.4, CFG)[:8, :8], rtol=rtol_q, atol=1e-9)


def test_saturated_propagation_matches_fine_integration_of_the_loop():
    """f against an independent fine Euler integration of a_cmd = clip(Kp (c - v)) - k (v - w)."""
    x = np.zeros(state.N_STATE)
    x[4:6] = CFG.drift_gain * (np.array([3.0, -1.0]) - 0.0)  # wind (3, -1), command 0
    c = np.array([10.0, 4.0])
    x = state.change_command(x, np.zeros(2), c, CFG)
    w = state.wind_from_state(x, c, CFG)
    p, v, dt = np.zeros(2), np.zeros(2), 1e-5
    for _ in range(int(0.8 / dt)):
        a = clipped.accel_command_mps2(v, c, CFG) - CFG.drag_per_s * (v - w)
        p, v = p + v * dt, v + a * dt
    x1 = process.f(x, c, 0.8, CFG)
    np.testing.assert_allclose(x1[0:2], p, atol=1e-3)
    np.testing.assert_allclose(x1[2:4], v, atol=1e-3)


def test_steady_state_velocity_is_command_plus_drift():
    """Held command: v -> (Kp c + k w) / (Kp + k) (the simulator's closed form) = c + d."""
    w, c = np.array([4.0, -2.0]), np.array([1.5, 0.5])
    x = np.zeros(state.N_STATE)
    x[4:6] = CFG.drift_gain * (w - c)
    x1 = process.f(x, c, 30.0, CFG)
    kp, k = CFG.velocity_gain_per_s, CFG.drag_per_s
    np.testing.assert_allclose(x1[2:4], (kp * c + k * w) / (kp + k), atol=1e-9)


def test_change_command_keeps_the_wind():
    rng = np.random.default_rng(2)
    x = rng.normal(size=state.N_STATE)
    c0, c1 = np.array([1.0, 2.0]), np.array([-3.0, 0.5])
    x1 = state.change_command(x, c0, c1, CFG)
    np.testing.assert_allclose(
        state.wind_from_state(x1, c1, CFG), state.wind_from_state(x, c0, CFG)
    )


@pytest.mark.parametrize(
    "p_ned", [(0.0, 0.0, 0.0), (350.0, -1200.0, -40.0), (-8000.0, 5000.0, -300.0)]
)
def test_h_is_pymap3d_geodetic_conversion(p_ned):
    x = np.zeros(state.N_STATE)
    x[0], x[1], x[8] = p_ned
    lin = measurement.linearise(x, ORIGIN)
    lat, lon, alt = pymap3d.ned2geodetic(*p_ned, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    want = (math.radians(lat), math.radians(lon), alt)
    np.testing.assert_allclose(lin.geo, want, rtol=0, atol=2e-9)  # measured 1.1e-16 rad, 5e-10 m
    # from a seed 30 m away (the measured fix) the same point
    seed = (want[0] + 5e-6, want[1] - 3e-6, want[2] + 10.0)
    seeded = measurement.linearise(x, ORIGIN, seed_geo=seed)
    np.testing.assert_allclose(seeded.z_pred, lin.z_pred, rtol=0, atol=1e-8)
    # the scaled measurement of the true fix equals the prediction
    zm = measurement.measured_z(want, ORIGIN, None)
    np.testing.assert_allclose(zm, lin.z_pred, rtol=0, atol=1e-8)


@pytest.mark.parametrize("n_vel", [0, 2, 3])
def test_measurement_jacobian_equals_finite_differences(n_vel):
    x = np.zeros(state.N_STATE)
    x[[0, 1, 8]] = (2500.0, -3100.0, -60.0)
    x[[2, 3, 9]] = (4.0, 1.0, -0.2)
    lin = measurement.linearise(x, ORIGIN, n_vel)
    fd = _fd_jacobian(lambda xx: measurement.linearise(xx, ORIGIN, n_vel).z_pred, x, eps=1e-2)
    np.testing.assert_allclose(lin.H, fd, atol=1e-7)
    np.testing.assert_array_equal(lin.z_pred[3:], x[[2, 3, 9][:n_vel]])
    # genuinely non-linear: the Jacobian 10 km away differs from the one at the origin
    far = x.copy()
    far[0] += 1e4
    assert np.abs(measurement.linearise(far, ORIGIN, n_vel).H[:3] - lin.H[:3]).max() > 1e-4
    with pytest.raises(ValueError, match="n_velocity"):
        measurement.linearise(x, ORIGIN, 1)


def test_origin_scales_are_the_radii_of_curvature_at_the_origin():
    """s_lat, s_lon: metres per radian of latitude and longitude at the origin, so the scaled
    measurement of a point 1 m north or east of it is 1 m (to its curvature)."""
    for d_ned, row in (((1.0, 0.0, 0.0), 0), ((0.0, 1.0, 0.0), 1)):
        lat, lon, alt = pymap3d.ned2geodetic(*d_ned, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
        z = measurement.measured_z((math.radians(lat), math.radians(lon), alt), ORIGIN, None)
        assert z[row] == pytest.approx(1.0, abs=1e-6)


def test_longitude_wraps_at_the_antimeridian():
    o = GeodeticOrigin(lat_deg=10.0, lon_deg=179.9999, alt_m=0.0)
    x = np.zeros(state.N_STATE)
    x[1] = 50.0  # east, across the antimeridian
    lin = measurement.linearise(x, o)
    assert lin.geo[1] < 0.0  # wrapped to -180..
    assert lin.z_pred[1] == pytest.approx(50.0, abs=1e-3)


@pytest.mark.parametrize(
    "field, value",
    [
        ("velocity_gain_per_s", 0.0),
        ("gps_horizontal_sigma_m", -1.0),
        ("turbulence_time_constant_s", math.nan),
        ("gate_probability", 1.0),
        ("init_min_fixes", 0),
        ("turbulence_time_constant_s", 1.0 / 2.3),  # 1/tau == Kp + k_drag
    ],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        EkfConfig(**{field: value})


def test_origin_rejects_bad_latitude():
    with pytest.raises(ValueError, match="lat_deg"):
        GeodeticOrigin(lat_deg=95.0, lon_deg=0.0)


@pytest.mark.parametrize("dt_s", [0.013, 0.1, 0.6])
def test_linear_model_is_the_three_closed_forms_in_one_pass(dt_s):
    f, b, q = linear.linear_model(dt_s, CFG)
    np.testing.assert_allclose(f, linear.transition_matrix(dt_s, CFG), rtol=1e-14, atol=0)
    np.testing.assert_allclose(b, linear.input_matrix(dt_s, CFG), rtol=1e-14, atol=0)
    np.testing.assert_allclose(q, linear.process_noise(dt_s, CFG), rtol=1e-13, atol=0)
    # axes interleaved as np.kron(per_axis, I2), the vertical NCV block in rows/cols 8-9
    np.testing.assert_allclose(
        f[:8, :8], np.kron(linear.transition_matrix_axis(dt_s, CFG), np.eye(2))
    )
    np.testing.assert_allclose(q[:8, :8], np.kron(linear.process_noise_axis(dt_s, CFG), np.eye(2)))
    assert f[8, 9] == dt_s and f[8, 8] == f[9, 9] == 1.0


def _bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=float).tobytes()


@pytest.mark.parametrize(
    "cfg",
    [
        EkfConfig(),
        EkfConfig(vertical_accel_noise_density_mps2_rthz=0.0),  # Q = 0: the sign of its zeros
        EkfConfig(drag_per_s=0.0),
    ],
)
def test_vertical_flow_in_one_piece_is_the_piecewise_loop_to_the_last_bit(cfg):
    """vertical_flow's float path (one unclipped piece, the flight's common case) against the
    piece-by-piece loop it skips (``vertical._pieces``), every output bit for bit, over random
    states, commands and intervals (the flight's 0.1 / 0.2 s, its ~4e-13 s replays, longer)."""
    from groundstation.estimation import vertical

    rng = np.random.default_rng(14)
    n_fast = 0
    for _ in range(3000):
        c = rng.uniform(-6.0, 6.0)
        v0 = c + rng.uniform(-2.0, 2.0)  # the clip is at |c - v| = 1 m/s
        dt = rng.choice([3.8e-13, 0.01, 0.1, 0.10000000000000142, 0.2, 0.5, 2.0, 7.0])
        p0 = rng.uniform(-120.0, 0.0)
        got = vertical.vertical_flow(p0, v0, c, dt, cfg)
        want = vertical._pieces(float(p0), float(v0), float(c), float(dt), cfg)
        for g, w in zip(got, want, strict=True):
            assert g.shape == w.shape
            assert _bits(g) == _bits(w), (p0, v0, c, dt)
        kz, k = cfg.vertical_velocity_gain_per_s, cfg.drag_per_s
        v_inf = kz * c / (kz + k)
        a_max = cfg.vertical_accel_max_mps2
        n_fast += abs(kz * (c - v0)) <= a_max and kz * abs(c - v_inf) <= a_max
    assert 1000 < n_fast < 2000  # both paths exercised (1519 of 3000)


def test_clip_model_noise_is_kron_to_the_last_bit():
    for cfg in (CFG, EkfConfig(), EkfConfig(drag_per_s=0.0, steady_wind_walk_mps_rts=0.0)):
        want = np.kron(linear.noise_density_axis(cfg), np.eye(2))
        got = clipped._clip_model(cfg).gq
        assert _bits(got) == _bits(want)


def test_quadrature_is_remembered_read_only_and_the_same():
    for dt in (3.8e-13, 0.1, 0.10000000000000142, 0.6, 6.0):
        s, w = linear._quadrature(dt)
        s2, w2 = linear._quadrature_of(dt)
        assert _bits(s) == _bits(s2) and _bits(w) == _bits(w2)
        assert linear._quadrature(dt)[0] is s and not s.flags.writeable
