"""The vehicle's limits on a plan: slot velocities and the two acceleration models (issue 10).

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
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["MODELS", "extended_positions_m", "slot_velocities_mps", "specific_force_mps2"]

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
