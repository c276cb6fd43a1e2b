"""What telemetry cannot be: a decoded sample -> None (plausible) or the reason it is dropped.

Pure (no sockets, no clock, no pymavlink): ``groundstation/link/mavlink_link.py`` calls it where
decoded samples enter, counts the drops by reason (``LinkStats.dropped``) and ignores them, so a
broken or hostile value never reaches the session, the EKF or the recording (one latitude of
900 deg would otherwise abort the flight as an internal error in the EKF's own check).

The bounds are physical, far outside anything this ground station flies, and named: a plausible
but wrong value (a fix 50 m off) passes here and is the EKF's to gate (its chi-square innovation
gate, ``estimation.gate_probability``).

Each rule says what a field cannot be; ``None`` fields are "not reported" and pass. The codec's
own "unknown" markers pass too: NaN heading (GLOBAL_POSITION_INT hdg = 65535) and SIMSTATE's NaN
altitude and velocity (ArduPilot's truth has none).
"""

from __future__ import annotations

import math

import numpy as np

from . import codec

MAX_SPEED_MPS = 200.0  # any velocity component; twice the fastest multirotor flown anywhere
ALT_MIN_M = -1000.0  # below the Dead Sea shore (-430 m) with margin
ALT_MAX_M = 50_000.0  # above any multirotor's (or balloon's) ceiling
MAX_LOCAL_M = 100_000.0  # LOCAL_POSITION_NED farther than 100 km from the EKF origin
MAX_WIND_MPS = 100.0
MAX_ACCURACY_M = 100_000.0  # eph / epv
TIME_BACK_TOLERANCE_S = 1.0  # a reordered datagram may be this much older than the newest
GPS_TIME_BEHIND_S = 10.0  # a fix stamped this long before the newest vehicle time
GPS_TIME_AHEAD_S = 5.0  # or this long after it
MAX_CLOCK_RATE = 1000.0  # vehicle seconds per wall second (sim-vehicle's --speedup cap)
TIME_JUMP_SLACK_S = 5.0

NON_FINITE = "non_finite"
LATITUDE = "latitude"
LONGITUDE = "longitude"
ALTITUDE = "altitude"
SPEED = "speed"
POSITION = "local_position"
WIND = "wind"
ACCURACY = "accuracy"
TIME_BACKWARDS = "time_backwards"
TIME_JUMP = "time_jump"
GPS_TIME = "gps_time"
REASONS = (
    NON_FINITE,
    LATITUDE,
    LONGITUDE,
    ALTITUDE,
    SPEED,
    POSITION,
    WIND,
    ACCURACY,
    TIME_BACKWARDS,
    TIME_JUMP,
    GPS_TIME,
)


def _finite(*xs) -> bool:
    isfinite = math.isfinite
    for x in xs:
        if not isfinite(float(x)):
            return False
    return True


def _floats(v) -> list[float]:
    """Every element of ``v`` as a float (a decoded record's float64 vector: ``tolist``)."""
    if type(v) is np.ndarray and v.dtype == np.float64:
        return v.ravel().tolist()
    return np.asarray(v, float).ravel().tolist()


def _vec_ok(v, limit: float, reason: str, allow_nan: bool = False) -> str | None:
    """What ``np.all(np.isnan(a))``, ``np.all(np.isfinite(a))`` and ``np.any(np.abs(a) > limit)``
    say of ``a = np.asarray(v, float)``, on its elements as floats (a 3-vector: ~1 us instead of
    ~8 us of numpy reductions, every position record)."""
    xs = _floats(v)
    if allow_nan and all(x != x for x in xs):
        return None
    isfinite = math.isfinite
    for x in xs:
        if not isfinite(x):
            return NON_FINITE
    for x in xs:
        if abs(x) > limit:
            return reason
    return None


