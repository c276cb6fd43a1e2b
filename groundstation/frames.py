"""The mission's local NED frame and its geodetic origin (WGS-84).

The paper's ``[x, y]`` is ``[north, east]``; altitude ``H`` above home is ``down = -H`` (home is at
ground level, the origin's altitude).

Arrays are converted by pymap3d. One point given as floats (every received position, and the
EKF's fixes) is converted by ``wgs84_ned.NedFrame``, the float geodesy the vehicle uses too
(one call measured on this machine: pymap3d ``geodetic2ned`` 6-12 us against 1.1 us).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d

from wgs84_ned import NedFrame


@dataclass(frozen=True, kw_only=True)
class LocalFrame:
    """A local NED frame anchored at a geodetic origin (degrees, metres AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    ned: NedFrame = field(init=False, repr=False, compare=False)  # the float path, radians

    def __post_init__(self) -> None:
        ned = NedFrame(math.radians(self.lat_deg), math.radians(self.lon_deg), self.alt_m)
        object.__setattr__(self, "ned", ned)

    def to_ned(self, lat_deg, lon_deg, alt_m) -> np.ndarray:
        """Geodetic (deg, deg, m AMSL) -> NED metres; vectorised over equal-shaped inputs
        (pymap3d), one point given as floats by the float path."""
        if type(lat_deg) is float and type(lon_deg) is float and type(alt_m) is float:
            return np.array(self.ned.ned_of(math.radians(lat_deg), math.radians(lon_deg), alt_m))
        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m
        )
        return np.stack([np.asarray(n, float), np.asarray(e, float), np.asarray(d, float)], axis=-1)

    def to_geodetic(self, n_m, e_m, d_m) -> np.ndarray:
        """NED metres -> geodetic [lat_deg, lon_deg, alt_m AMSL]; vectorised (pymap3d)."""
        lat, lon, alt = pymap3d.ned2geodetic(n_m, e_m, d_m, self.lat_deg, self.lon_deg, self.alt_m)
        return np.stack(
            [np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)], axis=-1
        )
