"""Secrecy rate per time slot along a flight, pure (no rerun): the recording's secrecy series.

Frames: mission NED, horizontal ``[north, east]`` metres; rates in bps/Hz, relay-limited
(``max(min(R_ub, R_au) - R_ue, 0)``, the definition of :mod:`groundstation.metrics`).
"""

from __future__ import annotations

import numpy as np

from .. import secrecy


def secrecy_per_slot_bps_hz(q_m, power_w, *, radio, scene, altitude_m: float) -> np.ndarray:
    """Relay-limited secrecy rate of each slot at positions ``q_m`` (N, 2) with power ``power_w`` (N,).

    ``radio`` and ``scene`` are the mission's sections (``ref_gain_db``, ``noise_dbm``,
    ``bs_power_w``; ``bs_m``, ``bob_m``, ``eve_m``); ``altitude_m`` the flight height (m).
    Rows of ``q_m`` that are not finite (unknown position) give NaN.
    """
    q = np.asarray(q_m, float).reshape(-1, 2)
    p = np.asarray(power_w, float).reshape(-1)
    if len(p) != len(q):
        raise ValueError(f"power_w: {len(p)} values for {len(q)} positions: expected one per slot")
    out = np.full(len(q), np.nan)
    known = np.all(np.isfinite(q), axis=1)
    if np.any(known):
        rates = secrecy.rates_bps_hz(
            q[known],
            power_w=p[known],
            bs_power_w=radio.bs_power_w,
            gamma0_per_w=secrecy.gamma0_per_w(radio.ref_gain_db, radio.noise_dbm),
            altitude_m=altitude_m,
            bs_m=scene.bs_m,
            bob_m=scene.bob_m,
            eve_m=scene.eve_m,
        )
        out[known] = secrecy.secrecy_per_slot_bps_hz(rates, relay_limited=True)
    return out


def covariance_ellipse_ne(p_ne_m, cov_ne_m2, *, n_sigma: float = 2.0, n_points: int = 33):
    """Closed ``n_sigma`` ellipse of a 2x2 horizontal covariance (m^2) around ``p_ne_m``, (n_points, 2).

    None when the covariance is not finite or not positive definite.
    """
    c = np.asarray(cov_ne_m2, float)
    if c.shape != (2, 2) or not np.all(np.isfinite(c)):
        return None
    w, v = np.linalg.eigh(0.5 * (c + c.T))
    if w[0] <= 0:
        return None
    a = np.linspace(0.0, 2 * np.pi, n_points)
    unit = np.column_stack([np.cos(a), np.sin(a)])
    return np.asarray(p_ne_m, float)[:2] + n_sigma * (unit * np.sqrt(w)) @ v.T
