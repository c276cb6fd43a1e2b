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
- Beyond the paper, the vehicle's limits (``dynamics.py``): from rest (``v_0 = 0``),
  optionally arriving at rest (``end_at_rest``), per slot ``model = "accel"``
  (``|a_n| <= accel_max_mps2``) or ``"thrust"`` (``|a_n + drag_per_s (v_mean - wind)| <=
  accel_max_mps2``). ``accel_max_mps2 = inf`` (the default) is the paper's problem unchanged.
- Eavesdroppers known only to a region: ``eves`` holds discs ``(centre_m, radius_m)`` (empty:
  the one known point ``eve_m``). ``objective = "worst_case"`` plans against each disc's worst
  point (``secrecy.worst_eve_distance2_m2``), ``"nominal"`` against the centres only. With
  several eavesdroppers the rate to Eve in a slot is the largest of theirs.
- Replanning in flight (``replan.py``): ``initial_velocity_ne_mps`` replaces ``v_0 = 0`` by the
  vehicle's velocity at the start (north, east) m/s; the default ``(0, 0)`` is "from rest".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundstation.secrecy import disc_list, gamma0_per_w

__all__ = ["OBJECTIVES", "PlanError", "PlanProblem", "TooShortError", "problem_from_mission"]

Point = tuple[float, float]
OBJECTIVES = ("nominal", "worst_case")


class PlanError(ValueError):
    """Bad planning input; the message names the field, the value and what was expected."""


class TooShortError(PlanError):
    """The end cannot be reached within the duration; ``shortest_s`` is the shortest feasible
    duration (a whole number of slots)."""

    def __init__(self, message: str, shortest_s: float):
        super().__init__(message)
        self.shortest_s = shortest_s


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


