"""The flight's own records for its summary, kept in memory as it flies.

``FlightRecords`` is a Sink beside the recording (``RecordingPair`` hands both every call): it keeps
what ``metrics.flight_figures`` needs, with times rounded as the recording stores them (integer
nanoseconds of the vehicle clock), so that the summary and a replay of the recording compute the
same figures with the same functions from the same numbers.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..link import codec
from .types import Sink, TickRecord

if TYPE_CHECKING:
    from ..metrics import FlightSeries


def _stored_s(t_s: float) -> float:
    """A vehicle time as the recording stores it (integer nanoseconds)."""
    return round(float(t_s) * 1e9) * 1e-9


class FlightRecords:
    def __init__(self, plan_time_s, plan_position_m, plan_power_w):
        self.plan_t_s = np.asarray(plan_time_s, float).reshape(-1)
        self.plan_ne_m = np.asarray(plan_position_m, float).reshape(-1, 2).copy()
        self.plan_power_w = np.asarray(plan_power_w, float).reshape(-1).copy()
        self.t0_s = math.nan
        self._ticks: list[tuple] = []
        self._track: list[tuple[float, float, float]] = []  # (t, north, east) of SIM_STATE
        self._ages_s: list[float] = []

    def on_record(self, t_s: float, rec, p_ned_m) -> None:
        if isinstance(rec, codec.TrueState):
            self._track.append((_stored_s(t_s), float(p_ned_m[0]), float(p_ned_m[1])))
        elif isinstance(rec, codec.GlobalPosition):
            self._ages_s.append(t_s - rec.t_s)

    def on_event(self, t_s: float, text: str) -> None:
        """Events are the recording's (and FlightLog's) alone."""

    def on_plan(self, t_s: float, from_slot: int, position_m, power_w) -> None:
        self.plan_ne_m[from_slot:] = np.asarray(position_m, float).reshape(-1, 2)
        self.plan_power_w[from_slot:] = np.asarray(power_w, float).reshape(-1)

    def on_tick(self, tick: TickRecord) -> None:
        if not self._ticks:  # the mission's start, as the first tick tells it
            self.t0_s = _stored_s(tick.t_s - tick.t_mission_s)
        truth, est = tick.truth_ned_m, tick.estimate
        nan2 = (math.nan, math.nan)
        cov = None if est is None else est.covariance
        c = np.full((2, 2), np.nan) if cov is None else np.asarray(cov, float)[:2, :2]
        self._ticks.append(
            (
                _stored_s(tick.t_s),
                tick.wall_s,
                tick.in_mission,
                nan2 if truth is None else (float(truth[0]), float(truth[1])),
                (float(tick.ref[0]), float(tick.ref[1])),
                nan2 if est is None else (float(est.p_ne_m[0]), float(est.p_ne_m[1])),
                (c[0, 0], c[0, 1], c[1, 1]),
            )
        )

    def series(self) -> FlightSeries:
        from ..metrics import FlightSeries  # with the numerical cores, after the flight

        cols = list(zip(*self._ticks, strict=True)) if self._ticks else [()] * 7
        track = np.asarray(self._track, float).reshape(-1, 3)
        track = track[np.argsort(track[:, 0], kind="stable")]  # the recording's time order
        return FlightSeries(
            tick_t_s=np.asarray(cols[0], float),
            tick_wall_s=np.asarray(cols[1], float),
            in_mission=np.asarray(cols[2], bool),
            truth_ne_m=np.asarray(cols[3], float).reshape(-1, 2),
            reference_ne_m=np.asarray(cols[4], float).reshape(-1, 2),
            estimate_ne_m=np.asarray(cols[5], float).reshape(-1, 2),
            covariance_ne_m2=np.asarray(cols[6], float).reshape(-1, 3),
            t0_s=self.t0_s,
            track_t_s=track[:, 0],
            track_ne_m=track[:, 1:],
            plan_t_s=self.plan_t_s,
            plan_ne_m=self.plan_ne_m,
            plan_power_w=self.plan_power_w,
            telemetry_age_s=np.asarray(self._ages_s, float),
        )


class RecordingPair:
    """Two sinks as one: the recording, then the flight's own records."""

    def __init__(self, recording: Sink, records: FlightRecords):
        self.recording, self.records = recording, records

    def on_record(self, t_s: float, rec, p_ned_m) -> None:
        self.recording.on_record(t_s, rec, p_ned_m)
        self.records.on_record(t_s, rec, p_ned_m)

    def on_tick(self, tick: TickRecord) -> None:
        self.recording.on_tick(tick)
        self.records.on_tick(tick)

    def on_event(self, t_s: float, text: str) -> None:
        self.recording.on_event(t_s, text)

    def on_plan(self, t_s: float, from_slot: int, position_m, power_w) -> None:
        self.recording.on_plan(t_s, from_slot, position_m, power_w)
        self.records.on_plan(t_s, from_slot, position_m, power_w)
