"""Home point and geodetic <-> local NED conversions (WGS-84), around home.

``Home.ned_to_geodetic`` runs once or twice per telemetry message (GPS_RAW_INT,
GLOBAL_POSITION_INT, SIM_STATE): it is ``wgs84_ned.NedFrame``'s float geodesy, shared with the
ground station (one call measured on this machine: 7 us against pymap3d.ned2geodetic's 150 us).
The rest is pymap3d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pymap3d

from wgs84_ned import NedFrame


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
            ("lat_deg", -89.0, 89.0),  # wgs84_ned.MAX_ORIGIN_LAT_DEG
            ("lon_deg", -180.0, 180.0),
            ("alt_amsl_m", -500.0, 9000.0),
            ("heading_deg", -360.0, 360.0),
        ):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"Home.{name}={v!r}: expected a finite number in [{lo}, {hi}]")

    @cached_property
    def _ned(self) -> NedFrame:
        return NedFrame(math.radians(self.lat_deg), math.radians(self.lon_deg), self.alt_amsl_m)

    def ned_to_geodetic(self, p_ned_m: np.ndarray) -> tuple[float, float, float]:
        """Local NED position (m, from home) -> (lat_deg, lon_deg, alt_amsl_m)."""
        lat, lon, alt = self._ned.geodetic_of(
            float(p_ned_m[0]), float(p_ned_m[1]), float(p_ned_m[2])
        )
        return math.degrees(lat), math.degrees(lon), alt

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