def _limit(name: str, value, unit: str) -> float:
    """A limit: a number > 0, ``inf`` for none."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if math.isnan(x) or x <= 0:
        raise PlanError(f"{name}={value!r}: expected a number > 0 {unit} (inf for no limit)")
    return x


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
    model: str = "accel"
    accel_max_mps2: float = math.inf
    end_at_rest: bool = False
    drag_per_s: float = 0.0
    wind_ne_mps: Point = (0.0, 0.0)
    initial_velocity_ne_mps: Point = (0.0, 0.0)
    eves: tuple[tuple[Point, float], ...] = ()
    objective: str = "nominal"

    def __post_init__(self) -> None:
        self._check_eves()
        names = ("start_m", "end_m", "bs_m", "bob_m", "eve_m", "wind_ne_mps")
        for name in (*names, "initial_velocity_ne_mps"):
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
        object.__setattr__(self, "peak_power_w", _limit("peak_power_w", self.peak_power_w, "W"))
        self._check_dynamics()
        ratio = self.duration_s / self.slot_s
        n = round(ratio)
        if abs(ratio - n) > 1e-9 * max(1.0, ratio) or n < 2:
            raise PlanError(
                f"duration_s={self.duration_s!r} with slot_s={self.slot_s!r}: expected a whole "
                f"number >= 2 of slots (duration_s / slot_s = {ratio:.6g})"
            )
        dist = math.dist(self.start_m, self.end_m)
        reach = (n - 1) * self.step_m
        if not self.within_speed_reach(self.start_m, n):
            n_min = math.ceil(dist / self.step_m / (1.0 - 1e-9)) + 1
            raise TooShortError(
                f"duration_s={self.duration_s!r}: the end {self.end_m} is {dist:.1f} m from the "
                f"start, more than vmax_mps * slot_s * (N - 1) = {reach:.1f} m; expected "
                f"duration_s >= {n_min * self.slot_s:.6g} s (the shortest feasible duration)",
                n_min * self.slot_s,
            )
        if self.dynamic:
            self._check_reachable(n, n_min=math.ceil(dist / self.step_m / (1.0 - 1e-9)) + 1)

    def _check_eves(self) -> None:
        """``eves`` empty: the one known point ``eve_m``; else discs whose first centre is
        ``eve_m``, radii >= 0, none covering Bob (no secrecy is possible there)."""
        if self.objective not in OBJECTIVES:
            raise PlanError(
                f"objective={self.objective!r}: expected one of {', '.join(OBJECTIVES)}"
            )
        eve = _point("eve_m", self.eve_m)
        bob = _point("bob_m", self.bob_m)
        try:
            discs = disc_list(self.eves)
        except ValueError as e:
            raise PlanError(str(e)) from None
        for i, (c, r) in enumerate(discs):
            if r > 0 and math.dist(c, bob) <= r:
                raise PlanError(
                    f"eves[{i}].radius_m={r!r}: the disc around {c} covers Bob at {bob}; expected "
                    f"a radius < {math.dist(c, bob):.6g} m (the distance to Bob)"
                )
        if not discs:
            discs = [(eve, 0.0)]
        elif discs[0][0] != eve:
            raise PlanError(f"eve_m={eve}: expected the first disc's centre {discs[0][0]}")
        object.__setattr__(self, "eves", tuple(discs))

    @property
    def discs(self) -> tuple[tuple[Point, float], ...]:
        """The eavesdroppers the objective plans against: ``eves`` with their radii
        (``"worst_case"``) or their centres only (``"nominal"``, radius 0)."""
        if self.objective == "worst_case":
            return self.eves
        return tuple((c, 0.0) for c, _ in self.eves)

    @property
    def single_eve(self) -> bool:
        """One eavesdropper at a known point: the paper's problem (13) exactly."""
        return len(self.discs) == 1 and self.discs[0][1] == 0.0

    def _check_dynamics(self) -> None:
        from groundstation.planning.dynamics import MODELS

        if self.model not in MODELS:
            raise PlanError(f"model={self.model!r}: expected one of {', '.join(MODELS)}")
        a = _limit("accel_max_mps2", self.accel_max_mps2, "m/s^2")
        object.__setattr__(self, "accel_max_mps2", a)
        if not isinstance(self.end_at_rest, bool):
            raise PlanError(f"end_at_rest={self.end_at_rest!r}: expected true or false")
        try:
            k = float(self.drag_per_s)
        except (TypeError, ValueError):
            k = math.nan
        if not (math.isfinite(k) and k >= 0):
            raise PlanError(f"drag_per_s={self.drag_per_s!r}: expected a finite number >= 0 1/s")
        object.__setattr__(self, "drag_per_s", k)
        hover = self.force_drag_per_s * math.hypot(*self.force_wind_ne_mps)
        if hover >= a:
            raise PlanError(
                f"accel_max_mps2={a!r}: expected more than drag_per_s * |wind_ne_mps| = "
                f"{hover:.6g} m/s^2 (the thrust that holds a hover against the wind)"
            )

    def _check_reachable(self, n: int, *, n_min: int) -> None:
        """A straight profile (an LP, legs.py) proves the end reachable; without one, the
        "accel" model's shortest duration is the straight leg's (any path projected on the
        line start -> end meets the same 1-D bounds), the "thrust" model's the convex
        reachability solve's (feasibility.py), as the wind across the line may favour a curve."""
        from groundstation.planning.feasibility import GAP_TOL_M, end_gap_m, shortest_n_slots
        from groundstation.planning.legs import fewest_moves, straight_start_m

        if self.initial_velocity_ne_mps != (0.0, 0.0):  # legs.py profiles start from rest
            if end_gap_m(self) <= GAP_TOL_M:
                return
            raise TooShortError(  # no search for the shortest: a replan only needs a yes/no
                f"duration_s={self.duration_s!r}: the end {self.end_m} cannot be reached from "
                f"{self.start_m} at {self.initial_velocity_ne_mps} m/s with model={self.model!r}, "
                f"accel_max_mps2={self.accel_max_mps2!r}, end_at_rest={self.end_at_rest!r}",
                math.nan,
            )
        elif straight_start_m(self) is not None:
            return
        elif self.force_drag_per_s == 0.0:
            moves = fewest_moves(
                self, self.start_m, self.end_m, end_at_rest=self.end_at_rest, limit=10**7
            )
            n_short = n + 1 if moves is None else max(moves + 1, n + 1)
        elif end_gap_m(self) <= GAP_TOL_M:
            return
        else:
            n_short = shortest_n_slots(self, max(n_min, n + 1))
        raise TooShortError(
            f"duration_s={self.duration_s!r}: the end {self.end_m} cannot be reached from rest "
            f"with model={self.model!r}, accel_max_mps2={self.accel_max_mps2!r}, "
            f"end_at_rest={self.end_at_rest!r}, vmax_mps={self.vmax_mps!r}; expected "
            f"duration_s >= {n_short * self.slot_s:.6g} s (the shortest feasible duration)",
            n_short * self.slot_s,
        )

    @property
    def dynamic(self) -> bool:
        """Whether the vehicle's acceleration model constrains the plan (finite accel_max)."""
        return math.isfinite(self.accel_max_mps2)

    @property
    def force_drag_per_s(self) -> float:
        """The drag of the model's force rows: ``drag_per_s`` for "thrust", 0 for "accel"."""
        return self.drag_per_s if self.model == "thrust" else 0.0

    @property
    def force_wind_ne_mps(self) -> Point:
        """The wind of the model's force rows: ``wind_ne_mps`` for "thrust", 0 for "accel"."""
        return self.wind_ne_mps if self.model == "thrust" else (0.0, 0.0)

    @property
    def n_slots(self) -> int:
        """Number of slots (and positions) N."""
        return round(self.duration_s / self.slot_s)

    @property
    def step_m(self) -> float:
        """Largest move per slot, ``vmax_mps * slot_s`` (m)."""
        return self.vmax_mps * self.slot_s

    def within_speed_reach(self, start_m, n_slots: int) -> bool:
        """The end within ``vmax_mps * slot_s * (n_slots - 1)`` of ``start_m``: the speed
        bound's check of this problem (``n_slots`` from its start) or of a remainder of it."""
        return math.dist(start_m, self.end_m) <= (n_slots - 1) * self.step_m * (1.0 - 1e-9)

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
        from groundstation.secrecy import worst_eve_distance2_m2

        q = np.asarray(q_m, dtype=float)
        h2 = self.altitude_m**2
        d_ub = h2 + np.sum((q - np.asarray(self.bob_m)) ** 2, axis=1)
        # the worst eavesdropper of the objective (the one known point: ||q - eve||^2 exactly)
        d_ue = h2 + np.min(worst_eve_distance2_m2(q, self.discs), axis=1)
        d_au = h2 + np.sum((q - np.asarray(self.bs_m)) ** 2, axis=1)
        cap = np.minimum(self.bs_power_w * d_ub / d_au, self.peak_power_w)
        return self.gamma0_per_w / d_ub, self.gamma0_per_w / d_ue, cap


