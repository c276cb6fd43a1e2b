"""The secure trajectory and power planning problem (paper eq. (13)), frozen and validated.

Conventions (the paper's gaps filled):

- Frame: the paper's horizontal ``[x, y] = [north, east]`` in metres; the UAV flies at the fixed
  altitude ``H = altitude_m`` above the ground nodes.
- ``N = duration_s / slot_s`` positions ``q_1..q_N`` (slot starts ``t_n = (n - 1) slot_s``),
  ``q_1 = start_m``, ``q_N = end_m`` and ``||q_{n+1} - q_n|| <= vmax_mps * slot_s``: the end must
  be reachable in ``N - 1`` moves.
- BS power ``p0 = bs_power_w`` every slot; UAV power ``p_n >= 0`` with the AVERAGE budget
  ``(1/N) sum p_n <= avg_power_w`` and the optional peak ``p_n <= peak_power_w`` (``inf``: none).
- Information causality ``R_ub,n <= R_au,n`` (13b), equivalently
  ``p_n <= p0 (H^2 + ||q_n - bob||^2) / (H^2 + ||q_n - bs||^2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["PlanError", "PlanProblem", "problem_from_mission"]

Point = tuple[float, float]


class PlanError(ValueError):
    """Bad planning input; the message names the field, the value and what was expected."""


def _point(name: str, value: object) -> Point:
    try:
        x, y = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise PlanError(f"{name}={value!r}: expected a (north, east) pair in metres") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PlanError(f"{name}={value!r}: expected finite (north, east) metres")
    return (x, y)


def _positive(name: str, value: object, unit: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PlanError(f"{name}={value!r}: expected a finite number > 0 {unit}") from None
    if not (math.isfinite(v) and v > 0):
        raise PlanError(f"{name}={value!r}: expected a finite number > 0 {unit}")
    return v


@dataclass(frozen=True, kw_only=True)
class PlanProblem:
    """One planning problem; all lengths in metres (paper frame), times in s, powers in W."""

    start_m: Point
    end_m: Point
    bs_m: Point
    bob_m: Point
    eve_m: Point
    altitude_m: float
    duration_s: float
    slot_s: float
    vmax_mps: float
    gamma0_per_w: float
    bs_power_w: float
    avg_power_w: float
    peak_power_w: float = math.inf

    def __post_init__(self) -> None:
        for name in ("start_m", "end_m", "bs_m", "bob_m", "eve_m"):
            object.__setattr__(self, name, _point(name, getattr(self, name)))
        units = {
            "altitude_m": "m",
            "duration_s": "s",
            "slot_s": "s",
            "vmax_mps": "m/s",
            "gamma0_per_w": "1/W",
            "bs_power_w": "W",
            "avg_power_w": "W",
        }
        for name, unit in units.items():
            object.__setattr__(self, name, _positive(name, getattr(self, name), unit))
        try:
            peak = float(self.peak_power_w)
        except (TypeError, ValueError):
            peak = math.nan
        if math.isnan(peak) or peak <= 0:
            raise PlanError(
                f"peak_power_w={self.peak_power_w!r}: expected a number > 0 W (inf for no limit)"
            )
        object.__setattr__(self, "peak_power_w", peak)
        ratio = self.duration_s / self.slot_s
        n = round(ratio)
        if abs(ratio - n) > 1e-9 * max(1.0, ratio) or n < 2:
            raise PlanError(
                f"duration_s={self.duration_s!r} with slot_s={self.slot_s!r}: expected a whole "
                f"number >= 2 of slots (duration_s / slot_s = {ratio:.6g})"
            )
        dist = math.dist(self.start_m, self.end_m)
        reach = (n - 1) * self.step_m
        if dist > reach * (1.0 - 1e-9):
            n_min = math.ceil(dist / self.step_m / (1.0 - 1e-9)) + 1
            raise PlanError(
                f"duration_s={self.duration_s!r}: the end {self.end_m} is {dist:.1f} m from the "
                f"start, more than vmax_mps * slot_s * (N - 1) = {reach:.1f} m; expected "
                f"duration_s >= {n_min * self.slot_s:.6g} s (the shortest feasible duration)"
            )

    @property
    def n_slots(self) -> int:
        """Number of slots (and positions) N."""
        return round(self.duration_s / self.slot_s)

    @property
    def step_m(self) -> float:
        """Largest move per slot, ``vmax_mps * slot_s`` (m)."""
        return self.vmax_mps * self.slot_s

    @property
    def budget_w(self) -> float:
        """Total power budget ``N * avg_power_w`` (W summed over slots)."""
        return self.n_slots * self.avg_power_w

    @property
    def time_s(self) -> NDArray[np.float64]:
        """Slot start times ``(n - 1) slot_s``, shape (N,)."""
        return np.arange(self.n_slots) * self.slot_s

    def channel(self, q_m: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
        """Per-slot SNR per watt to Bob and Eve, and the causality power cap, at positions q_m.

        Returns ``(a, e, cap_w)``: ``a = gamma0 / d_ub^2`` and ``e = gamma0 / d_ue^2`` in 1/W, and
        ``cap_w = min(p0 d_ub^2 / d_au^2, peak)`` in W (the largest power allowed by (13b) and the
        peak limit).
        """
        q = np.asarray(q_m, dtype=float)
        h2 = self.altitude_m**2
        d_ub = h2 + np.sum((q - np.asarray(self.bob_m)) ** 2, axis=1)
        d_ue = h2 + np.sum((q - np.asarray(self.eve_m)) ** 2, axis=1)
        d_au = h2 + np.sum((q - np.asarray(self.bs_m)) ** 2, axis=1)
        cap = np.minimum(self.bs_power_w * d_ub / d_au, self.peak_power_w)
        return self.gamma0_per_w / d_ub, self.gamma0_per_w / d_ue, cap


def problem_from_mission(mission: Any) -> PlanProblem:
    """The planning problem of a loaded ``groundstation.mission.Mission``."""
    from groundstation.secrecy import gamma0_per_w

    scene, radio = mission.scene, mission.radio
    return PlanProblem(
        start_m=scene.start_m,
        end_m=scene.end_m,
        bs_m=scene.bs_m,
        bob_m=scene.bob_m,
        eve_m=scene.eve_m,
        altitude_m=mission.mission.altitude_m,
        duration_s=mission.mission.duration_s,
        slot_s=mission.planner.slot_s,
        vmax_mps=mission.vehicle.vmax_mps,
        gamma0_per_w=gamma0_per_w(radio.ref_gain_db, radio.noise_dbm),
        bs_power_w=radio.bs_power_w,
        avg_power_w=radio.uav_avg_power_w,
        peak_power_w=radio.uav_peak_power_w,
    )
