"""The per-tick policy, pure: (tick, time, mode, estimate, reference) -> the setpoint to send,
the hold timer, and whether to abort. No link, no clock, no recording.

- The vehicle out of its flight mode (GUIDED; PX4: OFFBOARD) -> abort MODE_CHANGED (the pilot has it).
- No usable estimate (none yet, or "degraded": fixes stopped) -> hold (zero horizontal velocity);
  still none after ``degraded_hold_s`` -> abort ESTIMATOR_DEGRADED (the caller lands).
- Otherwise the controller's command, clipped to ``vmax_mps``; the altitude by a proportional loop
  on the estimate's down (clipped to ``climb_mps``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .types import ControlOutput, FlightStatus, StateEstimate

if TYPE_CHECKING:  # annotations only (the config's stream table names the codec's message ids)
    from .config import FlightConfig


@dataclass(frozen=True, kw_only=True)
class TickDecision:
    v_cmd_ned_mps: np.ndarray  # (3,) to send
    control: ControlOutput | None  # None while holding
    held: bool
    hold_started: bool  # this tick began a hold (an event for the recording)
    abort: tuple[FlightStatus, str] | None = None  # set: send nothing, abort with this


class TickPolicy:
    """Holds the one piece of state across ticks: since when the estimate has been unusable."""

    def __init__(self, cfg: FlightConfig, *, flight_mode: str = "GUIDED"):
        self.cfg = cfg
        self.flight_mode = flight_mode  # the autopilot's (flight.autopilots)
        self.degraded_since_s: float | None = None

    def decide(
        self,
        *,
        t_s: float,
        mode: str | None,
        estimate: StateEstimate | None,
        command: Callable[[StateEstimate], ControlOutput],
    ) -> TickDecision:
        cfg = self.cfg
        if mode != self.flight_mode:
            return _abort(
                FlightStatus.MODE_CHANGED, f"the vehicle left {self.flight_mode} (now {mode})"
            )
        hold_started = False
        if estimate is None or estimate.status == "degraded":
            if self.degraded_since_s is None:
                self.degraded_since_s, hold_started = t_s, True
            if t_s - self.degraded_since_s > cfg.degraded_hold_s:
                return _abort(
                    FlightStatus.ESTIMATOR_DEGRADED,
                    f"no usable position estimate for {cfg.degraded_hold_s:.0f} s",
                )
            v_xy, out = np.zeros(2), None
        else:
            self.degraded_since_s = None
            out = command(estimate)
            v_xy = np.asarray(out.v_cmd_ne_mps, float)
        speed = float(np.hypot(*v_xy))
        if speed > cfg.vmax_mps:
            v_xy = v_xy * (cfg.vmax_mps / speed)
        down_m = -cfg.altitude_m if estimate is None else estimate.down_m
        v_down = float(
            np.clip(
                cfg.altitude_gain_per_s * (-cfg.altitude_m - down_m),
                -cfg.climb_mps,
                cfg.climb_mps,
            )
        )
        return TickDecision(
            v_cmd_ned_mps=np.array([v_xy[0], v_xy[1], v_down]),
            control=out,
            held=out is None,
            hold_started=hold_started,
        )


def _abort(status: FlightStatus, reason: str) -> TickDecision:
    return TickDecision(
        v_cmd_ned_mps=np.zeros(3),
        control=None,
        held=True,
        hold_started=False,
        abort=(status, reason),
    )


def settled(
    *, ticks_after: int, cfg: FlightConfig, estimate: StateEstimate | None, end_ref: np.ndarray
) -> tuple[bool, bool]:
    """After the mission's duration: (done, timed_out). Done when the estimate (never the truth)
    is within ``settle_tol_m`` of the end point and slower than 1 m/s, or after
    ``settle_timeout_s``."""
    if ticks_after * cfg.dt_s >= cfg.settle_timeout_s:
        return True, True
    if estimate is None:
        return False, False
    close = float(np.hypot(*(estimate.p_ne_m - end_ref[:2]))) <= cfg.settle_tol_m
    return close and float(np.hypot(*estimate.v_ne_mps)) <= 1.0, False
