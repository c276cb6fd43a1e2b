"""groundstation.frames against pymap3d, computed independently (its own functions, or finite
differences of them): the float path the EKF uses must be the same geodesy as the array path."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from pymap3d.ecef import enu2uvw
from pymap3d.rcurve import meridian, transverse

from groundstation import frames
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
        frames.geodetic_to_ecef_m(lat, lon, alt_m), ref, rtol=0, atol=2e-9
    )  # measured 0: 2 ulp at 6.4e6 m


@pytest.mark.parametrize("lat_deg", [-89.0, -35.36, 0.0, 45.0, 71.0])
def test_radii_of_curvature_are_pymap3d(lat_deg):
    m, n = frames.radii_of_curvature_m(math.radians(lat_deg))
    # measured 2.2e-16 relative (1 ulp); 1e-15 allowed
    assert m == pytest.approx(meridian(lat_deg), rel=1e-15)
    assert n == pytest.approx(transverse(lat_deg), rel=1e-15)


@pytest.mark.parametrize("lat_deg, lon_deg, alt_m", GEODETIC)
def test_ned_axes_are_pymap3d_rotation(lat_deg, lon_deg, alt_m):
    axes = frames.ned_axes_in_ecef(math.radians(lat_deg), math.radians(lon_deg))
    for col, enu in enumerate([(0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)]):  # N, E, D
        np.testing.assert_allclose(
            axes[:, col], enu2uvw(*enu, lat_deg, lon_deg), atol=1e-15
        )  # measured 0


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("p_ned_m", POINTS_NED_M)
def test_float_path_is_pymap3d(frame, p_ned_m):
    o = frame
    lat_deg, lon_deg, alt_m = pymap3d.ned2geodetic(*p_ned_m, o.lat_deg, o.lon_deg, o.alt_m)
    want_rad = (math.radians(lat_deg), math.radians(lon_deg), alt_m)
    # exact pymap3d in radians
    np.testing.assert_allclose(
        o.to_geodetic_rad(p_ned_m), want_rad, rtol=0, atol=1e-15
    )  # measured 2.2e-16
    # geodetic -> NED by the fixed rotation: pymap3d.geodetic2ned
    ned = o.ned_of_geodetic_rad(*want_rad)
    np.testing.assert_allclose(ned, p_ned_m, rtol=0, atol=1e-8)  # measured 1.8e-9 m
    # Newton from a seed ~30 m and 10 m off lands on pymap3d's point (in metres: NED)
    seed = (want_rad[0] + 5e-6, want_rad[1] - 3e-6, want_rad[2] + 10.0)
    got = o.to_geodetic_near_rad(np.asarray(p_ned_m, float), seed)
    back = pymap3d.geodetic2ned(
        math.degrees(got[0]), math.degrees(got[1]), got[2], o.lat_deg, o.lon_deg, o.alt_m
    )
    assert np.linalg.norm(np.subtract(back, p_ned_m)) < frames.NEWTON_TOL_M
    # the array path is pymap3d in degrees, both ways and vectorised
    np.testing.assert_allclose(o.to_geodetic(*p_ned_m), (lat_deg, lon_deg, alt_m), atol=0)
    np.testing.assert_allclose(o.to_ned(lat_deg, lon_deg, alt_m), p_ned_m, atol=1e-8)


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
    geo = o.to_geodetic_rad(p_ned_m)
    jac = o.geodetic_rad_per_ned(*geo)
    eps = 1.0  # metres; central differences of pymap3d.ned2geodetic
    fd = np.empty((3, 3))
    for k in range(3):
        dp = np.zeros(3)
        dp[k] = eps
        hi = np.array(o.to_geodetic_rad(np.add(p_ned_m, dp)))
        lo = np.array(o.to_geodetic_rad(np.subtract(p_ned_m, dp)))
        fd[:, k] = (hi - lo) / (2.0 * eps)
    np.testing.assert_allclose(
        jac[:2], fd[:2], rtol=0, atol=2e-15
    )  # rad/m (entries ~1.6e-7); measured 2.3e-16
    np.testing.assert_allclose(jac[2], fd[2], rtol=0, atol=4e-9)  # m/m; measured 4.0e-10
