"""Clocks: how simulated time relates to wall time. Pure (wall time is passed in).

REALTIME: sim = wall (K = 1); SPEEDUP: sim = K x wall; LOCKSTEP: sim advances only on SIM_STEP.
"""

from __future__ import annotations

import enum
import math

PHYSICS_RATE_HZ = 100  # the simulation's fixed tick rate (sim_vehicle.simulation runs on it)


class ClockMode(enum.Enum):
    REALTIME = "realtime"
    LOCKSTEP = "lockstep"
    SPEEDUP = "speedup"


class FreeRunPacer:
    """Maps wall seconds to a sim-time target (us) with factor K, anchored at a point."""

    def __init__(self, speedup: float) -> None:
        self.set_speedup(speedup)
        self._t0_us = 0
        self._wall0_s = 0.0

    def set_speedup(self, speedup: float) -> None:
        if not (math.isfinite(speedup) and speedup > 0):
            raise ValueError(f"speedup={speedup!r}: expected a finite number > 0")
        self.speedup = float(speedup)

    def anchor(self, t_us: int, wall_s: float) -> None:
        """From now on, sim time t_us corresponds to wall_s."""
        self._t0_us = t_us
        self._wall0_s = wall_s

    def target_us(self, wall_s: float) -> int:
        return self._t0_us + int((wall_s - self._wall0_s) * self.speedup * 1e6)

    def wall_at(self, t_us: int) -> float:
        return self._wall0_s + (t_us - self._t0_us) * 1e-6 / self.speedup


class LockstepGate:
    """Lockstep bookkeeping in wall time: idle heartbeats and the fall-back to real time."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.first_step_wall_s: float | None = None
        self.last_step_wall_s: float | None = None

    def stepped(self, wall_s: float) -> None:
        if self.first_step_wall_s is None:
            self.first_step_wall_s = wall_s
        self.last_step_wall_s = wall_s

    def timed_out(self, wall_s: float) -> bool:
        return self.last_step_wall_s is not None and wall_s - self.last_step_wall_s > self.timeout_s

    def idle(self, wall_s: float) -> bool:
        """No step in the last wall second (or none yet)."""
        return self.last_step_wall_s is None or wall_s - self.last_step_wall_s >= 1.0
