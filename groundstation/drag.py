"""A multirotor frame's horizontal drag law and standard gravity: the vehicle physics the planner
(``planning.dynamics``: the top speed, the wind envelope) and the wind estimate
(``estimation.wind``: the air velocity from the tilt) share. Pure; imports only the standard
library, so the planner does not load the estimator's libraries with it."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["G_MPS2", "DragLaw"]

G_MPS2 = 9.80665


@dataclass(frozen=True)
class DragLaw:
    """``D(s) = linear_per_s s + quadratic_per_m s^2``: the horizontal drag deceleration (m/s^2)
    of the frame at air speed ``s`` (m/s)."""

    linear_per_s: float
    quadratic_per_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("linear_per_s", "quadratic_per_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"DragLaw.{name}={v!r}: expected a finite number >= 0")
        if self.linear_per_s == 0 and self.quadratic_per_m == 0:
            raise ValueError("DragLaw: expected linear_per_s or quadratic_per_m > 0 (no drag)")

    def accel_mps2(self, airspeed_mps: float) -> float:
        """``D(s)``, m/s^2."""
        s = float(airspeed_mps)
        return self.linear_per_s * s + self.quadratic_per_m * s * s

    def airspeed_mps(self, accel_mps2: float) -> float:
        """``D^-1(a)`` for ``a >= 0``: the air speed whose drag is ``a`` (the positive root)."""
        a, c1, c2 = float(accel_mps2), self.linear_per_s, self.quadratic_per_m
        if c2 == 0.0:
            return a / c1
        if a <= 0.0:
            return 0.0
        return 2.0 * a / (c1 + math.sqrt(c1 * c1 + 4.0 * c2 * a))  # no cancellation at a ~ 0

    def top_airspeed_mps(self, tilt_max_rad: float) -> float:
        """The air speed at which the drag takes the whole tilt-limited thrust ``g tan(tilt)``:
        the vehicle's top speed in still air."""
        return self.airspeed_mps(G_MPS2 * math.tan(tilt_max_rad))
