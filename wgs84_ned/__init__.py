"""WGS-84 geodetic <-> a local NED frame for one point on floats, shared by both processes.

pymap3d is the geodesy everywhere else (arrays, the origin, one-off conversions); on one point
its array-generic functions cost 12 us (geodetic2ned) and 140 us (ned2geodetic) a call here,
against 1.1-2 us and 6 us below, and both processes convert one point per sample: the
vehicle every GPS fix and position message (NED -> geodetic), the ground station every
received position (geodetic -> NED) and the EKF every fix (NED -> geodetic and its Jacobian). This module is that conversion on floats, from pymap3d's WGS-84 ellipsoid:

* ``NedFrame.ned_of``: geodetic -> ECEF (the closed form), minus the origin's ECEF point,
  rotated into the origin's north-east-down axes;
* ``NedFrame.geodetic_per_ned``: the Jacobian d(lat, lon, alt) / d(n, e, d) at a point;
* ``NedFrame.geodetic_of``: NED -> geodetic, Newton's method on ``ned_of`` with that Jacobian.

Checked against pymap3d in tests/test_frames.py and tests/sim_vehicle/test_vehicle_codec_geo.py.
Imports neither groundstation nor sim_vehicle (tests/test_imports.py and
tests/sim_vehicle/test_vehicle_imports.py).
"""

from __future__ import annotations

import math

from pymap3d.ellipsoid import Ellipsoid

_WGS84 = Ellipsoid.from_name("wgs84")
SEMIMAJOR_AXIS_M = float(_WGS84.semimajor_axis)
SEMIMINOR_AXIS_M = float(_WGS84.semiminor_axis)
ECCENTRICITY_SQ = 1.0 - (SEMIMINOR_AXIS_M / SEMIMAJOR_AXIS_M) ** 2

MAX_ORIGIN_LAT_DEG = 89.0  # the NED axes and the longitude degenerate at the poles
NEWTON_TOL_M = 1e-3  # geodetic_of stops after the step from a NED residual below this
_NEWTON_MAX_ITER = 12


