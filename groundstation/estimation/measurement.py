"""The GPS measurement model of the drift EKF: h, H, R and the scaled geodetic measurement.

The geodesy itself (WGS-84, NED <-> geodetic and its Jacobian, on floats) is ``wgs84_ned``'s,
through the origin's ``LocalFrame``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from pymap3d.rcurve import meridian, transverse

from ..frames import LocalFrame
from .state import N_STATE


@dataclass(frozen=True, kw_only=True)
class GeodeticOrigin(LocalFrame):
    """The EKF's origin: the mission's LocalFrame (validated) with the measurement's scales.

    GPS measurements are expressed as ``z = [(lat - lat0) s_lat, wrap(lon - lon0) s_lon, alt]``
    with constant scales ``s_lat = M0 + h0`` and ``s_lon = (N0 + h0) cos(lat0)`` [m/rad], so
    that the measurement is well conditioned; the model z = h(x) stays the exact, non-linear
    NED -> geodetic conversion.
    """

    alt_m: float = 0.0
    lat_rad: float = field(init=False, repr=False, compare=False)
    lon_rad: float = field(init=False, repr=False, compare=False)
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
        set_ = object.__setattr__
        set_(self, "lat_rad", math.radians(self.lat_deg))
        set_(self, "lon_rad", math.radians(self.lon_deg))
        set_(self, "scale_lat_m_per_rad", float(meridian(self.lat_deg)) + self.alt_m)
        s_lon = (float(transverse(self.lat_deg)) + self.alt_m) * math.cos(self.lat_rad)
        set_(self, "scale_lon_m_per_rad", s_lon)


def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def geodetic_to_z(
    lat_rad: float, lon_rad: float, alt_m: float, origin: GeodeticOrigin
) -> tuple[float, float, float]:
    """The scaled geodetic measurement [m, m, m] of a point (see GeodeticOrigin); radians in."""
    return (
        (lat_rad - origin.lat_rad) * origin.scale_lat_m_per_rad,
        _wrap_pi(lon_rad - origin.lon_rad) * origin.scale_lon_m_per_rad,
        alt_m,
    )


def measured_z(
    geo_rad: tuple[float, float, float], origin: GeodeticOrigin, v_ned_mps: np.ndarray | None
) -> np.ndarray:
    """The measurement vector of a fix: ``geodetic_to_z``, then the velocity."""
    z = geodetic_to_z(*geo_rad, origin)
    return np.array(z if v_ned_mps is None else [*z, *v_ned_mps.tolist()])


class LinearisedFix(NamedTuple):
    """h and its Jacobian at a state, for a fix with 0, 2 or 3 velocity components."""

    z_pred: np.ndarray  # h(x): the scaled geodetic point, then the velocity
    H: np.ndarray  # dh/dx (rows as z_pred, N_STATE columns)
    geo: tuple[float, float, float]  # h's geodetic point (lat_rad, lon_rad, alt_m)


_VELOCITY_COLUMNS = (2, 3, 9)  # v_n, v_e, v_d in the state


def linearise(
    x: np.ndarray,
    origin: GeodeticOrigin,
    n_velocity: int = 0,
    seed_geo: tuple[float, float, float] | None = None,
) -> LinearisedFix:
    """h(x) and H(x) of a fix with ``n_velocity`` (0, 2 or 3) velocity components.

    h's geodetic point is the NED -> geodetic conversion of the state's position (Newton from
    ``seed_geo``, e.g. the measured fix, else from the origin); H's position rows are the
    conversion's Jacobian at that point (d(lat) = north . dX / (M + h), d(lon) = east . dX /
    ((N + h) cos lat), d(alt) = up . dX), scaled as z; its velocity rows pick v_n, v_e, v_d.
    """
    if n_velocity not in (0, 2, 3):
        raise ValueError(f"n_velocity = {n_velocity!r}: expected 0, 2 or 3")
    xs = x.tolist()
    ned = origin.ned
    geo = ned.geodetic_of(xs[0], xs[1], xs[8], seed_geo)
    j = ned.geodetic_per_ned(*geo)
    s_lat, s_lon = origin.scale_lat_m_per_rad, origin.scale_lon_m_per_rad
    h_mat = np.zeros((3 + n_velocity, N_STATE))
    h_mat[0, 0], h_mat[0, 1], h_mat[0, 8] = j[0] * s_lat, j[1] * s_lat, j[2] * s_lat
    h_mat[1, 0], h_mat[1, 1], h_mat[1, 8] = j[3] * s_lon, j[4] * s_lon, j[5] * s_lon
    h_mat[2, 0], h_mat[2, 1], h_mat[2, 8] = j[6], j[7], j[8]
    velocity_columns = _VELOCITY_COLUMNS[:n_velocity]
    for row, col in enumerate(velocity_columns, start=3):
        h_mat[row, col] = 1.0
    z_pred = np.array([*geodetic_to_z(*geo, origin), *(xs[c] for c in velocity_columns)])
    return LinearisedFix(z_pred, h_mat, geo)


def R(
    sigma_horizontal_m: float, sigma_vertical_m: float, sigma_velocity_mps: float, n_velocity: int
) -> np.ndarray:
    """Measurement noise of a fix: position (scaled geodetic ~ NED metres), then velocity."""
    diag = [sigma_horizontal_m**2, sigma_horizontal_m**2, sigma_vertical_m**2]
    diag += [sigma_velocity_mps**2] * n_velocity
    return np.diag(diag)
