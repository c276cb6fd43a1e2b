"""Every MAVLink unit scaling used by sim_vehicle, in one place.

MAVLink integer encodings: degE7 (1e-7 deg), mm, cm/s, cdeg (1/100 deg), ms and us since boot.
Inside sim_vehicle everything is SI (m, m/s, rad, s); these helpers convert at the wire.
"""

from __future__ import annotations

import math

from sim_vehicle.dynamics import G_MPS2


def deg_to_e7(deg: float) -> int:
    """Degrees -> int degE7 (rounded)."""
    return int(round(deg * 1e7))


def e7_to_deg(e7: int) -> float:
    """int degE7 -> degrees."""
    return e7 * 1e-7


def m_to_mm(m: float) -> int:
    """Metres -> int millimetres (rounded)."""
    return int(round(m * 1000.0))


def mps_to_cmps(v_mps: float) -> int:
    """m/s -> int cm/s (rounded)."""
    return int(round(v_mps * 100.0))


def m_to_cm(m: float) -> int:
    """Metres -> int centimetres (rounded)."""
    return int(round(m * 100.0))


def cmps_to_mps(v_cmps: float) -> float:
    """cm/s -> m/s."""
    return v_cmps / 100.0


def rad_to_cdeg_heading(rad: float) -> int:
    """Heading in rad (any range) -> int centidegrees in [0, 35999]."""
    cdeg = int(round(math.degrees(rad) * 100.0)) % 36000
    return cdeg


def cdeg_to_rad(cdeg: float) -> float:
    """Centidegrees -> rad."""
    return math.radians(cdeg / 100.0)


def s_to_ms(t_s: float) -> int:
    """Seconds -> int milliseconds (floored, like a boot clock), wrapped to uint32."""
    return int(math.floor(t_s * 1000.0 + 1e-9)) & 0xFFFFFFFF


def s_to_us(t_s: float) -> int:
    """Seconds -> int microseconds (rounded)."""
    return int(round(t_s * 1e6))


def interval_us_to_rate_hz(interval_us: int) -> float:
    """MAVLink message interval in us -> rate in Hz (0 for 'stopped')."""
    return 0.0 if interval_us <= 0 else 1e6 / interval_us


def rate_hz_to_interval_us(rate_hz: float) -> int:
    """Rate in Hz -> interval in us; rate <= 0 means stopped (-1)."""
    return -1 if rate_hz <= 0 else int(round(1e6 / rate_hz))


def mps2_to_mg(a_mps2: float) -> int:
    """m/s^2 -> int milli-g (HIL_STATE_QUATERNION's accelerations)."""
    return int(round(a_mps2 / G_MPS2 * 1000.0))