def geodetic_to_ecef_m(lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
    """WGS-84 geodetic (radians, metres above the ellipsoid) -> ECEF [m]."""
    a, b = SEMIMAJOR_AXIS_M, SEMIMINOR_AXIS_M
    cl, sl = math.cos(lat_rad), math.sin(lat_rad)
    n = a * a / math.hypot(a * cl, b * sl)  # prime-vertical radius of curvature
    r = (n + alt_m) * cl
    return r * math.cos(lon_rad), r * math.sin(lon_rad), (n * (b / a) ** 2 + alt_m) * sl


class NedFrame:
    """A local north-east-down frame at a geodetic origin (radians, metres above the ellipsoid).

    Every method takes and returns floats: geodetic points as (lat_rad, lon_rad, alt_m), NED
    points as (n_m, e_m, d_m) from the origin.
    """

    __slots__ = ("origin", "_ecef0", "_rot", "_j0")

    def __init__(self, lat_rad: float, lon_rad: float, alt_m: float) -> None:
        if not abs(lat_rad) <= math.radians(MAX_ORIGIN_LAT_DEG):
            raise ValueError(
                f"NED origin latitude {math.degrees(lat_rad)!r} deg: expected a finite number "
                f"in [-{MAX_ORIGIN_LAT_DEG}, {MAX_ORIGIN_LAT_DEG}]"
            )
        self.origin = (float(lat_rad), float(lon_rad), float(alt_m))
        self._ecef0 = geodetic_to_ecef_m(*self.origin)
        sp, cp = math.sin(lat_rad), math.cos(lat_rad)
        sl, cl = math.sin(lon_rad), math.cos(lon_rad)
        # rows: ECEF x, y, z; columns: the origin's north, east and down axes
        self._rot = (-sp * cl, -sl, -cp * cl, -sp * sl, cl, -cp * sl, cp, 0.0, -sp)
        self._j0 = self.geodetic_per_ned(*self.origin)

    def ned_of(self, lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
        """Geodetic -> NED [m] in this frame."""
        x, y, z = geodetic_to_ecef_m(lat_rad, lon_rad, alt_m)
        x0, y0, z0 = self._ecef0
        dx, dy, dz = x - x0, y - y0, z - z0
        r = self._rot
        return (
            r[0] * dx + r[3] * dy + r[6] * dz,
            r[1] * dx + r[4] * dy + r[7] * dz,
            r[2] * dx + r[5] * dy + r[8] * dz,
        )

    def geodetic_per_ned(self, lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, ...]:
        """d(lat_rad, lon_rad, alt_m) / d(n, e, d in this frame) at a geodetic point: 9 floats,
        row-major: the rows below times the origin's NED axes."""
        sp, cp = math.sin(lat_rad), math.cos(lat_rad)
        sl, cl = math.sin(lon_rad), math.cos(lon_rad)
        w = math.sqrt(1.0 - ECCENTRICITY_SQ * sp * sp)
        n = SEMIMAJOR_AXIS_M / w  # prime-vertical radius
        m = n * (1.0 - ECCENTRICITY_SQ) / (w * w)  # meridian radius
        kn, ke = 1.0 / (m + alt_m), 1.0 / ((n + alt_m) * cp)
        # the point's north / (M + h), east / ((N + h) cos lat) and up, in ECEF
        n0, n1, n2 = -sp * cl * kn, -sp * sl * kn, cp * kn
        e0, e1 = -sl * ke, cl * ke
        u0, u1, u2 = cp * cl, cp * sl, sp
        r = self._rot
        return (
            n0 * r[0] + n1 * r[3] + n2 * r[6],
            n0 * r[1] + n1 * r[4] + n2 * r[7],
            n0 * r[2] + n1 * r[5] + n2 * r[8],
            e0 * r[0] + e1 * r[3],
            e0 * r[1] + e1 * r[4],
            e0 * r[2] + e1 * r[5],
            u0 * r[0] + u1 * r[3] + u2 * r[6],
            u0 * r[1] + u1 * r[4] + u2 * r[7],
            u0 * r[2] + u1 * r[5] + u2 * r[8],
        )

    def geodetic_of(
        self,
        n_m: float,
        e_m: float,
        d_m: float,
        seed: tuple[float, float, float] | None = None,
    ) -> tuple[float, float, float]:
        """NED [m] -> geodetic: Newton's method on ``ned_of`` from ``seed`` (a nearby geodetic
        point; default the origin moved by its Jacobian). Each step solves with the Jacobian at
        the current point; the loop ends after the step from a residual under NEWTON_TOL_M,
        which converges quadratically to the rounding of the ECEF round trip (~1e-9 m)."""
        if seed is None:
            lat, lon, alt = self.origin
            j = self._j0
            lat += j[0] * n_m + j[1] * e_m + j[2] * d_m
            lon += j[3] * n_m + j[4] * e_m + j[5] * d_m
            alt += j[6] * n_m + j[7] * e_m + j[8] * d_m
        else:
            lat, lon, alt = seed
        for _ in range(_NEWTON_MAX_ITER):
            n, e, d = self.ned_of(lat, lon, alt)
            rn, re, rd = n_m - n, e_m - e, d_m - d
            j = self.geodetic_per_ned(lat, lon, alt)
            lat += j[0] * rn + j[1] * re + j[2] * rd
            lon += j[3] * rn + j[4] * re + j[5] * rd
            alt += j[6] * rn + j[7] * re + j[8] * rd
            if rn * rn + re * re + rd * rd < NEWTON_TOL_M * NEWTON_TOL_M:
                return lat, math.remainder(lon, 2.0 * math.pi), alt
        raise ArithmeticError(f"NED -> geodetic did not converge for {(n_m, e_m, d_m)!r}")
