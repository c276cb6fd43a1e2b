"""The flight's types: what the loop exchanges with the estimator, the controller, the recording
sink and the link (the protocols they implement), and how a flight ends. No I/O, no clock."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..link.stats import LinkStats

if TYPE_CHECKING:  # annotations only: the decoded records (the codec imports pymavlink)
    from ..link import codec


class Pacing(Enum):
    LOCKSTEP = "lockstep"
    REALTIME = "realtime"
    SPEEDUP = "speedup"


class FlightStatus(Enum):
    COMPLETED = "completed"
    VEHICLE_LOST = "vehicle_lost"
    COMMAND_REJECTED = "command_rejected"
    MODE_CHANGED = "mode_changed"
    TIMEOUT = "timeout"
    INTERRUPTED = "interrupted"
    ESTIMATOR_DEGRADED = "estimator_degraded"
    INTERNAL_ERROR = "internal_error"
    REFUSED = "refused"  # the mission asks for more than the vehicle's limits: not flown

    @property
    def lands_vehicle(self) -> bool:
        """After this outcome the ground station lands the vehicle itself. Not after COMPLETED
        (already landed), MODE_CHANGED (the pilot has it: no LAND fights them) or VEHICLE_LOST
        (nothing to talk to: its own failsafe lands it)."""
        return self in _LANDS

    @property
    def exit_code(self) -> int:
        codes = {FlightStatus.COMPLETED: 0, FlightStatus.INTERRUPTED: 130, FlightStatus.REFUSED: 2}
        return codes.get(self, 1)


_LANDS = frozenset(
    {
        FlightStatus.TIMEOUT,
        FlightStatus.COMMAND_REJECTED,
        FlightStatus.ESTIMATOR_DEGRADED,
        FlightStatus.INTERRUPTED,
        FlightStatus.INTERNAL_ERROR,
    }
)


class FlightAborted(RuntimeError):
    def __init__(self, status: FlightStatus, reason: str):
        super().__init__(reason)
        self.status = status
        self.reason = reason


@dataclass(frozen=True, kw_only=True)
class StateEstimate:
    """What the controller sees (mission NED frame, horizontal)."""

    t_s: float
    p_ne_m: np.ndarray  # (2,) north, east
    v_ne_mps: np.ndarray  # (2,)
    drift_ne_mps: np.ndarray  # (2,) wind-induced drift the vehicle's velocity loop leaves
    down_m: float
    covariance: np.ndarray | None = None  # of [p_n, p_e, v_n, v_e, d_n, d_e] where estimated
    status: str = "ok"  # "ok" or "degraded" (fixes stopped: the loop holds, then lands)
    nis: float = float("nan")  # normalised innovation squared of the last fused fix


class Estimator(Protocol):
    def on_record(self, rec: codec.Telemetry, p_ned_m: np.ndarray | None) -> None: ...
    def on_command(self, t_s: float, v_ned_mps: np.ndarray) -> None: ...
    def on_autopilot(self, t_s: float) -> None: ...  # the autopilot flies itself from t_s (LAND)
    def estimate(self, t_s: float) -> StateEstimate | None: ...


@dataclass(frozen=True, kw_only=True)
class ControlOutput:
    v_cmd_ne_mps: np.ndarray  # (2,) horizontal velocity command, north/east
    predicted_m: np.ndarray | None = None  # (n, 2) predicted positions, if the controller has them
    status: str = "ok"
    solve_s: float = 0.0


class Controller(Protocol):
    def command(self, k: int, estimate: StateEstimate) -> ControlOutput: ...
    def sent(self, v_ned_mps: np.ndarray) -> None: ...  # what was actually sent (clipped, held)

    def summary_counters(self) -> dict[str, int | float]:
        """The controller's own counters for summary.json's ``controller`` entry (e.g. the MPC's
        solver calls); none by default."""
        return {}


@dataclass(frozen=True, kw_only=True)
class TickRecord:
    """Everything the loop knew and decided at one control tick (mission NED frame, SI)."""

    k: int
    t_s: float  # vehicle clock
    t_mission_s: float  # since the start of the mission (end of take-off)
    in_mission: bool  # False while settling on the end point after the mission's duration
    ref: np.ndarray  # (4,) reference [p_n, p_e, v_n, v_e]
    estimate: StateEstimate | None
    control: ControlOutput | None
    v_cmd_ned_mps: np.ndarray  # (3,) the setpoint sent
    altitude_m: float
    truth_ned_m: np.ndarray | None  # the SIM_STATE since the previous tick (metrics only), or None
    truth_v_ned_mps: np.ndarray | None
    wind_ned_mps: np.ndarray | None  # latest true wind (WIND), metrics only
    link_received: int  # messages received from the vehicle so far
    link_sent: int  # messages sent so far
    link_lost: int  # gaps in the vehicle's sequence numbers so far
    wall_s: float  # the injected wall clock at the tick (for the loop's own timing)
    held: bool = False  # the policy held (zero horizontal velocity): no usable estimate


class Sink(Protocol):
    """Where the flight goes (the Rerun recording): it decides entity paths and batching.

    Events (``on_event``) mark what a viewer shows on the timeline: mode and arming changes,
    "mission start", "mission end", "hold: ...", "abort: ...", "param NAME: old -> new"."""

    def on_record(self, t_s: float, rec: codec.Telemetry, p_ned_m: np.ndarray | None) -> None: ...
    def on_tick(self, tick: TickRecord) -> None: ...
    def on_event(self, t_s: float, text: str) -> None: ...

    def on_plan(self, t_s: float, from_slot: int, position_m: np.ndarray, power_w) -> None:
        """A replan was spliced in (``flight.replanning``): from slot ``from_slot`` on, the plan
        flown is ``position_m`` (M, 2) mission NED m and ``power_w`` (M,) W."""


class Link(Protocol):
    """What the flight needs of a vehicle link (``link.mavlink_link.MavlinkLink``; the tests'
    FakeLink). ``latest_t_s`` is the vehicle's clock (its latest ``time_boot_ms``),
    ``last_heartbeat_wall_s`` the wall time of its latest heartbeat, ``stats`` its counters."""

    latest_t_s: float | None
    last_heartbeat_wall_s: float | None
    stats: LinkStats

    def poll(self, timeout_s: float = 0.0) -> list: ...
    def send_heartbeat(self) -> None: ...
    def set_mode(self, name: str) -> None: ...
    def command_long(self, command: int, *params: float) -> None:
        """A COMMAND_LONG (PX4's DO_SET_MODE: base mode, main mode, sub mode)."""

    def arm(self, arm: bool = True, *, force: bool = False) -> None: ...
    def takeoff(self, altitude_m: float) -> None: ...
    def land(self) -> None: ...
    def sim_step(self, dt_s: float, seq: int = 0) -> None: ...
    def send_velocity(self, t_s: float, v_ned_mps) -> None: ...
    def request_message_interval(self, msg_id: int, interval_s: float) -> None: ...
    def request_data_stream(self, stream_id: int, rate_hz: float) -> None: ...
    def request_home(self) -> None: ...
    def param_read(self, name: str) -> None: ...
    def param_set(self, name: str, value: float) -> None: ...
    def send_timesync(self, ts1_ns: int) -> None:
        """A TIMESYNC request stamped ``ts1_ns``; the vehicle echoes it with its own clock."""

    def discard_pending(self) -> int:
        """Drop what is waiting to be received, unread (a backlog of stale telemetry); returns
        how many datagrams (a link that cannot: 0)."""

    def hold_sends(self) -> None:
        """Keep what is sent from now on until ``release_sends`` (a link that cannot batch its
        sends sends them at once)."""

    def release_sends(self) -> None:
        """Send what ``hold_sends`` kept, in order."""
