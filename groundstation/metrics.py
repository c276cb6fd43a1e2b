"""Flight metrics, pure: the figures of summary.json, computed the same way live and on replay.

Frames: mission NED, horizontal ``[north, east]`` metres; times on the vehicle clock (s).
"""

from __future__ import annotations

import numpy as np

from . import secrecy


def tracking_rmse_m(truth_m, reference_m) -> float:
    """RMS horizontal distance between the true and reference positions at the same instants."""
    d = np.asarray(truth_m, float) - np.asarray(reference_m, float)
    ok = np.all(np.isfinite(d), axis=1)
    if not np.any(ok):
        return float("nan")
    return float(np.sqrt(np.mean(np.sum(d[ok] ** 2, axis=1))))


def tracking_mse_m2(truth_m, reference_m) -> float:
    """Mean squared horizontal tracking error (the paper's Fig. 5 MSE), m^2."""
    return tracking_rmse_m(truth_m, reference_m) ** 2


def positions_at(t_query_s, t_s, p_m) -> np.ndarray:
    """Linear interpolation of a sampled track ``(t_s, p_m (K, 2))`` at ``t_query_s``; NaN outside it."""
    t = np.asarray(t_s, float)
    p = np.asarray(p_m, float)
    tq = np.asarray(t_query_s, float)
    out = np.column_stack([np.interp(tq, t, p[:, i], left=np.nan, right=np.nan) for i in range(2)])
    return out


def flown_secrecy_bps_hz(
    *, truth_t_s, truth_m, slot_t_s, power_w, radio, scene, altitude_m
) -> float:
    """Average secrecy rate at the TRUE positions at the plan's slot times, with the planned power.

    The relay cannot forward more than it receives: per slot ``max(min(R_ub, R_au) - R_ue, 0)``.
    A slot whose true position is unknown (outside the recorded track) counts as 0.
    """
    q = positions_at(slot_t_s, truth_t_s, truth_m)
    known = np.all(np.isfinite(q), axis=1)
    if not np.any(known):
        return float("nan")
    rates = secrecy.rates_bps_hz(
        q[known],
        power_w=np.asarray(power_w, float)[known],
        bs_power_w=radio.bs_power_w,
        gamma0_per_w=secrecy.gamma0_per_w(radio.ref_gain_db, radio.noise_dbm),
        altitude_m=altitude_m,
        bs_m=scene.bs_m,
        bob_m=scene.bob_m,
        eve_m=scene.eve_m,
    )
    per_slot = secrecy.secrecy_per_slot_bps_hz(rates, relay_limited=True)
    return float(np.sum(per_slot) / len(q))


def planned_secrecy_bps_hz(*, position_m, power_w, radio, scene, altitude_m) -> float:
    """The same relay-limited average secrecy rate, at the planned positions."""
    return secrecy.avg_secrecy_bps_hz(
        np.asarray(position_m, float),
        np.asarray(power_w, float),
        bs_power_w=radio.bs_power_w,
        gamma0_per_w=secrecy.gamma0_per_w(radio.ref_gain_db, radio.noise_dbm),
        altitude_m=altitude_m,
        bs_m=scene.bs_m,
        bob_m=scene.bob_m,
        eve_m=scene.eve_m,
        relay_limited=True,
    )
