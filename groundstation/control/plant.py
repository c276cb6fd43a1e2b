"""Surrogate vehicles for closed-loop tests and benchmarks of the controller (not the simulator).

Frame [north, east], SI units. ``LagVehicle`` is the onboard velocity loop the MPC will fly,
``a = Kp (v_cmd - v) - k_drag (v - wind)`` with ``||a|| <= accel_max`` (or, with
``clip_demand``, the simulator's law: ``||Kp (v_cmd - v)|| <= accel_max`` before drag), integrated with
``substeps`` semi-implicit Euler steps per control period. In steady state it drifts from the
command by ``d = k_drag / (Kp + k_drag) (wind - v_cmd)`` (``steady_drift``). The paper's pure
kinematics is ``groundstation.control.model.step``. Kp is ``velocity_gain_per_s`` and k_drag
``drag_per_s``, as the mission's ``vehicle`` table names them.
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

    velocity_gain_per_s: float = 2.0  # Kp
    drag_per_s: float = 0.3  # k_drag
    accel_max_mps2: float = 5.0
    substeps: int = 10
    clip_demand: bool = False  # True: clip Kp (v_cmd - v) before drag, as sim_vehicle does

    def __post_init__(self) -> None:
        for name in ("velocity_gain_per_s", "accel_max_mps2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: got {value!r}, expected a finite number > 0")
        if not (np.isfinite(self.drag_per_s) and self.drag_per_s >= 0.0):
            raise ValueError(f"drag_per_s: got {self.drag_per_s!r}, expected a finite number >= 0")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps: got {self.substeps!r}, expected an integer >= 1")

    def step(self, p_ne_m, v_ne_mps, v_cmd_ne_mps, wind_ne_mps, dt_s: float):
        """Advance position (2,) and velocity (2,) over one control period; returns (p, v)."""
        p = np.array(p_ne_m, dtype=float)
        v = np.array(v_ne_mps, dtype=float)
        h = dt_s / self.substeps
        for _ in range(self.substeps):
            a = self.velocity_gain_per_s * (v_cmd_ne_mps - v)
            if self.clip_demand:
                a = _clip(a, self.accel_max_mps2) - self.drag_per_s * (v - wind_ne_mps)
            else:
                a = _clip(a - self.drag_per_s * (v - wind_ne_mps), self.accel_max_mps2)
            v = v + h * a
            p = p + h * v
        return p, v

    def steady_drift(self, v_cmd_ne_mps, wind_ne_mps) -> np.ndarray:
        """Steady ground-velocity offset from the command, ``k_drag/(Kp+k_drag) (w - v_cmd)``."""
        gain = self.drag_per_s / (self.velocity_gain_per_s + self.drag_per_s)
        wind = np.asarray(wind_ne_mps, dtype=float)
        return gain * (wind - np.asarray(v_cmd_ne_mps, dtype=float))
