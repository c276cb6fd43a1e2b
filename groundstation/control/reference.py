"""Reference trajectory for the tracking MPC, sampled at the control period.

Frame: the paper's planar frame ``[north, east]`` in metres (local NED origin); times in s.
``v_mps[k]`` is the velocity over ``(t_k, t_k + dt]``, i.e. the one that carries ``p_m[k]`` to
``p_m[k + 1]`` in one control period (the paper's ``v_n``, eq. 7); it is 0 at the last sample,
where the vehicle holds the end point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

_INTERPOLATIONS = ("linear", "pchip", "slot_average")


def _as_array(name: str, value, shape_tail: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail or arr.shape[0] < 1:
        expected = "(K,)" if not shape_tail else f"(K, {', '.join(map(str, shape_tail))})"
        raise ValueError(f"{name}: got shape {arr.shape}, expected {expected} with K >= 1")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: got non-finite values, expected finite numbers")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, kw_only=True)
class Reference:
    """Sampled reference: ``t_s`` (K,) uniformly spaced, ``p_m`` (K, 2), ``v_mps`` (K, 2).

    Arrays are copied and made read-only at construction.
    """

    t_s: np.ndarray
    p_m: np.ndarray
    v_mps: np.ndarray

    def __post_init__(self) -> None:
        t = _as_array("t_s", self.t_s, ())
        p = _as_array("p_m", self.p_m, (2,))
        v = _as_array("v_mps", self.v_mps, (2,))
        if p.shape[0] != t.shape[0] or v.shape[0] != t.shape[0]:
            raise ValueError(
                f"p_m/v_mps: got {p.shape[0]} and {v.shape[0]} rows, expected {t.shape[0]} "
                "(one per t_s sample)"
            )
        if t.shape[0] > 1:
            steps = np.diff(t)
            if np.any(steps <= 0.0) or not np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12):
                raise ValueError(
                    f"t_s: got steps from {steps.min()} to {steps.max()} s, expected uniformly "
                    "spaced, strictly increasing times"
                )
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "p_m", p)
        object.__setattr__(self, "v_mps", v)
        # ground_window's rows [p_j; g_j] for every sample, made once (a window is then one take)
        last = t.shape[0] - 1
        g = 0.5 * (v[np.maximum(np.arange(last + 1) - 1, 0)] + v)
        if last > 0:
            g[last] = v[last]  # the held end point: 0 for a resampled plan
        ground = np.hstack([p, g])
        ground.setflags(write=False)
        object.__setattr__(self, "_ground_rows", ground)

    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.t_s.shape[0])

    def sample_index(self, t_s: float) -> int:
        """Index of the sample nearest to time ``t_s`` (s), clamped to [0, K - 1]."""
        if self.n_samples == 1:
            return 0
        dt = (self.t_s[-1] - self.t_s[0]) / (self.n_samples - 1)
        k = int(np.floor((t_s - self.t_s[0]) / dt + 0.5))
        return min(max(k, 0), self.n_samples - 1)

    def window(self, k: int, n: int) -> np.ndarray:
        """Reference STATES ``q_hat_ref`` (n + 1, 4) for samples k..k+n, eq. (30).

        Row i is ``[p_{k+i}; v_{k+i-1}]``: the reference in the state convention of eq. (12),
        where the velocity part of ``q_hat_n`` is the previous command ``v_{n-1}``. Past the
        last sample both are held (end point, velocity of the last sample, 0 for a resampled
        plan). For k = i = 0 the velocity part is ``v_0``; it only enters the constant G.
        """
        if k < 0 or n < 0:
            raise ValueError(f"window: got k={k!r}, n={n!r}, expected both >= 0")
        last = self.n_samples - 1
        idx_p = np.minimum(np.arange(k, k + n + 1), last)
        idx_v = np.clip(np.arange(k - 1, k + n), 0, last)
        return np.hstack([self.p_m[idx_p], self.v_mps[idx_v]])

    def ground_window(self, k: int, n: int) -> np.ndarray:
        """Reference (n + 1, 4) for samples k..k+n in the lag model's convention (beyond the
        paper): row i is ``[p_{k+i}; g_{k+i}]`` with ``g_j = (v_{j-1} + v_j) / 2`` the ground
        velocity AT sample j (central difference; ``g_0 = v_0``); at and past the last sample the
        held point's ``v_last`` (0 for a resampled plan)."""
        if k < 0 or n < 0:
            raise ValueError(f"ground_window: got k={k!r}, n={n!r}, expected both >= 0")
        return self._ground_rows[np.minimum(np.arange(k, k + n + 1), self.n_samples - 1)]


