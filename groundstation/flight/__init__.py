"""The flight: a pure tick policy and named pre-flight steps over a Link protocol.

- ``types``: the types the loop exchanges (estimate, control output, tick record, statuses) and
  the protocols it is driven through (Estimator, Controller, Sink, Link).
- ``config``: FlightConfig and the streams it asks for.
- ``policy``: one control tick, pure (hold timer, speed clip, altitude loop, abort decisions).
- ``session``: the conversation with the vehicle, of parts with one job each: ``step_clock``
  (the vehicle's clock: lockstep SIM_STEPs or real-time pacing), ``command_channel`` (ACKs,
  retries, TIMESYNC), ``stream_watch`` (silent streams), ``telemetry_view`` (the latest
  telemetry, told to the estimator and the recording); the wall clock is injected.
- ``preflight``: connect, streams, home, ready, mode, arm, take-off.
- ``loop``: the mission, settling, landing.
- ``records``: what summary.json is computed from, kept in memory as the flight goes.
The wiring (which estimator, controller and sink; the vehicle child process) is ``groundstation.
wiring``.
"""

from .config import FlightConfig, StreamRequest, default_streams
from .limits import Envelope
from .loop import fly_mission, land_and_disarm, land_now, restore_params
from .policy import TickDecision, TickPolicy, settled
from .session import FlightLog, Session, VehicleView
from .types import (
    Controller,
    ControlOutput,
    Estimator,
    FlightAborted,
    FlightStatus,
    Link,
    Pacing,
    Sink,
    StateEstimate,
    TickRecord,
)

__all__ = [
    "ControlOutput",
    "Controller",
    "Envelope",
    "Estimator",
    "FlightAborted",
    "FlightConfig",
    "FlightLog",
    "FlightStatus",
    "Link",
    "Pacing",
    "Session",
    "Sink",
    "StateEstimate",
    "StreamRequest",
    "TickDecision",
    "TickPolicy",
    "TickRecord",
    "VehicleView",
    "default_streams",
    "fly_mission",
    "land_and_disarm",
    "land_now",
    "restore_params",
    "settled",
]
