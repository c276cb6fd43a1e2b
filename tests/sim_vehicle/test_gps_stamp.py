"""SIM_GPS1_STAMP: GPS_RAW_INT stamped on delivery, as ArduPilot does (its time_usec
is AP_GPS's last_fix_time_ms), instead of the fix's sample time."""

from __future__ import annotations

from sim_vehicle_harness import running_vehicle


def _stamps_us(*params: str) -> list[int]:
    args = [a for p in ("SIM_GPS1_HZ=10", "SIM_GPS1_LAG_MS=100", *params) for a in ("--param", p)]
    with running_vehicle(*args) as (_, gcs):
        msgs = gcs.step(1.0) + gcs.step(1.0)
        return [m.time_usec for m in msgs if m.get_type() == "GPS_RAW_INT"]


def test_delivery_stamp_is_the_sample_stamp_plus_the_lag():
    sample = _stamps_us()
    delivery = _stamps_us("SIM_GPS1_STAMP=1")
    assert len(sample) == len(delivery) >= 15
    assert [d - s for s, d in zip(sample, delivery, strict=True)] == [100_000] * len(sample)