def problem_from_mission(mission: Any) -> PlanProblem:
    """The planning problem of a loaded ``groundstation.mission.Mission``; a mission too short
    for its limits raises ``TooShortError`` naming the mission keys."""
    pl = mission.planner
    try:
        return _problem(mission)
    except TooShortError as e:
        raise TooShortError(
            f"mission.duration_s = {mission.mission.duration_s!r}: too short to reach the end "
            f"from rest with planner.model = {pl.model!r}, planner.accel_max_mps2 = "
            f"{pl.accel_max_mps2!r}, planner.end_at_rest = {str(pl.end_at_rest).lower()}, "
            f"vehicle.vmax_mps = {mission.vehicle.vmax_mps!r}; expected mission.duration_s >= "
            f"{e.shortest_s:.6g} s (the shortest feasible duration)",
            e.shortest_s,
        ) from None


def wind_ne_mps(speed_mps: float, from_deg: float) -> Point:
    """The steady wind as a (north, east) velocity (m/s): ``from_deg`` is where it comes FROM
    (270: a westerly, blowing towards the east)."""
    rad = math.radians(from_deg)
    return (-speed_mps * math.cos(rad), -speed_mps * math.sin(rad))


def _problem(mission: Any) -> PlanProblem:
    scene, radio, pl = mission.scene, mission.radio, mission.planner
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
        model=pl.model,
        accel_max_mps2=pl.accel_max_mps2,
        end_at_rest=pl.end_at_rest,
        drag_per_s=mission.vehicle.drag_per_s,
        # planner.wind = "learned": the plan knows no wind before the flight (flight/wind_step.py)
        wind_ne_mps=(
            wind_ne_mps(mission.wind.speed_mps, mission.wind.from_deg)
            if pl.wind == "announced"
            else (0.0, 0.0)
        ),
        eves=tuple((e.position_m, e.radius_m) for e in scene.eve),
        objective=pl.objective,
    )
