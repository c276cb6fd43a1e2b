"""LocalFrame.to_ned's one-point path (floats in: every telemetry record) is pymap3d's
geodetic2ned to its rounding (~1e-9 m), shape and dtype included, and arrays take pymap3d."""

from __future__ import annotations

import numpy as np
import pymap3d

from groundstation.frames import LocalFrame


def test_one_point_to_ned_is_pymap3d():
    rng = np.random.default_rng(2)
    worst = 0.0
    for lat0, lon0, h0 in [
        (-35.363261, 149.16523, 584.0),
        (51.5, -0.1, 10.0),
        (0.0, 179.9, 0.0),
        (-88.5, 10.0, 3000.0),
    ]:
        f = LocalFrame(lat_deg=lat0, lon_deg=lon0, alt_m=h0)
        for sc in (1e-6, 1e-3, 1e-1):
            lats = np.clip(lat0 + rng.normal(size=300) * sc, -90, 90).tolist()
            lons = (lon0 + rng.normal(size=300) * sc).tolist()
            alts = (h0 + rng.normal(size=300) * 100).tolist()
            for lat, lon, alt in zip(lats, lons, alts, strict=True):
                want = np.array(pymap3d.geodetic2ned(lat, lon, alt, lat0, lon0, h0), float)
                got = f.to_ned(lat, lon, alt)
                assert got.shape == want.shape == (3,) and got.dtype == want.dtype
                worst = max(worst, float(np.abs(got - want).max()))
    assert worst < 1e-8  # metres, out to ~10 km; measured 1.4e-9


def test_arrays_take_the_vectorised_path():
    f = LocalFrame(lat_deg=-35.0, lon_deg=149.0, alt_m=500.0)
    lat, lon, alt = np.array([-35.0, -35.001]), np.array([149.0, 149.002]), np.array([500.0, 600.0])
    got = f.to_ned(lat, lon, alt)
    assert got.shape == (2, 3)
    for i in range(2):
        want = pymap3d.geodetic2ned(lat[i], lon[i], alt[i], -35.0, 149.0, 500.0)
        np.testing.assert_array_equal(got[i], np.array(want, float))
        one = f.to_ned(float(lat[i]), float(lon[i]), float(alt[i]))
        np.testing.assert_allclose(one, got[i], rtol=0, atol=1e-8)
