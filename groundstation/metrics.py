"""Flight metrics, pure: the figures of summary.json, computed the same way live and on replay.

Frames: mission NED, horizontal ``[north, east]`` metres; times on the vehicle clock (s).
"""

from __future__ import annotations

import numpy as np

from . import secrecy


def tracking_rmse_m(truth_ne_m, reference_ne_m) -> float:
    """RMS horizontal distance between the true and reference positions at the same instants."""
    d = np.asarray(truth_ne_m, float) - np.asarray(reference_ne_m, float)
    ok = np.all(np.isfinite(d), axis=1)
    if not np.any(ok):
        return float("nan")
    return float(np.sqrt(np.mean(np.sum(d[ok] ** 2, axis=1))))


def tracking_mse_m2(truth_ne_m, reference_ne_m) -> float:
    """Mean squared horizontal tracking error (the paper's Fig. 5 MSE), m^2."""
    return tracking_rmse_m(truth_ne_m, reference_ne_m) ** 2


def positions_at(t_query_s, t_s, p_ne_m) -> np.ndarray:
    """Linear interpolation of a sampled track ``(t_s, p_ne_m (K, 2))`` at ``t_query_s``; NaN outside it."""
    t = np.asarray(t_s, float)
    p = np.asarray(p_ne_m, float)
    tq = np.asarray(t_query_s, float)
    out = np.column_stack([np.interp(tq, t, p[:, i], left=np.nan, right=np.nan) for i in range(2)])
    return out


def _link_budget(radio, scene, altitude_m: float) -> dict:
    """The secrecy functions' radio and geometry arguments from the mission's sections."""
    return {
        "bs_power_w": radio.bs_power_w,
        "gamma0_per_w": secrecy.gamma0_per_w(radio.ref_gain_db, radio.noise_dbm),
        "altitude_m": altitude_m,
        "bs_m": scene.bs_m,
        "bob_m": scene.bob_m,
        "eve_m": scene.eve_m,
    }


def slot_secrecy_bps_hz(q_ne_m, power_w, *, radio, scene, altitude_m: float) -> np.ndarray:
    """Relay-limited secrecy rate of each slot, ``max(min(R_ub, R_au) - R_ue, 0)`` [bps/Hz].

    ``q_ne_m`` (N, 2) positions, ``power_w`` (N,) the UAV power; ``radio`` and ``scene`` are the
    mission's sections, ``altitude_m`` the flight height. Rows of ``q_ne_m`` that are not finite
    (unknown position) give NaN.
    """
    q = np.asarray(q_ne_m, float).reshape(-1, 2)
    p = np.asarray(power_w, float).reshape(-1)
    if len(p) != len(q):
        raise ValueError(f"power_w: {len(p)} values for {len(q)} positions: expected one per slot")
    out = np.full(len(q), np.nan)
    known = np.all(np.isfinite(q), axis=1)
    if np.any(known):
        rates = secrecy.rates_bps_hz(
            q[known], power_w=p[known], **_link_budget(radio, scene, altitude_m)
        )
        out[known] = secrecy.secrecy_per_slot_bps_hz(rates, relay_limited=True)
    return out


def flown_secrecy_bps_hz(
    *, truth_t_s, truth_m, slot_t_s, power_w, radio, scene, altitude_m
) -> float:
    """Average secrecy rate at the TRUE positions at the plan's slot times, with the planned power.

    The relay cannot forward more than it receives: per slot ``max(min(R_ub, R_au) - R_ue, 0)``
    (``slot_secrecy_bps_hz``). A slot whose true position is unknown (outside the recorded
    track) counts as 0.
    """
    q = positions_at(slot_t_s, truth_t_s, truth_m)
    per_slot = slot_secrecy_bps_hz(q, power_w, radio=radio, scene=scene, altitude_m=altitude_m)
    known = np.isfinite(per_slot)
    if not np.any(known):
        return float("nan")
    return float(np.sum(per_slot[known]) / len(q))


def planned_secrecy_bps_hz(*, position_m, power_w, radio, scene, altitude_m) -> float:
    """The same relay-limited average secrecy rate, at the planned positions."""
    return secrecy.avg_secrecy_bps_hz(
        np.asarray(position_m, float),
        np.asarray(power_w, float),
        relay_limited=True,
        **_link_budget(radio, scene, altitude_m),
    )
