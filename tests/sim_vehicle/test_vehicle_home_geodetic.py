"""Home's NED -> geodetic conversion (what GPS_RAW_INT, GLOBAL_POSITION_INT and SIM_STATE send)
against pymap3d itself, to the last bit, on random positions at every scale."""

from __future__ import annotations

import numpy as np
import pymap3d

from sim_vehicle.geo import Home, paper_start_home


def test_home_ned_to_geodetic_is_pymap3d_to_the_last_bit():
    rng = np.random.default_rng(4)
    homes = [
        paper_start_home(),
        Home(lat_deg=51.5, lon_deg=-0.12, alt_amsl_m=35.0),
        Home(lat_deg=0.0, lon_deg=179.9, alt_amsl_m=0.0),
        Home(lat_deg=-89.9, lon_deg=10.0, alt_amsl_m=2800.0),  # near the pole: fallback
    ]
    for h in homes:
        for scale in (1.0, 1e2, 1e4, 1e6):
            for p in rng.normal(size=(800, 3)) * scale:
                want = pymap3d.ned2geodetic(
                    *(float(x) for x in p), h.lat_deg, h.lon_deg, h.alt_amsl_m
                )
                assert h.ned_to_geodetic(p) == tuple(float(x) for x in want), (h, p)
                assert h.ned_to_geodetic(tuple(p.tolist())) == tuple(float(x) for x in want)
