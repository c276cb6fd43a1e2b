"""LocalFrame.to_ned's one-point path (floats in: every telemetry record) is pymap3d's
geodetic2ned to the last bit, shape and dtype included (issue 14)."""

from __future__ import annotations

import numpy as np
import pymap3d

from groundstation.frames import LocalFrame


def test_one_point_to_ned_is_pymap3d_to_the_last_bit():
    rng = np.random.default_rng(2)
    for lat0, lon0, h0 in [(-35.363261, 149.16523, 584.0), (51.5, -0.1, 10.0), (0.0, 179.9, 0.0),
                           (-89.5, 10.0, 3000.0)]:  # fmt: skip
        f = LocalFrame(lat_deg=lat0, lon_deg=lon0, alt_m=h0)
        for sc in (1e-6, 1e-3, 1.0):
            lats = np.clip(lat0 + rng.normal(size=500) * sc, -90, 90).tolist()
            lons = (lon0 + rng.normal(size=500) * sc).tolist()
            alts = (h0 + rng.normal(size=500) * 100).tolist()
            for lat, lon, alt in zip(lats, lons, alts, strict=True):
                n, e, d = pymap3d.geodetic2ned(lat, lon, alt, lat0, lon0, h0)
                want = np.stack([np.asarray(x, float) for x in (n, e, d)], axis=-1)
                got = f.to_ned(lat, lon, alt)
                assert got.shape == want.shape == (3,) and got.dtype == want.dtype
                assert np.array_equal(got, want), (lat, lon, alt)


def test_arrays_still_take_the_vectorised_path():
    f = LocalFrame(lat_deg=-35.0, lon_deg=149.0, alt_m=500.0)
    lat, lon, alt = np.array([-35.0, -35.001]), np.array([149.0, 149.002]), np.array([500.0, 600.0])
    got = f.to_ned(lat, lon, alt)
    assert got.shape == (2, 3)
    for i in range(2):
        assert np.array_equal(got[i], f.to_ned(float(lat[i]), float(lon[i]), float(alt[i])))
