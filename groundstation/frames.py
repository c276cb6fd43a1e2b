"""The mission's local NED frame and its geodetic origin: the one place for geodesy (WGS-84).

The paper's ``[x, y]`` is ``[north, east]``; altitude ``H`` above home is ``down = -H`` (home is at
ground level, the origin's altitude).

Arrays are converted by pymap3d (``LocalFrame.to_ned``, ``to_geodetic``). The EKF converts one
point per GPS fix, where pymap3d's array handling costs more than the arithmetic (one call on
floats, measured on this 2-core machine: ``ned2geodetic`` 83 us, ``geodetic2ned`` 6.4 us,
``geodetic2ecef`` 2.8 us). For it the frame has a float path built on pymap3d's own formulas:
``geodetic_to_ecef_m`` (pymap3d.geodetic2ecef's formula, 0.37 us), the origin's fixed NED
rotation (``ned_of_geodetic_rad``, geodetic -> NED in 1.6 us) and its Newton inversion seeded at
a nearby point (``to_geodetic_near_rad``, 3.1 us). tests/test_frames.py checks every one of them
against pymap3d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d
from pymap3d.ellipsoid import Ellipsoid

WGS84 = Ellipsoid.from_name("wgs84")
_A_M = float(WGS84.semimajor_axis)
_B_M = float(WGS84.semiminor_axis)
_E2 = 1.0 - (_B_M / _A_M) ** 2  # first eccentricity squared

_np_radians, _np_cos, _np_sin, _np_hypot = np.radians, np.cos, np.sin, np.hypot

NEWTON_TOL_M = 1e-4  # to_geodetic_near_rad stops when the NED residual is below this
_NEWTON_MAX_ITER = 8


def geodetic_to_ecef_m(lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
    """WGS-84 geodetic -> ECEF [m]: pymap3d.geodetic2ecef's formula on floats."""
    cl, sl = math.cos(lat_rad), math.sin(lat_rad)
    n = _A_M * _A_M / math.hypot(_A_M * cl, _B_M * sl)
    r = (n + alt_m) * cl
    return r * math.cos(lon_rad), r * math.sin(lon_rad), (n * (_B_M / _A_M) ** 2 + alt_m) * sl


def radii_of_curvature_m(lat_rad: float) -> tuple[float, float]:
    """Meridian (M) and prime-vertical (N) radii of curvature of WGS-84 at a latitude [m]."""
    s2 = math.sin(lat_rad) ** 2
    w = math.sqrt(1.0 - _E2 * s2)
    return _A_M * (1.0 - _E2) / w**3, _A_M / w


