"""MAVLink scalings and the home/geodetic helpers."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_vehicle import codec
from sim_vehicle.geo import Home, paper_start_home


@given(st.floats(-180, 180))
def test_deg_e7_round_trip(deg):
    assert abs(codec.e7_to_deg(codec.deg_to_e7(deg)) - deg) <= 0.5e-7


@given(st.floats(-1e4, 1e4))
def test_heading_cdeg_in_range(rad):
    cdeg = codec.rad_to_cdeg_heading(rad)
    assert 0 <= cdeg < 36000
    back = codec.cdeg_to_rad(cdeg)
    assert abs(math.remainder(back - rad, 2 * math.pi)) <= math.radians(0.01)


def test_unit_scalings():
    assert codec.m_to_mm(1.2346) == 1235 and codec.m_to_mm(-0.0004) == 0
    assert codec.mps_to_cmps(-2.5) == -250 and codec.cmps_to_mps(-250) == -2.5
    assert codec.s_to_ms(1.0) == 1000 and codec.s_to_ms(100_000 * 1e-6) == 100  # 0.0999...98
    assert codec.s_to_us(0.1) == 100_000
    assert codec.rate_hz_to_interval_us(4) == 250_000 and codec.rate_hz_to_interval_us(0) == -1
    assert codec.interval_us_to_rate_hz(250_000) == 4.0 and codec.interval_us_to_rate_hz(-1) == 0


def test_default_home_is_the_paper_start_point():
    h = paper_start_home()
    n, e, _ = pymap3d.geodetic2ned(h.lat_deg, h.lon_deg, 584.0, -35.363261, 149.165230, 584.0)
    assert n == pytest.approx(500.0, abs=1e-3) and abs(e) < 1e-3
    assert h.alt_amsl_m == 584.0 and h.heading_deg == 0.0


def test_ned_geodetic_round_trip_and_validation():
    h = Home(lat_deg=-35.0, lon_deg=149.0, alt_amsl_m=600.0)
    p = np.array([123.4, -56.7, -100.0])
    assert np.allclose(h.geodetic_to_ned(*h.ned_to_geodetic(p)), p, atol=1e-6)
    lat, lon, alt = h.ned_to_geodetic(np.array([0.0, 0.0, -10.0]))
    assert (lat, lon) == pytest.approx((-35.0, 149.0)) and alt == pytest.approx(610.0)
    with pytest.raises(ValueError, match="lat_deg"):
        Home(lat_deg=91.0, lon_deg=0.0, alt_amsl_m=0.0)


def test_home_ned_to_geodetic_is_pymap3d():
    """Home's float geodesy (wgs84_ned) against pymap3d.ned2geodetic, out to 10 km and 1 km up
    (beyond, pymap3d's own closed form drifts: tests/test_frames.py checks the round trip)."""
    rng = np.random.default_rng(4)
    homes = [
        paper_start_home(),
        Home(lat_deg=51.5, lon_deg=-0.12, alt_amsl_m=35.0),
        Home(lat_deg=0.0, lon_deg=179.9, alt_amsl_m=0.0),
        Home(lat_deg=-88.9, lon_deg=10.0, alt_amsl_m=2800.0),
    ]
    worst_deg, worst_m = 0.0, 0.0
    for h in homes:
        for scale in (1.0, 1e2, 1e4):
            for p in rng.normal(size=(300, 3)) * (scale, scale, min(scale, 1e3)):
                want = pymap3d.ned2geodetic(*p.tolist(), h.lat_deg, h.lon_deg, h.alt_amsl_m)
                got = h.ned_to_geodetic(p)
                assert all(type(v) is float for v in got)
                worst_deg = max(worst_deg, abs(got[0] - want[0]), abs(got[1] - want[1]))
                worst_m = max(worst_m, abs(got[2] - want[2]))
    assert worst_deg < 1e-13 and worst_m < 1e-8  # measured 2.8e-14 deg, 2.5e-9 m
    with pytest.raises(ValueError, match="lat_deg"):
        Home(lat_deg=89.5, lon_deg=0.0, alt_amsl_m=0.0)  # the NED axes degenerate at a pole
