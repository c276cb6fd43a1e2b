"""The vehicle's limits on a plan: slot velocities and the two acceleration models.

Slot velocities ``v_n = (q_{n+1} - q_n) / slot_s`` for n = 1..N-1 (positions ``q_1..q_N``), with
``v_0 = 0`` (the vehicle hovers at the start after take-off; a replan in flight passes the
vehicle's velocity instead, ``initial_velocity_ne_mps``) and, if ``end_at_rest``, ``v_N = 0``.
Per slot n >= 1 (n = 1..N-1, and n = N if ``end_at_rest``), ``a_n = (v_n - v_{n-1}) / slot_s`` and

- ``model = "accel"``:  ``|a_n| <= accel_max`` (the double integrator);
- ``model = "thrust"``: ``|a_n + k_drag ((v_n + v_{n-1}) / 2 - w)| <= accel_max`` with ``k_drag``
  the vehicle's linear drag (1/s) and ``w`` the steady wind (north, east) m/s: the specific force
  the rotors must produce against the air.

Both are one formula: the "accel" model is the "thrust" model with ``k_drag = 0`` (then the wind
drops out). ``accel_max = inf`` removes the rows: the paper's problem.

The wind envelope of a tilt-limited multirotor (``wind_envelope``): its thrust is at most
``g tan(tilt_max)`` horizontally, its frame's drag ``D(|v - w|)`` acts on the AIR-relative
velocity (``drag.DragLaw``), so its top air speed is ``V = D^-1(g tan(tilt_max))``
(ArduCopter SITL: 10.3 m/s at ANGLE_MAX 30 deg, 15.2 m/s at 45 deg). Along a unit direction
``u`` its top GROUND speed in the wind ``w`` is the largest ``s`` with ``|s u - w| <= V``::

    s(u) = u.w + sqrt(V^2 - |w|^2 + (u.w)^2)          (|w| < V)

least into the wind, ``V - |w|``. The "accel" model's plan keeps ``|v| <= min(vmax, f V - |w|)``
(``f = AIRSPEED_MARGIN``: an air speed with thrust left to correct) in every direction: the
air speed then never exceeds ``f V`` (nor the still-air plan's ``vmax``), so the drag never
takes more of the tilt than in still air at that speed. Its acceleration bound is at most what
the tilt leaves at a hover in that wind, ``g tan(tilt_max) - D(|w|)``. In still air both bounds
are the mission's own (``vmax <= f V`` and ``accel_max <= g tan(tilt_max)``). The "thrust" model
already carries the drag against the wind in its rows: only its wind is replaced.

Gusts (``gust_mps``, the spread of the wind samples the estimate averaged): the vehicle meets the
steady wind plus gusts of about that size, so the envelope is taken for a wind of
``|w| + GUST_MARGIN gust`` (the "accel" model), and the "thrust" model's bound is lowered by the
drag of the gust, ``k_drag GUST_MARGIN gust`` (its rows carry the steady wind only).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundstation.drag import G_MPS2, DragLaw

__all__ = [
    "AIRSPEED_MARGIN",
    "ARDUCOPTER_SITL_DRAG",
    "GUST_MARGIN",
    "MODELS",
    "WindEnvelope",
    "extended_positions_m",
    "ground_speed_limit_mps",
    "problem_in_wind",
    "slot_velocities_mps",
    "specific_force_mps2",
    "wind_envelope",
]

MODELS = ("accel", "thrust")


def extended_positions_m(
    q_m: NDArray, *, end_at_rest: bool, initial_step_m: tuple[float, float] = (0.0, 0.0)
) -> NDArray[np.float64]:
    """``[q_1 - s; q_1..q_N; (q_N)]``: the point one slot before the start (``s =
    initial_step_m = v_0 slot_s``; 0: the hover, ``v_0 = 0``) and, with ``end_at_rest``, the
    hover after the end (``v_N = 0``) as a repeated point."""
    q = np.asarray(q_m, dtype=float)
    parts = [q[:1] - np.asarray(initial_step_m, dtype=float), q]
    parts += [q[-1:]] if end_at_rest else []
    return np.vstack(parts)


def slot_velocities_mps(
    q_m: NDArray,
    slot_s: float,
    *,
    end_at_rest: bool,
    initial_velocity_ne_mps: tuple[float, float] = (0.0, 0.0),
) -> NDArray[np.float64]:
    """``v_0..v_{N-1}`` (and ``v_N`` with ``end_at_rest``), shape (N, 2) or (N + 1, 2), m/s;
    ``v_0 = initial_velocity_ne_mps`` (default at rest)."""
    step = tuple(slot_s * np.asarray(initial_velocity_ne_mps, dtype=float))
    ext = extended_positions_m(q_m, end_at_rest=end_at_rest, initial_step_m=step)
    return np.diff(ext, axis=0) / slot_s


def specific_force_mps2(
    q_m: NDArray,
    slot_s: float,
    *,
    end_at_rest: bool,
    drag_per_s: float = 0.0,
    wind_ne_mps: tuple[float, float] = (0.0, 0.0),
    initial_velocity_ne_mps: tuple[float, float] = (0.0, 0.0),
) -> NDArray[np.float64]:
    """Per slot n = 1..N-1 (..N with ``end_at_rest``): ``a_n + k ((v_n + v_{n-1}) / 2 - w)``,
    shape (N - 1, 2) or (N, 2) in m/s^2. With ``drag_per_s = 0`` it is ``a_n`` ("accel" model)."""
    v = slot_velocities_mps(
        q_m, slot_s, end_at_rest=end_at_rest, initial_velocity_ne_mps=initial_velocity_ne_mps
    )
    a = np.diff(v, axis=0) / slot_s
    if drag_per_s == 0.0:
        return a
    mean_v = 0.5 * (v[1:] + v[:-1])
    return a + drag_per_s * (mean_v - np.asarray(wind_ne_mps, dtype=float))


ARDUCOPTER_SITL_DRAG = DragLaw(linear_per_s=0.2498, quadratic_per_m=0.02910)
"""ArduCopter SITL's quad frame (ArduPilot master 2025-07): the law through its still-air top
speed 10.3 m/s at ANGLE_MAX 30 deg (g tan 30 = 5.66 m/s^2, ../shared/ardupilot-sitl/README.md
item 5) and its hover tilt in SIM_WIND_SPD 4 at 30 m (2.83 m/s there with SITL's square-law
profile below SIM_WIND_T_ALT 60 m): 0.94 m/s^2 at 2.83 m/s (measured, docs/control.md). It
gives 14.6 m/s at 45 deg where SITL flies 15.2 m/s (4 % low: conservative). SITL's frame has a
momentum (linear) and a quadratic drag term (libraries/SITL/SIM_Frame.cpp)."""

GUST_MARGIN = 2.0
"""How many of the samples' spreads (``gust_mps``) the plan keeps in hand against the gusts: a
gust along the worst direction stays within about two standard deviations of the samples."""

AIRSPEED_MARGIN = 0.9
"""The "accel" model's plan keeps the air speed below this fraction of the top air speed, so the
vehicle has thrust left to correct (the drag at 0.9 V takes ~85 % of the tilt)."""


@dataclass(frozen=True)
class WindEnvelope:
    """What the plan may ask in a wind: ground speed and acceleration bounds (isotropic), the
    top air speed they come from, and the wind (north, east) m/s."""

    vmax_mps: float
    accel_max_mps2: float
    airspeed_max_mps: float
    wind_ne_mps: tuple[float, float]


def ground_speed_limit_mps(direction_ne, wind_ne_mps, airspeed_max_mps: float) -> float:
    """The top ground speed along ``direction_ne`` (any non-zero vector) in the wind: the largest
    ``s >= 0`` with ``|s u - w| <= V`` (module docstring); 0 if even a hover needs more air speed."""
    u = np.asarray(direction_ne, dtype=float)
    u = u / float(np.hypot(*u))
    w = np.asarray(wind_ne_mps, dtype=float)
    uw, w2, v2 = float(u @ w), float(w @ w), float(airspeed_max_mps) ** 2
    disc = v2 - w2 + uw * uw
    if w2 >= v2 or disc < 0:
        return 0.0
    return max(0.0, uw + math.sqrt(disc))


def wind_envelope(
    *,
    vmax_mps: float,
    accel_max_mps2: float,
    wind_ne_mps,
    drag: DragLaw,
    tilt_max_rad: float,
    airspeed_margin: float = AIRSPEED_MARGIN,
    gust_mps: float = 0.0,
    gust_margin: float = GUST_MARGIN,
) -> WindEnvelope:
    """The "accel" model's bounds in the wind (module docstring): ``min(vmax, f V - W)`` and
    ``min(accel_max, g tan(tilt_max) - D(W))`` with ``W = |w| + gust_margin gust_mps``, never
    below 0."""
    tilt_accel = G_MPS2 * math.tan(tilt_max_rad)
    v_air = drag.top_airspeed_mps(tilt_max_rad)
    w = float(np.hypot(*np.asarray(wind_ne_mps, dtype=float))) + gust_margin * float(gust_mps)
    return WindEnvelope(
        vmax_mps=max(0.0, min(vmax_mps, airspeed_margin * v_air - w)),
        accel_max_mps2=max(0.0, min(accel_max_mps2, tilt_accel - drag.accel_mps2(w))),
        airspeed_max_mps=v_air,
        wind_ne_mps=(float(wind_ne_mps[0]), float(wind_ne_mps[1])),
    )


def problem_in_wind(
    problem,
    wind_ne_mps,
    envelope: WindEnvelope | None = None,
    *,
    gust_mps: float = 0.0,
    gust_margin: float = GUST_MARGIN,
):
    """``problem`` (a ``PlanProblem``) planned in the wind: its wind replaced (the "thrust"
    model's force rows use it) and, with an ``envelope`` ("accel" model), its speed and
    acceleration bounds lowered to the envelope's; without one, a "thrust" problem's bound
    lowered by the gust's drag ``drag_per_s gust_margin gust_mps``. Raises the problem's own
    ``PlanError`` (a ``TooShortError`` when the end is out of reach in that wind)."""
    w = (float(wind_ne_mps[0]), float(wind_ne_mps[1]))
    changes: dict = {"wind_ne_mps": w}
    if envelope is not None:
        changes["vmax_mps"] = min(problem.vmax_mps, envelope.vmax_mps)
        changes["accel_max_mps2"] = min(problem.accel_max_mps2, envelope.accel_max_mps2)
    elif problem.model == "thrust" and math.isfinite(problem.accel_max_mps2):
        gust_accel = problem.drag_per_s * gust_margin * float(gust_mps)
        changes["accel_max_mps2"] = problem.accel_max_mps2 - gust_accel
    return dataclasses.replace(problem, **changes)
