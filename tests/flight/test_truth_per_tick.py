"""A control tick is scored against the truth that arrived since the previous tick, or not at all
(groundstation/flight/telemetry_view.py, ``VehicleView.take_truth``): the simulator's truth has
no time of its own, so a lost one must not leave the previous one standing in for it."""

from __future__ import annotations

import numpy as np

from groundstation.flight.telemetry_view import RecordingOutlet, TelemetryView
from groundstation.frames import LocalFrame
from groundstation.link import codec

FRAME = LocalFrame(lat_deg=-35.363261, lon_deg=149.16523, alt_m=584.0)


class _Nothing:
    def on_record(self, *args) -> None:
        pass

    on_event = on_tick = on_record


def _truth(north_m: float) -> codec.TrueState:
    lat, lon, alt = FRAME.to_geodetic(north_m, 0.0, -100.0)
    return codec.TrueState(
        t_s=None, lat_deg=lat, lon_deg=lon, alt_msl_m=alt, v_ned_mps=np.array([30.0, 0.0, 0.0])
    )


def test_each_truth_serves_one_tick_and_a_tick_without_one_has_none():
    view = TelemetryView(FRAME, _Nothing(), RecordingOutlet(_Nothing()))
    assert view.view.take_truth() == (None, None)  # before any truth
    view.on_record(_truth(10.0), t_rec_s=1.0, t_now_s=1.0)
    p, v = view.view.take_truth()
    np.testing.assert_allclose(p, [10.0, 0.0, -100.0], atol=1e-6)
    np.testing.assert_array_equal(v, [30.0, 0.0, 0.0])
    assert view.view.take_truth() == (None, None)  # the next tick: none arrived, none scored
    # two before the next tick (a tick skipped): the newer one serves it
    view.on_record(_truth(13.0), t_rec_s=1.1, t_now_s=1.1)
    view.on_record(_truth(16.0), t_rec_s=1.2, t_now_s=1.2)
    p, _ = view.view.take_truth()
    np.testing.assert_allclose(p, [16.0, 0.0, -100.0], atol=1e-6)
    assert view.view.truth_ned_m is not None  # the latest stays in the view for everyone else
