"""Surrogate vehicles for closed-loop tests and benchmarks of the controller (not the simulator).

Frame [north, east], SI units. ``LagVehicle`` is the onboard velocity loop the MPC will fly,
``a = kp (v_cmd - v) - k_drag (v - wind)`` with ``||a|| <= accel_max`` (or, with
``clip_demand``, the simulator's law: ``||kp (v_cmd - v)|| <= accel_max`` before drag), integrated with
``substeps`` semi-implicit Euler steps per control period. In steady state it drifts from the
command by ``d = k_drag / (kp + k_drag) (wind - v_cmd)`` (``steady_drift``). The paper's pure
kinematics is ``groundstation.control.model.step``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _clip(a: np.ndarray, radius: float) -> np.ndarray:
    norm = float(np.hypot(a[0], a[1]))
    return a * (radius / norm) if norm > radius else a


@dataclass(frozen=True, kw_only=True)
class LagVehicle:
    """First-order velocity loop with drag relative to the air and an acceleration limit."""

    kp_1ps: float = 2.0
    k_drag_1ps: float = 0.3
    accel_max_mps2: float = 5.0
    substeps: int = 10
    clip_demand: bool = False  # True: clip Kp (v_cmd - v) before drag, as sim_vehicle does

    def __post_init__(self) -> None:
        for name in ("kp_1ps", "accel_max_mps2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: got {value!r}, expected a finite number > 0")
        if not (np.isfinite(self.k_drag_1ps) and self.k_drag_1ps >= 0.0):
            raise ValueError(f"k_drag_1ps: got {self.k_drag_1ps!r}, expected a finite number >= 0")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps: got {self.substeps!r}, expected an integer >= 1")

    def step(self, p_m, v_mps, v_cmd_mps, wind_mps, dt_s: float):
        """Advance position (2,) and velocity (2,) over one control period; returns (p, v)."""
        p = np.array(p_m, dtype=float)
        v = np.array(v_mps, dtype=float)
        h = dt_s / self.substeps
        for _ in range(self.substeps):
            a = self.kp_1ps * (v_cmd_mps - v)
            if self.clip_demand:
                a = _clip(a, self.accel_max_mps2) - self.k_drag_1ps * (v - wind_mps)
            else:
                a = _clip(a - self.k_drag_1ps * (v - wind_mps), self.accel_max_mps2)
            v = v + h * a
            p = p + h * v
        return p, v

    def steady_drift(self, v_cmd_mps, wind_mps) -> np.ndarray:
        """Steady ground-velocity offset from the command, ``k_drag/(kp+k_drag) (w - v_cmd)``."""
        gain = self.k_drag_1ps / (self.kp_1ps + self.k_drag_1ps)
        return gain * (np.asarray(wind_mps, dtype=float) - np.asarray(v_cmd_mps, dtype=float))
