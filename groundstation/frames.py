"""The mission's local NED frame and its geodetic origin: the one place for these conversions.

The paper's ``[x, y]`` is ``[north, east]``; altitude ``H`` above home is ``down = -H`` (home is at
ground level, the origin's altitude). Conversions use pymap3d (WGS-84), never hand-written formulas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True, kw_only=True)
class LocalFrame:
    """A local NED frame anchored at a geodetic origin (degrees, metres AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_ned(self, lat_deg, lon_deg, alt_m) -> np.ndarray:
        """Geodetic (deg, deg, m AMSL) -> NED metres; vectorised over equal-shaped inputs."""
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
