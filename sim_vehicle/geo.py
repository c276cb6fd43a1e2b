"""Home point and geodetic <-> local NED conversions (pymap3d, WGS-84), around home.

``Home.ned_to_geodetic`` runs once or twice per telemetry message (GPS_RAW_INT,
GLOBAL_POSITION_INT, SIM_STATE), so it has a float path (``_NedToGeodetic``): pymap3d's
``ned2geodetic`` (``enu2ecef`` then You (2000)'s ``ecef2geodetic``) with home's terms computed once
and every operation the same as pymap3d's, in the same order, with numpy's ufuncs for the
transcendental functions (numpy's SIMD sin/cos/atan may differ in the last bit from libm's, so
``math`` would not give the same digits). The result is bit-identical to pymap3d's (tested on
random points around home); near the poles or the Earth's centre it falls back to pymap3d.
Measured on this 2-core machine: 9 us against 120 us (docs/performance.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pymap3d
from pymap3d.ellipsoid import Ellipsoid

_WGS84 = Ellipsoid.from_name("wgs84")
_np_sin, _np_cos, _np_tan = np.sin, np.cos, np.tan
_np_atan, _np_atan2, _np_hypot, _np_sqrt = np.arctan, np.arctan2, np.hypot, np.sqrt
_np_degrees = np.degrees
_LIM_PI2 = math.pi / 2 - float(np.finfo(np.float64).eps)


class _NedToGeodetic:
    """pymap3d.ned2geodetic(n, e, d, lat0, lon0, h0) (WGS-84, degrees) for one home, on floats."""

    def __init__(self, lat0_deg: float, lon0_deg: float, h0_m: float) -> None:
        self.origin = (lat0_deg, lon0_deg, h0_m)
        ell = _WGS84
        a, b = ell.semimajor_axis, ell.semiminor_axis
        # enu2ecef: the origin in ECEF and enu2uvw's rotation terms, as pymap3d computes them
        x0, y0, z0 = pymap3d.geodetic2ecef(lat0_deg, lon0_deg, h0_m, ell, deg=True)
        lat0, lon0 = np.radians(lat0_deg), np.radians(lon0_deg)
        self._x0, self._y0, self._z0 = float(x0), float(y0), float(z0)
        self._clat, self._slat = float(np.cos(lat0)), float(np.sin(lat0))
        self._clon, self._slon = float(np.cos(lon0)), float(np.sin(lon0))
        # ecef2geodetic's constants
        self._a, self._b = a, b
        e = np.sqrt(a**2 - b**2)
        self._e = float(e)
        self._e2 = float(e**2)
        self._2e = float(2 * e)
        self._a_over_b = a / b
        self._a2, self._b2 = a**2, b**2
        self._memo: dict[tuple[float, float, float], tuple[float, float, float]] = {}

    def __call__(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        key = (n, e, d)
        hit = self._memo.get(key)
        if hit is None:  # a fix goes out in GPS_RAW_INT and twice in GLOBAL_POSITION_INT
            if len(self._memo) >= 8:
                self._memo.clear()
            hit = self._memo[key] = self._convert(n, e, d)
        return hit

    def _convert(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        up = -d
        t = self._clat * up - self._slat * n
        w = self._slat * up + self._clat * n
        x = self._x0 + (self._clon * t - self._slon * e)
        y = self._y0 + (self._slon * t + self._clon * e)
        z = self._z0 + w
        a, b, e_, e2 = self._a, self._b, self._e, self._e2
        # pymap3d squares 0-d arrays (x**2 is x * x there) but r is a numpy scalar, whose ** 2
        # is C pow(), not always r * r in the last bit: Python's float ** 2 is that same pow()
        r = float(_np_sqrt(x * x + y * y + z * z))
        r2_e2 = r**2 - e2
        u = float(_np_sqrt(0.5 * r2_e2 + 0.5 * float(_np_hypot(r2_e2, self._2e * z))))
        hxy = float(_np_hypot(x, y))
        huE = float(_np_hypot(u, e_))
        if abs(u) <= 1e-8 or abs(hxy) <= 1e-8:  # pymap3d's isclose(., 0) branch
            return self._slow(n, e, d)
        beta = float(_np_atan(huE / u * z / hxy))
        cb = float(_np_cos(beta))
        beta += ((b * u - a * huE + e2) * float(_np_sin(beta))) / (a * huE * 1 / cb - e2 * cb)
        if not -_LIM_PI2 < beta < _LIM_PI2:
            return self._slow(n, e, d)
        lat = _np_atan(self._a_over_b * float(_np_tan(beta)))
        lon = _np_atan2(y, x)
        alt = float(_np_hypot(z - b * float(_np_sin(beta)), hxy - a * float(_np_cos(beta))))
        if x * x / self._a2 + y * y / self._a2 + z * z / self._b2 < 1:
            alt = -alt
        return float(_np_degrees(lat)), float(_np_degrees(lon)), alt

    def _slow(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        lat, lon, alt = pymap3d.ned2geodetic(n, e, d, *self.origin)
        return float(lat), float(lon), float(alt)


@dataclass(frozen=True, kw_only=True)
class Home:
    """Home (and ground) point: geodetic latitude/longitude in deg, altitude m AMSL, heading deg.

    The vehicle's local frame is NED with its origin at home; the ground is the plane down = 0.
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    heading_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("lat_deg", -90.0, 90.0),
            ("lon_deg", -180.0, 180.0),
            ("alt_amsl_m", -500.0, 9000.0),
            ("heading_deg", -360.0, 360.0),
        ):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"Home.{name}={v!r}: expected a finite number in [{lo}, {hi}]")

    @cached_property
    def _to_geodetic(self) -> _NedToGeodetic:
        return _NedToGeodetic(self.lat_deg, self.lon_deg, self.alt_amsl_m)

    def ned_to_geodetic(self, p_ned_m: np.ndarray) -> tuple[float, float, float]:
        """Local NED position (m, from home) -> (lat_deg, lon_deg, alt_amsl_m): pymap3d's
        ned2geodetic, to the last bit (``_NedToGeodetic``)."""
        return self._to_geodetic(float(p_ned_m[0]), float(p_ned_m[1]), float(p_ned_m[2]))

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        """(lat_deg, lon_deg, alt_amsl_m) -> local NED position (m, from home)."""
        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt_amsl_m, self.lat_deg, self.lon_deg, self.alt_amsl_m
        )
        return np.array([n, e, d], dtype=float)


# The paper's scenario: local frame origin (ArduPilot's CMAC SITL location) and start point.
PAPER_ORIGIN_LAT_DEG = -35.363261
PAPER_ORIGIN_LON_DEG = 149.165230
PAPER_ORIGIN_ALT_AMSL_M = 584.0
PAPER_START_NE_M = (500.0, 0.0)


def paper_start_home() -> Home:
    """Default home: the paper's start point [500 N, 0 E] m from the mission origin, heading 0."""
    lat, lon, _ = pymap3d.ned2geodetic(
        PAPER_START_NE_M[0],
        PAPER_START_NE_M[1],
        0.0,
        PAPER_ORIGIN_LAT_DEG,
        PAPER_ORIGIN_LON_DEG,
        PAPER_ORIGIN_ALT_AMSL_M,
    )
    # Keep the ground at the origin's altitude (flat-earth mission): alt = origin altitude.
    return Home(
        lat_deg=float(lat),
        lon_deg=float(lon),
        alt_amsl_m=PAPER_ORIGIN_ALT_AMSL_M,
        heading_deg=0.0,
    )