def _geo(lat: float, lon: float, alt: float | None, allow_nan_alt: bool = False) -> str | None:
    if not _finite(lat, lon):
        return NON_FINITE
    if not -90.0 <= lat <= 90.0:
        return LATITUDE
    if not -180.0 <= lon <= 180.0:
        return LONGITUDE
    if alt is None or (allow_nan_alt and math.isnan(alt)):
        return None
    if not _finite(alt):
        return NON_FINITE
    if not ALT_MIN_M <= alt <= ALT_MAX_M:
        return ALTITUDE
    return None


def _time(t_s) -> str | None:
    if t_s is not None and not (math.isfinite(t_s) and t_s >= 0.0):
        return NON_FINITE
    return None


def implausible(rec) -> str | None:
    """None if ``rec`` (a ``codec`` record) could be true, else the reason it cannot."""
    if isinstance(rec, codec.GlobalPosition):
        return (
            _time(rec.t_s)
            or _geo(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
            or (None if _finite(rec.rel_alt_m) else NON_FINITE)
            or (None if abs(rec.rel_alt_m) <= ALT_MAX_M else ALTITUDE)
            or _vec_ok(rec.v_ned_mps, MAX_SPEED_MPS, SPEED)
            or (None if math.isnan(rec.heading_deg) or _finite(rec.heading_deg) else NON_FINITE)
        )
    if isinstance(rec, codec.GpsFix):
        acc = [
            x for x in (rec.eph_m, rec.epv_m, rec.ground_speed_mps, rec.course_deg) if x is not None
        ]
        if not _finite(*acc):
            return NON_FINITE
        return (
            _time(rec.t_s)
            or _geo(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
            or (
                None
                if rec.ground_speed_mps is None or rec.ground_speed_mps <= MAX_SPEED_MPS
                else SPEED
            )
            or (
                None
                if all(0 <= x <= MAX_ACCURACY_M for x in (rec.eph_m, rec.epv_m) if x is not None)
                else ACCURACY
            )
        )
    if isinstance(rec, codec.LocalPosition):
        return (
            _time(rec.t_s)
            or _vec_ok(rec.p_ned_m, MAX_LOCAL_M, POSITION)
            or _vec_ok(rec.v_ned_mps, MAX_SPEED_MPS, SPEED)
        )
    if isinstance(rec, codec.TrueState):  # SIMSTATE: NaN altitude and velocity by design
        return (
            _time(rec.t_s)
            or _geo(rec.lat_deg, rec.lon_deg, rec.alt_msl_m, allow_nan_alt=True)
            or _vec_ok(rec.v_ned_mps, MAX_SPEED_MPS, SPEED, allow_nan=True)
        )
    if isinstance(rec, codec.TrueWind):
        return _time(rec.t_s) or _vec_ok(rec.wind_ned_mps, MAX_WIND_MPS, WIND)
    if isinstance(rec, codec.Home):
        return _geo(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
    if isinstance(rec, codec.ParamValue):
        return None if _finite(rec.value) else NON_FINITE
    return None


def gps_time_implausible(rec, latest_t_s: float | None) -> str | None:
    """A fix stamped far from the vehicle's newest time (GPS_RAW_INT carries its own time)."""
    if not isinstance(rec, codec.GpsFix) or latest_t_s is None:
        return None
    if not latest_t_s - GPS_TIME_BEHIND_S <= rec.t_s <= latest_t_s + GPS_TIME_AHEAD_S:
        return GPS_TIME
    return None


def boot_time_implausible(
    boot_s: float, latest_t_s: float | None, wall_since_latest_s: float
) -> str | None:
    """A message's (unwrapped) ``time_boot_ms`` against the newest accepted vehicle time:
    backwards by more than a reordered datagram could be, or forwards by more than the vehicle's
    clock can run in the wall time since (so one forged far-future stamp cannot make every
    genuine message look old)."""
    if latest_t_s is None:
        return None
    if boot_s < latest_t_s - TIME_BACK_TOLERANCE_S:
        return TIME_BACKWARDS
    if boot_s - latest_t_s > MAX_CLOCK_RATE * max(wall_since_latest_s, 0.0) + TIME_JUMP_SLACK_S:
        return TIME_JUMP
    return None
