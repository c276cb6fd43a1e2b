"""Wind models: steady direction convention, Dryden statistics vs MIL-F-8785C, 1-cosine gusts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_vehicle.wind import (
    CombinedWind,
    DrydenTurbulence,
    GustEvent,
    Gusts,
    SteadyWind,
    dryden_low_altitude,
    ned_to_wind_from,
)


def test_steady_wind_comes_from_its_direction():
    w = SteadyWind(speed_mps=4.0, from_deg=270.0).sample(0.0, np.zeros(3))
    assert np.allclose(w, [0.0, 4.0, 0.0], atol=1e-12)  # westerly blows towards the east
    w = SteadyWind(speed_mps=3.0, from_deg=0.0).sample(0.0, np.zeros(3))
    assert np.allclose(w, [-3.0, 0.0, 0.0], atol=1e-12)
    for d in (0.0, 45.0, 123.0, 359.0):
        got = ned_to_wind_from(SteadyWind(speed_mps=2.0, from_deg=d).wind_ned_mps)
        assert got[0] == pytest.approx(d, abs=1e-9) and got[1] == pytest.approx(2.0)


def test_mil_f_8785c_scales_by_hand():
    h_ft = 100.0 / 0.3048
    sc = dryden_low_altitude(100.0, 1.0)
    assert sc.l_w_m == pytest.approx(100.0)
    assert sc.l_u_m == pytest.approx(h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048)
    assert sc.sigma_u_mps == pytest.approx(1.0 / (0.177 + 0.000823 * h_ft) ** 0.4)
    assert sc.sigma_w_mps == 1.0 and sc.sigma_v_mps == sc.sigma_u_mps


def _autocorr(x: np.ndarray, max_lag: int) -> np.ndarray:
    x = x - x.mean()
    n = len(x)
    f = np.fft.rfft(x, 2 * n)
    r = np.fft.irfft(f * np.conj(f))[:max_lag] / np.arange(n, n - max_lag, -1)
    return r / r[0]


def _crossing_time(rho: np.ndarray, level: float, dt: float) -> float:
    k = int(np.argmax(rho < level))
    # linear interpolation between k-1 and k
    return dt * (k - 1 + (rho[k - 1] - level) / (rho[k - 1] - rho[k]))


def test_dryden_std_and_correlation_time_match_the_model_within_10_percent():
    dt, n, v_air, alt = 0.05, 80_000, 40.0, 20.0
    turb = DrydenTurbulence(
        sigma_w_mps=1.0,
        rng=np.random.default_rng(7),
        mean_from_deg=0.0,
        mean_wind_ned_mps=np.array([-v_air, 0.0, 0.0]),
    )
    p = np.array([0.0, 0.0, -alt])
    x = np.array([turb.sample(k * dt, p, np.zeros(3)) for k in range(n)])
    sc = dryden_low_altitude(alt, 1.0)
    # mean wind from north: u (along the wind) is -north, v (right of it) is -east.
    u, v, w = -x[:, 0], -x[:, 1], x[:, 2]
    for series, sigma, length, level in (
        (u, sc.sigma_u_mps, sc.l_u_m, math.exp(-1.0)),  # rho_u(T) = e^-1
        (v, sc.sigma_v_mps, sc.l_v_m, 0.5 * math.exp(-1.0)),  # rho_v(T) = (1 - 1/2) e^-1
        (w, sc.sigma_w_mps, sc.l_w_m, 0.5 * math.exp(-1.0)),
    ):
        t_model = length / v_air
        assert np.std(series) == pytest.approx(sigma, rel=0.10)
        rho = _autocorr(series, int(5 * t_model / dt) + 2)
        assert _crossing_time(rho, level, dt) == pytest.approx(t_model, rel=0.10)
    # Independent check of the second-order shape: rho(tau) = (1 - tau/2T) e^(-tau/T) at 2T.
    t_w = sc.l_w_m / v_air
    rho_w = _autocorr(w, int(3 * t_w / dt))
    assert rho_w[int(round(2 * t_w / dt))] == pytest.approx(0.0, abs=0.05)


def test_dryden_is_reproducible_and_off_at_zero():
    def run(seed):
        t = DrydenTurbulence(sigma_w_mps=0.5, rng=np.random.default_rng(seed))
        return np.array(
            [t.sample(0.1 * k, np.array([0, 0, -50.0]), np.zeros(3)) for k in range(50)]
        )

    assert np.array_equal(run(1), run(1)) and not np.array_equal(run(1), run(2))
    off = DrydenTurbulence(sigma_w_mps=0.0, rng=np.random.default_rng(0))
    assert off.sample(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


def test_one_minus_cosine_gust_shape():
    g = GustEvent(start_s=10.0, duration_s=4.0, peak_ned_mps=(2.0, -1.0, 0.0))
    assert g.value(9.99) == (0.0, 0.0, 0.0) and g.value(14.01) == (0.0, 0.0, 0.0)
    assert np.allclose(g.value(12.0), [2.0, -1.0, 0.0])
    assert np.allclose(g.value(11.0), [1.0, -0.5, 0.0])
    ts = np.linspace(10.0, 14.0, 4001)
    integral = np.trapezoid([g.value(t)[0] for t in ts], ts)
    assert integral == pytest.approx(2.0 * 4.0 / 2.0, rel=1e-4)


def test_random_gusts_arrive_at_their_rate():
    rng = np.random.default_rng(3)
    gusts = Gusts(rate_hz=0.2, amp_mps=3.0, duration_s=1.0, rng=rng)
    seen = {}
    for k in range(20_000):
        gusts.sample(0.1 * k, np.zeros(3))
        seen.update((e.start_s, e) for e in gusts.events)
    assert len(seen) == pytest.approx(0.2 * 2000.0, rel=0.15)  # Poisson: sd ~ 5 %
    for e in seen.values():
        assert math.hypot(*e.peak_ned_mps[:2]) == pytest.approx(3.0) and e.peak_ned_mps[2] == 0.0
        assert e.duration_s == 1.0


def test_combined_wind_lags_steady_changes_with_tc():
    cw = CombinedWind(steady=SteadyWind(speed_mps=0.0), tc_s=2.0)
    cw.sample(0.0, np.zeros(3))
    cw.set_steady(SteadyWind(speed_mps=4.0, from_deg=180.0))  # from the south: towards north
    w = cw.sample(2.0, np.zeros(3))
    assert w[0] == pytest.approx(4.0 * (1.0 - math.exp(-1.0)), rel=1e-9)


def test_dryden_normals_drawn_in_blocks_are_those_drawn_per_sample():
    """The filter draws its normals NORMALS_BLOCK samples at a time: the same numbers, in the same
    order, as one standard_normal(5) per sample (so the same wind digit for digit)."""
    from sim_vehicle.wind import NORMALS_BLOCK

    t = DrydenTurbulence(sigma_w_mps=0.5, rng=np.random.default_rng(3))
    drawn = [t._normals() for _ in range(3 * NORMALS_BLOCK + 7)]
    ref = np.random.default_rng(3)
    ref.standard_normal(5)  # the stationary start: _xu, _xv, _xw (1 + 2 + 2)
    assert drawn == [ref.standard_normal(5).tolist() for _ in range(len(drawn))]
