"""The hover wind estimator (estimation/wind.py) against closed forms and synthetic truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from groundstation.drag import G_MPS2, DragLaw
from groundstation.estimation.wind import (
    FlightWind,
    HoverWind,
    air_velocity_ne_mps,
    specific_force_ne_mps2,
    speed_from_deg,
    wind_from_hover_ne_mps,
)
from groundstation.planning.dynamics import ARDUCOPTER_SITL_DRAG
from groundstation.planning.problem import wind_ne_mps

LAWS = [DragLaw(0.3), ARDUCOPTER_SITL_DRAG, DragLaw(0.0, 0.05)]


def _attitude_for(force_ne, yaw_rad):
    """(roll, pitch) whose thrust gives the horizontal specific force ``force_ne`` at yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    f_fwd = c * force_ne[0] + s * force_ne[1]
    f_right = -s * force_ne[0] + c * force_ne[1]
    pitch = -math.atan(f_fwd / G_MPS2)
    roll = math.atan(f_right * math.cos(pitch) / G_MPS2)
    return roll, pitch


@pytest.mark.parametrize("roll,pitch,yaw", [(0.1, -0.2, 0.0), (-0.3, 0.25, 2.0), (0.05, 0.4, -2.7)])
def test_specific_force_matches_a_rotation_matrix(roll, pitch, yaw):
    # independent: scipy's ZYX rotation of the body's thrust axis (-z), scaled to hold g
    d = Rotation.from_euler("ZYX", [yaw, pitch, roll]).apply([0.0, 0.0, -1.0])
    expected = G_MPS2 * d[:2] / (-d[2])
    assert np.allclose(specific_force_ne_mps2(roll, pitch, yaw), expected, atol=1e-12)


@pytest.mark.parametrize("law", LAWS)
def test_drag_law_inverse(law):
    for a in (0.0, 1e-9, 0.3, 2.0, 5.66, 9.8):
        assert law.accel_mps2(law.airspeed_mps(a)) == pytest.approx(a, rel=1e-12, abs=1e-15)


def test_arducopter_sitl_drag_through_its_measured_points():
    # the still-air top speed (../shared/ardupilot-sitl/README.md) and the hover in 2.83 m/s
    law = ARDUCOPTER_SITL_DRAG
    assert law.top_airspeed_mps(math.radians(30)) == pytest.approx(10.3, abs=0.02)
    assert law.accel_mps2(2.83) == pytest.approx(0.94, abs=0.005)
    assert law.top_airspeed_mps(math.radians(45)) == pytest.approx(15.2, rel=0.05)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("speed,from_deg", [(0.5, 0.0), (4.0, 120.0), (8.0, 250.0), (12.0, 33.0)])
@pytest.mark.parametrize("yaw", [0.0, 1.3, -2.9])
def test_hover_attitude_gives_the_wind(law, speed, from_deg, yaw):
    w = np.array(wind_ne_mps(speed, from_deg))
    # the hover's balance: thrust = -drag on v_air = -w, i.e. D(|w|) against the wind
    force = -law.accel_mps2(speed) * w / speed
    roll, pitch = _attitude_for(force, yaw)
    assert np.allclose(specific_force_ne_mps2(roll, pitch, yaw), force, atol=1e-9)
    assert np.allclose(wind_from_hover_ne_mps(roll, pitch, yaw, (0, 0), law), w, atol=1e-9)


def test_moving_and_accelerating_sample():
    law, w = ARDUCOPTER_SITL_DRAG, np.array([-2.0, 3.0])
    v, a = np.array([1.5, -0.5]), np.array([0.4, 0.2])
    v_air = v - w
    force = a + law.accel_mps2(np.hypot(*v_air)) * v_air / np.hypot(*v_air)
    roll, pitch = _attitude_for(force, 0.7)
    assert np.allclose(wind_from_hover_ne_mps(roll, pitch, 0.7, v, law, a), w, atol=1e-9)
    assert np.allclose(air_velocity_ne_mps(force - a, law), v_air, atol=1e-9)
    assert np.array_equal(air_velocity_ne_mps((0.0, 0.0), law), np.zeros(2))


def test_speed_from_deg_inverts_the_planners_wind():
    for speed, deg in [(4.0, 120.0), (8.0, 0.0), (1.0, 359.0), (3.0, 270.0)]:
        s, d = speed_from_deg(wind_ne_mps(speed, deg))
        assert s == pytest.approx(speed)
        assert (d - deg + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-9)
    assert speed_from_deg((0.0, 0.0)) == (0.0, 0.0)


def test_hover_average_in_turbulence_is_within_its_error():
    rng = np.random.default_rng(3)
    law, w = ARDUCOPTER_SITL_DRAG, np.array(wind_ne_mps(4.0, 120.0))
    est = HoverWind(law)
    for _ in range(400):
        gust = w + rng.normal(0.0, 1.0, 2)  # 1 m/s turbulence
        s = float(np.hypot(*gust))
        roll, pitch = _attitude_for(-law.accel_mps2(s) * gust / s, 0.3)
        drift = rng.normal(0.0, 0.1, 2)  # the position loop's small motions
        assert est.add_attitude(roll + rng.normal(0, 0.002), pitch, 0.3, drift)
    e = est.estimate()
    assert e.n_samples == 400 and e.source == "attitude"
    err = np.subtract(e.wind_ne_mps, w)
    # the drag law is convex: gusts bias the mean of D^-1 a little; within 0.15 m/s and 5 sigma
    assert np.all(np.abs(err) < np.maximum(5 * np.array(e.sigma_ne_mps), 0.15))
    assert e.speed_mps == pytest.approx(4.0, abs=0.2)
    assert abs(e.from_deg - 120.0) < 3.0
    assert not e.moved_from(e, 0.1) and e.moved_from(None, 0.1)