def _slot_average(t_plan: np.ndarray, p_plan: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The plan's piecewise-linear path averaged over one slot h centred on each time:
    ``p(t) = (1/h) int_{t-h/2}^{t+h/2} q_lin(s) ds``, with the vehicle at rest at the start
    before ``t_1`` and at the end after ``t_N`` (both held). Its velocity is the slot
    velocities ``v_n`` averaged over one slot: continuous, piecewise linear, equal to ``v_n``
    at the slot midpoints; its acceleration is the plan's own ``a_n = (v_n - v_{n-1}) / h`` on
    ``[t_n - h/2, t_n + h/2]`` (with ``v_0 = 0`` and ``v_N = 0``). It passes within
    ``h^2 |a_n| / 8`` of each slot point."""
    h = float(t_plan[1] - t_plan[0])
    tau = np.concatenate([[t_plan[0] - h], t_plan, [t_plan[-1] + h]])
    q = np.vstack([p_plan[:1], p_plan, p_plan[-1:]])
    dtau = np.diff(tau)[:, None]
    cum = np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * (q[1:] + q[:-1]) * dtau, axis=0)])

    def integral(x: np.ndarray) -> np.ndarray:  # int_{tau_0}^{x} q_lin (held beyond the knots)
        xc = np.clip(x, tau[0], tau[-1])
        j = np.clip(np.searchsorted(tau, xc, side="right") - 1, 0, len(tau) - 2)
        s = (xc - tau[j])[:, None]
        slope = (q[j + 1] - q[j]) / dtau[j]
        inside = cum[j] + q[j] * s + 0.5 * slope * s * s
        return inside + (x - xc)[:, None] * np.where((x > tau[-1])[:, None], q[-1], q[0])

    return (integral(t + h / 2) - integral(t - h / 2)) / h


def resample_plan(time_s, position_m, dt_s: float, *, interpolation: str = "linear") -> Reference:
    """Resample a plan (positions at slot times) at the control period ``dt_s``.

    ``time_s`` (M,) strictly increasing, ``position_m`` (M, 2) in [north, east] m. Samples are
    ``t_k = time_s[0] + k dt_s`` for k = 0..K-1, the first at or after the plan's end being the
    last; positions between slots are interpolated (``"linear"``: the paper's constant velocity
    per slot; ``"pchip"``: shape-preserving cubic per axis, continuous velocity) and held at the
    end point after it. Velocities are ``(p_{k+1} - p_k) / dt_s``, 0 at the last sample.

    ``"slot_average"`` (for plans within the vehicle's limits; uniform slots): the
    path averaged over one slot (``_slot_average``), whose acceleration between samples is a
    mean of the plan's own accelerations ``a_n``, so it never exceeds the plan's bound (linear
    interpolation jumps the velocity at every slot, pchip overshoots it near a hover). The
    samples run half a slot past the plan's end, where it reaches the end point at rest.
    """
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s: got {dt_s!r}, expected a finite positive control period in s")
    if interpolation not in _INTERPOLATIONS:
        raise ValueError(f"interpolation: got {interpolation!r}, expected one of {_INTERPOLATIONS}")
    t_plan = _as_array("time_s", time_s, ())
    p_plan = _as_array("position_m", position_m, (2,))
    if p_plan.shape[0] != t_plan.shape[0]:
        raise ValueError(
            f"position_m: got {p_plan.shape[0]} rows, expected {t_plan.shape[0]} (one per time_s)"
        )
    if np.any(np.diff(t_plan) <= 0.0):
        raise ValueError("time_s: got non-increasing times, expected strictly increasing")
    smooth = interpolation == "slot_average" and t_plan.shape[0] >= 2
    if smooth:
        steps = np.diff(t_plan)
        if not np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12):
            raise ValueError("time_s: got uneven slots, expected uniform ones for slot_average")
    span = t_plan[-1] - t_plan[0] + (0.5 * (t_plan[1] - t_plan[0]) if smooth else 0.0)
    n_steps = int(np.ceil(span / dt_s - 1e-9)) if span > 0.0 else 0
    t = t_plan[0] + dt_s * np.arange(n_steps + 1)
    t_clamped = np.minimum(t, t_plan[0] + span)
    if smooth:
        p = _slot_average(t_plan, p_plan, t_clamped)
    elif interpolation == "pchip" and t_plan.shape[0] >= 2:
        p = PchipInterpolator(t_plan, p_plan, axis=0, extrapolate=False)(t_clamped)
    else:
        p = np.column_stack([np.interp(t_clamped, t_plan, p_plan[:, i]) for i in range(2)])
    p[-1] = p_plan[-1]
    v = np.zeros_like(p)
    v[:-1] = np.diff(p, axis=0) / dt_s
    return Reference(t_s=t, p_m=p, v_mps=v)