def ned_axes_in_ecef(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Columns: the north, east and down unit vectors at a geodetic point, in ECEF."""
    sp, cp = math.sin(lat_rad), math.cos(lat_rad)
    sl, cl = math.sin(lon_rad), math.cos(lon_rad)
    return np.array(
        [
            [-sp * cl, -sl, -cp * cl],
            [-sp * sl, cl, -cp * sl],
            [cp, 0.0, -sp],
        ]
    )


@dataclass(frozen=True, kw_only=True)
class LocalFrame:
    """A local NED frame anchored at a geodetic origin (degrees, metres AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    lat_rad: float = field(init=False, repr=False, compare=False)
    lon_rad: float = field(init=False, repr=False, compare=False)
    ecef_m: np.ndarray = field(init=False, repr=False, compare=False)  # the origin, ECEF
    ecef_from_ned: np.ndarray = field(init=False, repr=False, compare=False)  # its NED axes
    _rot: tuple = field(init=False, repr=False, compare=False)  # ecef_from_ned, 9 floats
    _ecef0: tuple = field(init=False, repr=False, compare=False)  # ecef_m, 3 floats

    def __post_init__(self) -> None:
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        set_ = object.__setattr__
        set_(self, "lat_rad", lat)
        set_(self, "lon_rad", lon)
        set_(self, "ecef_from_ned", ned_axes_in_ecef(lat, lon))
        xyz = pymap3d.geodetic2ecef(lat, lon, self.alt_m, WGS84, deg=False)
        set_(self, "ecef_m", np.array(xyz, dtype=float))
        set_(self, "_rot", tuple(self.ecef_from_ned.ravel().tolist()))
        set_(self, "_ecef0", tuple(self.ecef_m.tolist()))

    # ------------------------------------------------------------- arrays (pymap3d, degrees)

    def to_ned(self, lat_deg, lon_deg, alt_m) -> np.ndarray:
        """Geodetic (deg, deg, m AMSL) -> NED metres; vectorised over equal-shaped inputs.

        One point given as floats (every telemetry record) takes ``_point_to_ned``: pymap3d's
        geodetic2ned with the origin's terms computed once, the same digits."""
        if type(lat_deg) is float and type(lon_deg) is float and type(alt_m) is float:
            return np.array(self._point_to_ned(lat_deg, lon_deg, alt_m))
        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m
        )
        return np.stack([np.asarray(n, float), np.asarray(e, float), np.asarray(d, float)], axis=-1)

    def to_geodetic(self, n_m, e_m, d_m) -> np.ndarray:
        """NED metres -> geodetic [lat_deg, lon_deg, alt_m AMSL]; vectorised."""
        lat, lon, alt = pymap3d.ned2geodetic(n_m, e_m, d_m, self.lat_deg, self.lon_deg, self.alt_m)
        return np.stack(
            [np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)], axis=-1
        )

    def _point_to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple:
        """pymap3d.geodetic2ned for one point: geodetic2ecef of the point and of the origin, then
        uvw2enu with the origin's rotation; the origin's terms cached, every operation as
        pymap3d's (numpy's ufuncs: their SIMD sin/cos may differ from libm's in the last bit)."""
        c = self.__dict__.get("_ned_terms")
        if c is None:
            lat0, lon0 = np.radians(self.lat_deg), np.radians(self.lon_deg)
            x0, y0, z0 = pymap3d.geodetic2ecef(self.lat_deg, self.lon_deg, self.alt_m, WGS84)
            c = (float(x0), float(y0), float(z0), float(np.cos(lat0)), float(np.sin(lat0)),
                 float(np.cos(lon0)), float(np.sin(lon0)))  # fmt: skip
            object.__setattr__(self, "_ned_terms", c)
        x0, y0, z0, clat0, slat0, clon0, slon0 = c
        a, b = WGS84.semimajor_axis, WGS84.semiminor_axis
        lat, lon = _np_radians(lat_deg), _np_radians(lon_deg)
        clat, slat = float(_np_cos(lat)), float(_np_sin(lat))
        n_m = a**2 / float(_np_hypot(a * clat, b * slat))
        x = (n_m + alt_m) * clat * float(_np_cos(lon))
        y = (n_m + alt_m) * clat * float(_np_sin(lon))
        z = (n_m * (b / a) ** 2 + alt_m) * slat
        u, v, w = x - x0, y - y0, z - z0
        t = clon0 * u + slon0 * v
        east = -slon0 * u + clon0 * v
        up = clat0 * t + slat0 * w
        north = -slat0 * t + clat0 * w
        return north, east, -up

    # ------------------------------------------------- one point (floats, radians, the EKF's)

    def to_geodetic_rad(self, p_ned_m) -> tuple[float, float, float]:
        """NED metres -> (lat_rad, lon_rad, alt_m): pymap3d.ned2geodetic, exact (~85 us)."""
        lat, lon, alt = pymap3d.ned2geodetic(
            float(p_ned_m[0]),
            float(p_ned_m[1]),
            float(p_ned_m[2]),
            self.lat_rad,
            self.lon_rad,
            self.alt_m,
            WGS84,
            deg=False,
        )
        return float(lat), float(lon), float(alt)

    def ned_of_geodetic_rad(self, lat_rad: float, lon_rad: float, alt_m: float) -> np.ndarray:
        """(lat_rad, lon_rad, alt_m) -> NED metres: what pymap3d.geodetic2ned computes, with the
        origin's ECEF point and axes computed once."""
        return np.array(self._ned_floats(lat_rad, lon_rad, alt_m))

    def _ned_floats(self, lat_rad: float, lon_rad: float, alt_m: float):
        """ned_of_geodetic_rad on floats (the EKF's hot path: no array per call)."""
        x, y, z = geodetic_to_ecef_m(lat_rad, lon_rad, alt_m)
        x0, y0, z0 = self._ecef0
        dx, dy, dz = x - x0, y - y0, z - z0
        r = self._rot  # rows: ECEF x, y, z; columns: north, east, down
        return (
            r[0] * dx + r[3] * dy + r[6] * dz,
            r[1] * dx + r[4] * dy + r[7] * dz,
            r[2] * dx + r[5] * dy + r[8] * dz,
        )

    def to_geodetic_near_rad(
        self, p_ned_m: np.ndarray, seed_geo: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        """Solve ned_of_geodetic_rad(lat, lon, alt) = p_ned_m by Newton from a nearby point.

        ``seed_geo`` (lat_rad, lon_rad, alt_m), e.g. the measured fix. Iterated until the NED
        residual is below NEWTON_TOL_M; quadratic convergence makes this one or two steps from a
        seed within kilometres. Floats throughout (about 3x faster than 3-vectors).
        """
        lat, lon, alt = seed_geo
        pn, pe, pd = float(p_ned_m[0]), float(p_ned_m[1]), float(p_ned_m[2])
        for _ in range(_NEWTON_MAX_ITER):
            n, e, d = self._ned_floats(lat, lon, alt)
            rn, re, rd = pn - n, pe - e, pd - d
            if rn * rn + re * re + rd * rd < NEWTON_TOL_M * NEWTON_TOL_M:
                return lat, lon, alt
            j = self._jacobian_floats(lat, lon, alt)
            lat += j[0] * rn + j[1] * re + j[2] * rd
            lon += j[3] * rn + j[4] * re + j[5] * rd
            alt += j[6] * rn + j[7] * re + j[8] * rd
        raise ArithmeticError(f"ned2geodetic Newton did not converge for p_ned_m = {p_ned_m!r}")

    def geodetic_rad_per_ned(self, lat_rad: float, lon_rad: float, alt_m: float) -> np.ndarray:
        """d(lat_rad, lon_rad, alt_m) / d(p_ned_m in this frame) at a geodetic point (3x3).

        Rows: north / (M + h), east / ((N + h) cos lat) and up at the point (ECEF), times the
        origin's NED axes.
        """
        return np.array(self._jacobian_floats(lat_rad, lon_rad, alt_m)).reshape(3, 3)

    def _jacobian_floats(self, lat_rad: float, lon_rad: float, alt_m: float):
        """geodetic_rad_per_ned row-major as 9 floats."""
        sp, cp = math.sin(lat_rad), math.cos(lat_rad)
        sl, cl = math.sin(lon_rad), math.cos(lon_rad)
        w = math.sqrt(1.0 - _E2 * sp * sp)
        n = _A_M / w
        m = n * (1.0 - _E2) / (w * w)
        kn = 1.0 / (m + alt_m)
        ke = 1.0 / ((n + alt_m) * cp)
        rows = (
            (-sp * cl * kn, -sp * sl * kn, cp * kn),
            (-sl * ke, cl * ke, 0.0),
            (cp * cl, cp * sl, sp),
        )
        r = self._rot
        out = []
        for a0, a1, a2 in rows:  # (rows @ ecef_from_ned)
            out += (
                a0 * r[0] + a1 * r[3] + a2 * r[6],
                a0 * r[1] + a1 * r[4] + a2 * r[7],
                a0 * r[2] + a1 * r[5] + a2 * r[8],
            )
        return out
