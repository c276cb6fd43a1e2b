"""The GPS measurement model of the drift EKF: h, H, R and the scaled geodetic measurement.

The geodesy itself (WGS-84, NED <-> geodetic, its Jacobian) is ``groundstation.frames``'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..frames import NEWTON_TOL_M, LocalFrame, radii_of_curvature_m
from .state import N_STATE


@dataclass(frozen=True, kw_only=True)
class GeodeticOrigin(LocalFrame):
    """The EKF's origin: the mission's LocalFrame (validated) with the measurement's scales.

    GPS measurements are expressed as ``z = [(lat - lat0) s_lat, wrap(lon - lon0) s_lon, alt]``
    with constant scales ``s_lat = M0 + h0`` and ``s_lon = (N0 + h0) cos(lat0)`` [m/rad], so
    that the measurement is well conditioned; the model z = h(x) stays the exact, non-linear
    NED -> geodetic conversion (``LocalFrame``'s).
    """

    alt_m: float = 0.0
    scale_lat_m_per_rad: float = field(init=False, repr=False)
    scale_lon_m_per_rad: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name, lo, hi in (("lat_deg", -89.0, 89.0), ("lon_deg", -180.0, 180.0)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"origin {name} = {v!r}: expected a finite number in [{lo}, {hi}]")
        if not (isinstance(self.alt_m, int | float) and math.isfinite(self.alt_m)):
            raise ValueError(f"origin alt_m = {self.alt_m!r}: expected a finite number")
        super().__post_init__()
        m, n = radii_of_curvature_m(self.lat_rad)
        object.__setattr__(self, "scale_lat_m_per_rad", m + self.alt_m)
        object.__setattr__(self, "scale_lon_m_per_rad", (n + self.alt_m) * math.cos(self.lat_rad))


def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def geodetic_to_z(
    lat_rad: float, lon_rad: float, alt_m: float, origin: GeodeticOrigin
) -> np.ndarray:
    """Scaled geodetic measurement vector [m, m, m] (see GeodeticOrigin); radians in."""
    return np.array(
        [
            (lat_rad - origin.lat_rad) * origin.scale_lat_m_per_rad,
            _wrap_pi(lon_rad - origin.lon_rad) * origin.scale_lon_m_per_rad,
            alt_m,
        ]
    )


def _z_floats(
    lat_rad: float, lon_rad: float, alt_m: float, origin: GeodeticOrigin
) -> tuple[float, float, float]:
    """geodetic_to_z on floats."""
    return (
        (lat_rad - origin.lat_rad) * origin.scale_lat_m_per_rad,
        _wrap_pi(lon_rad - origin.lon_rad) * origin.scale_lon_m_per_rad,
        alt_m,
    )


def measured_z(
    geo_rad: tuple[float, float, float], origin: GeodeticOrigin, v_ned_mps: np.ndarray | None
) -> np.ndarray:
    """The measurement vector of a fix: ``geodetic_to_z`` then the velocity (one array)."""
    z = _z_floats(*geo_rad, origin)
    if v_ned_mps is None:
        return np.array(z)
    return np.array([*z, *v_ned_mps.tolist()])


# H of a fix with 0, 2 or 3 velocity components: the velocity rows (state columns 2, 3, 9),
# zero position rows (filled per fix)
_H_TEMPLATE = {
    n: np.vstack([np.zeros((3, N_STATE)), np.eye(N_STATE)[[2, 3, 9][:n]]]) for n in (0, 2, 3)
}


class Linearisation(NamedTuple):
    """Where a fix's h was evaluated: the state's NED position (m), h's geodetic point
    (lat_rad, lon_rad, alt_m) and its Jacobian d(geo)/d(p_ned) (9 floats, row-major)."""

    p_ned_m: tuple[float, float, float]
    geo: tuple[float, float, float]
    jacobian: list[float]

    def geodetic_of(
        self, p_ned_m: tuple[float, float, float], origin: GeodeticOrigin
    ) -> tuple[float, float, float] | None:
        """h's geodetic point at ``p_ned_m`` from this nearby one, or None (too far: > 100 m).

        This point moved by its Jacobian (the seed), then one chord-Newton step with the same
        Jacobian from the seed's residual: one NED evaluation, no new Jacobian. The seed is
        second-order accurate (~1e-7 m for a 1 m move) and the step leaves its error times the
        Jacobian's relative change over the move (~1e-7 per metre): the NED residual is the
        rounding of the ECEF round trip, ~1e-9 m (tests/estimation/test_models.py), where the
        Newton from the measured fix 1 m off (frames.to_geodetic_near_rad) stops at 1e-7 to
        1e-5 m. Used only when the seed's residual is under frames.NEWTON_TOL_M; else None
        (the caller runs the Newton).
        """
        (n0, e0, d0), (lat, lon, alt), j = self.p_ned_m, self.geo, self.jacobian
        pn, pe, pd = p_ned_m
        dn, de, dd = pn - n0, pe - e0, pd - d0
        if dn * dn + de * de + dd * dd > _SEED_RANGE_M**2:
            return None
        lat += j[0] * dn + j[1] * de + j[2] * dd
        lon += j[3] * dn + j[4] * de + j[5] * dd
        alt += j[6] * dn + j[7] * de + j[8] * dd
        n, e, d = origin._ned_floats(lat, lon, alt)
        rn, re, rd = pn - n, pe - e, pd - d
        if rn * rn + re * re + rd * rd >= NEWTON_TOL_M * NEWTON_TOL_M:
            return None
        return (
            lat + j[0] * rn + j[1] * re + j[2] * rd,
            lon + j[3] * rn + j[4] * re + j[5] * rd,
            alt + j[6] * rn + j[7] * re + j[8] * rd,
        )


_SEED_RANGE_M = 100.0


def linearised_fix(
    x: np.ndarray,
    origin: GeodeticOrigin,
    seed_geo: tuple[float, float, float],
    n_velocity: int,
    near: Linearisation | None = None,
) -> tuple[np.ndarray, np.ndarray, Linearisation]:
    """(h(x), H(x), where) of a fix with ``n_velocity`` (0, 2, 3) velocity components, on
    floats, in two arrays: the same numbers as ``h_position``, ``H_position`` and
    ``velocity_rows`` (the Newton from ``seed_geo``, the Jacobian at h's own point; tested
    equal). ``near``: the previous fix's linearisation; h's point then comes from it
    (``Linearisation.geodetic_of``: one NED evaluation instead of the Newton's two and a
    Jacobian), or from the Newton when it is too far."""
    xs = x.tolist()
    p = (xs[0], xs[1], xs[8])
    geo = None if near is None else near.geodetic_of(p, origin)
    if geo is None:
        geo = origin.to_geodetic_near_rad(p, seed_geo)
    z = _z_floats(*geo, origin)
    j = origin._jacobian_floats(*geo)
    s_lat, s_lon = origin.scale_lat_m_per_rad, origin.scale_lon_m_per_rad
    h = _H_TEMPLATE[n_velocity].copy()
    h[0, 0], h[0, 1], h[0, 8] = j[0] * s_lat, j[1] * s_lat, j[2] * s_lat  # p_n, p_e, p_d
    h[1, 0], h[1, 1], h[1, 8] = j[3] * s_lon, j[4] * s_lon, j[5] * s_lon
    h[2, 0], h[2, 1], h[2, 8] = j[6], j[7], j[8]
    if n_velocity == 0:
        z_pred = np.array(z)
    elif n_velocity == 2:
        z_pred = np.array([*z, xs[2], xs[3]])
    else:
        z_pred = np.array([*z, xs[2], xs[3], xs[9]])
    return z_pred, h, Linearisation(p, geo, j)


def h_position(
    x: np.ndarray,
    origin: GeodeticOrigin,
    seed_geo: tuple[float, float, float] | None = None,
) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Predicted scaled geodetic fix of state x, and the geodetic point (lat_rad, lon_rad, alt_m).

    Without ``seed_geo``: pymap3d.ned2geodetic (exact, ~85 us). With ``seed_geo`` (a nearby
    geodetic point, e.g. the measured fix): the frame's Newton inversion (~3 us, to
    frames.NEWTON_TOL_M). Both give the same point to well under 1 mm.
    """
    p_n, p_e, p_d = float(x[0]), float(x[1]), float(x[8])
    if seed_geo is None:
        geo = origin.to_geodetic_rad(np.array([p_n, p_e, p_d]))
    else:
        geo = origin.to_geodetic_near_rad((p_n, p_e, p_d), seed_geo)  # floats throughout
    return geodetic_to_z(*geo, origin), geo


_POSITION_COLUMNS = np.array([0, 1, 8])  # p_n, p_e, p_d in the state


def H_position(
    geo: tuple[float, float, float], origin: GeodeticOrigin, out: np.ndarray | None = None
) -> np.ndarray:
    """3x10 Jacobian of h_position at the geodetic point ``geo`` = h's own (lat, lon, alt).

    d(lat) = north . dX / (M + h), d(lon) = east . dX / ((N + h) cos lat), d(alt) = up . dX,
    with dX = [north0, east0, down0] d(p_ned) the ECEF displacement; rows scaled as z.
    ``out``: a (3, 10) array whose other columns are already zero, written in place.
    """
    j = origin._jacobian_floats(*geo)  # geodetic_rad_per_ned, row-major floats
    s_lat, s_lon = origin.scale_lat_m_per_rad, origin.scale_lon_m_per_rad
    jac = np.array(
        [
            [j[0] * s_lat, j[1] * s_lat, j[2] * s_lat],
            [j[3] * s_lon, j[4] * s_lon, j[5] * s_lon],
            [j[6], j[7], j[8]],
        ]
    )
    h = np.zeros((3, N_STATE)) if out is None else out
    h[:, _POSITION_COLUMNS] = jac
    return h


def h(x: np.ndarray, origin: GeodeticOrigin, n_velocity: int = 0) -> np.ndarray:
    """Measurement model: scaled geodetic fix, then 0, 2 (n, e) or 3 (n, e, d) velocity terms."""
    z_pos, _ = h_position(x, origin)
    return np.concatenate([z_pos, velocity_rows(n_velocity) @ x])


def H(x: np.ndarray, origin: GeodeticOrigin, n_velocity: int = 0) -> np.ndarray:
    """Jacobian of h with respect to the state."""
    _, geo = h_position(x, origin)
    return np.vstack([H_position(geo, origin), velocity_rows(n_velocity)])


def velocity_rows(n_velocity: int) -> np.ndarray:
    """Rows of H for a GPS velocity of 0, 2 (north, east) or 3 (north, east, down) components."""
    if n_velocity not in (0, 2, 3):
        raise ValueError(f"n_velocity = {n_velocity!r}: expected 0, 2 or 3")
    rows = np.zeros((n_velocity, N_STATE))
    for i, col in enumerate((2, 3, 9)[:n_velocity]):
        rows[i, col] = 1.0
    return rows


def R(
    sigma_horizontal_m: float, sigma_vertical_m: float, sigma_velocity_mps: float, n_velocity: int
) -> np.ndarray:
    """Measurement noise of a fix: position (scaled geodetic ~ NED metres), then velocity."""
    diag = [sigma_horizontal_m**2, sigma_horizontal_m**2, sigma_vertical_m**2]
    diag += [sigma_velocity_mps**2] * n_velocity
    return np.diag(diag)
