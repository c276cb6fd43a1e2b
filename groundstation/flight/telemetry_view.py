"""The latest of each kind of telemetry, and its dispatch to the estimator and the recording.

``TelemetryView.on_record`` takes one decoded record: it updates the ``VehicleView``, converts
positions to the mission frame, and hands the record to the estimator and to the sink. The sink
is reached through a ``RecordingOutlet``, which in lockstep holds what a step's wait received
until the next SIM_STEP is out, so that the recording works while the vehicle steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from ..frames import LocalFrame
from ..link import codec
from .autopilots.modes import mode_name
from .types import Estimator, Sink, TickRecord


@dataclass
class VehicleView:
    """The latest of each kind of telemetry, in SI (mission frame where converted)."""

    heartbeat: codec.Heartbeat | None = None
    home: codec.Home | None = None
    gps: codec.GpsFix | None = None
    global_pos: codec.GlobalPosition | None = None
    landed: codec.LandedState | None = None
    sys_status: codec.SysStatus | None = None
    ekf: codec.EkfStatus | None = None
    truth_ned_m: np.ndarray | None = None
    truth_v_ned_mps: np.ndarray | None = None
    truth_new: bool = False  # a truth has arrived since the last take_truth()
    wind_ned_mps: np.ndarray | None = None
    attitude: codec.Attitude | None = None
    status_texts: list[str] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    last_seen_s: dict[str, float] = field(default_factory=dict)  # record type -> vehicle time

    @property
    def mode(self) -> str | None:
        return None if self.heartbeat is None else mode_name(self.heartbeat)

    @property
    def rel_alt_m(self) -> float | None:
        return None if self.global_pos is None else self.global_pos.rel_alt_m

    def take_truth(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The truth (position, velocity) for a control tick: the latest if one arrived since the
        previous take, else (None, None). The simulator's truth carries no time of its own (SIM_STATE
        has no timestamp), so an older one would be compared with the tick's reference and
        estimate as if the vehicle were still there: one 0.1 s period of flight (3 m at 30 m/s)
        counted as error for a truth lost on the way (the ground station's receive buffer full).
        A tick without one is not scored (NaN in the metrics)."""
        if not self.truth_new:
            return None, None
        self.truth_new = False
        return self.truth_ned_m, self.truth_v_ned_mps


class RecordingOutlet:
    """The sink, called now or (while ``deferring``) after the next SIM_STEP has gone out;
    either way in the order of the calls."""

    def __init__(self, sink: Sink):
        self.sink = sink
        self.deferring = False
        self._pending: list[Callable[[], None]] = []

    def _call(self, call: Callable[[], None]) -> None:
        if self.deferring:
            self._pending.append(call)
        else:
            self.drain()
            call()

    def on_record(self, t_s: float, rec, p_ned_m) -> None:
        self._call(partial(self.sink.on_record, t_s, rec, p_ned_m))

    def on_event(self, t_s: float, text: str) -> None:
        self._call(partial(self.sink.on_event, t_s, text))

    def on_tick(self, tick: TickRecord) -> None:
        self._call(partial(self.sink.on_tick, tick))

    def drain(self) -> None:
        """Hand the sink what was held, in order."""
        pending, self._pending = self._pending, []
        for call in pending:
            call()


# The records the view keeps only the latest of, and the view's field for each; those with a
# geodetic position are also placed in the mission's NED frame.
_LATEST = {
    codec.GlobalPosition: "global_pos",
    codec.GpsFix: "gps",
    codec.Home: "home",
    codec.Attitude: "attitude",
    codec.LandedState: "landed",
    codec.SysStatus: "sys_status",
    codec.EkfStatus: "ekf",
}
_GEODETIC = (codec.GlobalPosition, codec.GpsFix, codec.Home)


class TelemetryView:
    """Keeps the ``VehicleView`` and tells the estimator and the recording of each record."""

    def __init__(self, frame: LocalFrame, estimator: Estimator, outlet: RecordingOutlet):
        self.frame, self.estimator, self.outlet = frame, estimator, outlet
        self.view = VehicleView()
        self._full_truth = False  # a SIM_STATE (with altitude and velocity) has arrived

    def on_record(self, rec, *, t_rec_s: float, t_now_s: float) -> None:
        """One telemetry record, received at vehicle time ``t_rec_s`` (the link's latest stamp)
        while the flight's clock reads ``t_now_s``."""
        v = self.view
        v.last_seen_s[type(rec).__name__] = t_now_s
        p_ned = None
        kind = type(rec)
        latest = _LATEST.get(kind)
        if latest is not None:
            setattr(v, latest, rec)
            if kind in _GEODETIC:
                p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)
        elif kind is codec.Heartbeat:
            if v.heartbeat is None or (rec.armed, rec.custom_mode) != (
                v.heartbeat.armed,
                v.heartbeat.custom_mode,
            ):
                armed = "armed" if rec.armed else "disarmed"
                self.outlet.on_event(t_rec_s, f"mode {mode_name(rec)}, {armed}")
            v.heartbeat = rec
        elif kind is codec.TrueState:
            alt = rec.alt_msl_m
            if math.isfinite(alt):
                self._full_truth = True
            elif self._full_truth:
                return  # SIMSTATE beside SIM_STATE (ArduPilot SITL sends both): keep the full one
            else:  # SIMSTATE alone has no altitude: the vehicle's own
                alt = v.global_pos.alt_msl_m if v.global_pos is not None else self.frame.alt_m
            v.truth_ned_m = p_ned = self.frame.to_ned(rec.lat_deg, rec.lon_deg, alt)
            v.truth_v_ned_mps = rec.v_ned_mps
            v.truth_new = True
        elif kind is codec.TrueWind:
            v.wind_ned_mps = rec.wind_ned_mps
        elif kind is codec.StatusText:
            v.status_texts.append(rec.text)
        elif kind is codec.ParamValue:
            v.params[rec.name] = rec.value
        self.estimator.on_record(rec, p_ned)
        self.outlet.on_record(t_rec_s, rec, p_ned)
