"""Synthetic plan-like trajectories for closed-loop tests and benchmarks (no planner needed).

``paper_like_plan`` mimics the shape of the paper's optimised plans (section 5): from the start
[500, 0] m fly to a hover point near Bob, hover, fly on to the end [100, 400] m just in time;
each leg with a minimum-jerk time law (zero velocity and acceleration at both ends). Positions
are returned at the planning slot times, exactly like a PLAN's ``time_s`` / ``position_m``.
"""

from __future__ import annotations

import numpy as np


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def paper_like_plan(
    *,
    duration_s: float = 60.0,
    slot_s: float = 0.5,
    start_m=(500.0, 0.0),
    hover_m=(200.0, 60.0),
    end_m=(100.0, 400.0),
    hover_fraction: float = 0.27,
) -> tuple[np.ndarray, np.ndarray]:
    """``(time_s (N,), position_m (N, 2))`` of a fly-hover-fly plan in [north, east] m.

    The two legs share the non-hover time in proportion to their lengths.
    """
    if not (duration_s > 0.0 and slot_s > 0.0 and 0.0 <= hover_fraction < 1.0):
        raise ValueError(
            f"paper_like_plan: got duration_s={duration_s!r}, slot_s={slot_s!r}, "
            f"hover_fraction={hover_fraction!r}; expected positive times and 0 <= fraction < 1"
        )
    start, hover, end = (np.asarray(x, dtype=float) for x in (start_m, hover_m, end_m))
    l1, l2 = np.linalg.norm(hover - start), np.linalg.norm(end - hover)
    moving = duration_s * (1.0 - hover_fraction)
    t1 = moving * l1 / (l1 + l2)
    t2 = t1 + duration_s * hover_fraction
    t = np.arange(0.0, duration_s + 0.5 * slot_s, slot_s)
    t = t[t <= duration_s + 1e-9]
    s1 = _min_jerk(t / t1)[:, None]
    s2 = _min_jerk((t - t2) / (duration_s - t2))[:, None]
    p = np.where(t[:, None] < t2, start + s1 * (hover - start), hover + s2 * (end - hover))
    return t, p