def test_hover_skips_what_it_cannot_use():
    est = HoverWind(DragLaw(0.3), max_speed_mps=1.0)
    assert not est.add_attitude(0.1, 0.1, 0.0, (2.0, 0.0))  # moving: not a hover
    assert not est.add_attitude(math.nan, 0.1, 0.0, (0.0, 0.0))
    assert est.add_attitude(0.1, 0.1, 0.0, (0.0, 0.0))
    assert est.estimate() is None  # one sample: no error bar
    assert est.add_attitude(0.1, 0.1, 0.0, (0.2, 0.0)) and est.count("attitude") == 2
    e = est.estimate()
    w0 = wind_from_hover_ne_mps(0.1, 0.1, 0.0, (0, 0), DragLaw(0.3))
    assert e.wind_ne_mps == pytest.approx((w0[0] + 0.1, w0[1]))  # the mean
    assert e.sigma_ne_mps == pytest.approx((0.1, 0.0), abs=1e-12)


@pytest.mark.parametrize("args", [(-0.1, 0.0), (math.nan, 0.0), (0.0, 0.0), (0.1, math.inf)])
def test_drag_law_rejects_bad_coefficients(args):
    with pytest.raises(ValueError, match="DragLaw"):
        DragLaw(*args)


# ----------------------------------------------------------------------------- in flight
def _flight_samples(law, wind_of_t, t_end_s=40.0, dt_s=0.1, yaw_of_t=lambda t: 0.5):
    """A manoeuvring flight: v(t) closed form (two sinusoids, up to 6 m/s and 2.4 m/s^2), the
    thrust that balances its acceleration and the drag on its air velocity, as attitudes."""
    for t in np.arange(0.0, t_end_s, dt_s):
        v = np.array([6.0 * math.sin(0.4 * t), 4.0 * math.cos(0.3 * t)])
        a = np.array([2.4 * math.cos(0.4 * t), -1.2 * math.sin(0.3 * t)])
        v_air = v - np.asarray(wind_of_t(t))
        s = float(np.hypot(*v_air))
        force = a + law.accel_mps2(s) * v_air / s
        yaw = yaw_of_t(t)
        roll, pitch = _attitude_for(force, yaw)
        yield t, roll, pitch, yaw, v


@pytest.mark.parametrize("law", LAWS)
def test_flight_wind_recovers_a_steady_wind_while_manoeuvring(law):
    w = np.array(wind_ne_mps(5.0, 300.0))
    est = FlightWind(law, window_s=15.0, accel_span_s=1.0)
    assert est.estimate() is None
    for sample in _flight_samples(law, lambda t: w, yaw_of_t=lambda t: 0.1 * t):
        est.add(*sample)
    e = est.estimate()
    # the central difference over 1 s of these sinusoids is within (0.4 s)^2/6 * 2.4 m/s^2
    # = 0.064 m/s^2 of the acceleration: a few cm/s of wind
    assert math.dist(e.wind_ne_mps, w) < 0.1, e
    assert est.span_s() == pytest.approx(15.0, abs=0.11)
    assert e.n_samples == pytest.approx(151, abs=1) and e.source == "attitude in flight"
    assert e.gust_mps < 0.1  # every sample right, not only their mean
    # ignoring the acceleration (the hover's assumption): each sample off by up to metres/s
    hover_only = [
        wind_from_hover_ne_mps(r, p, y, v, law)
        for _, r, p, y, v in _flight_samples(law, lambda t: w)
    ]
    assert max(math.dist(x, w) for x in hover_only) > 1.0


def test_flight_wind_follows_a_step_within_its_window():
    law = DragLaw(0.3)
    w0, w1 = np.array(wind_ne_mps(2.0, 0.0)), np.array(wind_ne_mps(6.0, 120.0))
    est = FlightWind(law, window_s=10.0)
    estimates = {}
    for sample in _flight_samples(law, lambda t: w0 if t < 20.0 else w1):
        est.add(*sample)
        estimates[round(sample[0], 1)] = est.estimate()
    assert math.dist(estimates[19.0].wind_ne_mps, w0) < 0.05
    mid = estimates[25.5].wind_ne_mps  # about half the window in the new wind
    assert math.dist(mid, 0.5 * (w0 + w1)) < 0.6
    assert math.dist(estimates[31.0].wind_ne_mps, w1) < 0.05  # the window all after the step


def test_flight_wind_skips_non_finite_samples_and_rejects_a_bad_window():
    est = FlightWind(DragLaw(0.3))
    est.add(0.0, math.nan, 0.0, 0.0, (0.0, 0.0))
    est.add(0.1, 0.0, 0.0, 0.0, (math.inf, 0.0))
    assert est.estimate() is None and est.span_s() == 0.0
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="FlightWind.window_s"):
            FlightWind(DragLaw(0.3), window_s=bad)


def test_spread_of_the_samples_is_their_standard_deviation():
    rng = np.random.default_rng(5)
    law, w = DragLaw(0.3), np.array([3.0, -1.0])
    est = HoverWind(law)
    winds = w + rng.normal(0.0, [0.8, 0.6], size=(2000, 2))
    for g in winds:
        s = float(np.hypot(*g))
        roll, pitch = _attitude_for(-law.accel_mps2(s) * g / s, 0.0)
        est.add_attitude(roll, pitch, 0.0, (0.0, 0.0))
    e = est.estimate()
    # independent: numpy's per-axis standard deviation of the winds fed in
    assert e.gust_mps == pytest.approx(float(np.hypot(*winds.std(axis=0, ddof=1))), rel=1e-6)
    assert e.gust_mps == pytest.approx(1.0, abs=0.05)
    assert e.as_dict()["gust_mps"] == round(e.gust_mps, 4)
