"""The float geodesy (wgs84_ned, through groundstation.frames.LocalFrame) against pymap3d,
computed independently (its own functions, or finite differences of them)."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

import wgs84_ned
from groundstation.frames import LocalFrame

CMAC = LocalFrame(lat_deg=-35.363261, lon_deg=149.165230, alt_m=584.0)
FRAMES = [CMAC, LocalFrame(lat_deg=71.0, lon_deg=-179.99, alt_m=-20.0)]
# NED points from the origin out to 10 km, and one below the ground
POINTS_NED_M = [
    (0.0, 0.0, 0.0),
    (350.0, -1200.0, -40.0),
    (-8000.0, 5000.0, -300.0),
    (10.0, 9e3, 50),
]
GEODETIC = [(-35.36, 149.17, 584.0), (0.0, -179.9, -50.0), (71.0, 25.0, 9e3), (-89.0, 0.0, 0.0)]


@pytest.mark.parametrize("lat_deg, lon_deg, alt_m", GEODETIC)
def test_geodetic_to_ecef_is_pymap3d(lat_deg, lon_deg, alt_m):
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    ref = pymap3d.geodetic2ecef(lat, lon, alt_m, deg=False)
    np.testing.assert_allclose(
        wgs84_ned.geodetic_to_ecef_m(lat, lon, alt_m), ref, rtol=0, atol=2e-9
    )  # measured 0: 2 ulp at 6.4e6 m


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("p_ned_m", POINTS_NED_M)
def test_float_path_is_pymap3d(frame, p_ned_m):
    o = frame
    lat_deg, lon_deg, alt_m = pymap3d.ned2geodetic(*p_ned_m, o.lat_deg, o.lon_deg, o.alt_m)
    want_rad = (math.radians(lat_deg), math.radians(lon_deg), alt_m)
    # NED -> geodetic (Newton from the origin, and from a seed ~30 m and 10 m off)
    for seed in (None, (want_rad[0] + 5e-6, want_rad[1] - 3e-6, want_rad[2] + 10.0)):
        got = o.ned.geodetic_of(*p_ned_m, seed)
        np.testing.assert_allclose(got[:2], want_rad[:2], rtol=0, atol=1e-15)  # measured 4.4e-16
        assert got[2] == pytest.approx(alt_m, abs=1e-8)  # measured 8.4e-10 m
    # geodetic -> NED: pymap3d.geodetic2ned, and the frame's one-point path
    ned = o.ned.ned_of(*want_rad)
    np.testing.assert_allclose(ned, p_ned_m, rtol=0, atol=1e-8)  # measured 1.8e-9 m
    np.testing.assert_allclose(o.to_ned(lat_deg, lon_deg, alt_m), p_ned_m, rtol=0, atol=1e-8)
    # the array path is pymap3d in degrees, both ways
    np.testing.assert_allclose(o.to_geodetic(*p_ned_m), (lat_deg, lon_deg, alt_m), atol=0)


def test_newton_far_away_is_the_exact_inverse_of_pymap3d_geodetic2ned():
    """100 km out and 50 km up, pymap3d's own ned2geodetic (You's closed form) is ~5e-5 m off;
    the Newton's point goes back through pymap3d.geodetic2ned (exact) to its rounding."""
    rng = np.random.default_rng(1)
    o = CMAC
    for p in rng.normal(size=(200, 3)) * (1e5, 1e5, 5e4):
        lat, lon, alt = o.ned.geodetic_of(*p.tolist())
        back = pymap3d.geodetic2ned(
            math.degrees(lat), math.degrees(lon), alt, o.lat_deg, o.lon_deg, o.alt_m
        )
        assert math.dist(back, p) < 1e-8  # measured 4e-9 m


def test_array_path_is_vectorised():
    p = np.array(POINTS_NED_M)
    geo = CMAC.to_geodetic(p[:, 0], p[:, 1], p[:, 2])
    assert geo.shape == (len(p), 3)
    for row, q in zip(geo, p, strict=True):
        np.testing.assert_array_equal(row, CMAC.to_geodetic(*q))
    np.testing.assert_allclose(CMAC.to_ned(geo[:, 0], geo[:, 1], geo[:, 2]), p, atol=1e-8)


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("p_ned_m", POINTS_NED_M)
def test_geodetic_jacobian_equals_finite_differences_of_pymap3d(frame, p_ned_m):
    o = frame

    def geodetic_rad(p):
        lat, lon, alt = pymap3d.ned2geodetic(*p, o.lat_deg, o.lon_deg, o.alt_m)
        return np.array([math.radians(lat), math.radians(lon), alt])

    geo = geodetic_rad(p_ned_m)
    jac = np.array(o.ned.geodetic_per_ned(*geo)).reshape(3, 3)
    eps = 1.0  # metres; central differences of pymap3d.ned2geodetic
    fd = np.empty((3, 3))
    for k in range(3):
        dp = np.zeros(3)
        dp[k] = eps
        fd[:, k] = (geodetic_rad(np.add(p_ned_m, dp)) - geodetic_rad(np.subtract(p_ned_m, dp))) / (
            2.0 * eps
        )
    np.testing.assert_allclose(
        jac[:2], fd[:2], rtol=0, atol=2e-15
    )  # rad/m (entries ~1.6e-7); measured 2.3e-16
    np.testing.assert_allclose(jac[2], fd[2], rtol=0, atol=4e-9)  # m/m; measured 4.0e-10


def test_origin_near_a_pole_is_rejected():
    with pytest.raises(ValueError, match="latitude"):
        LocalFrame(lat_deg=89.5, lon_deg=0.0, alt_m=0.0)
