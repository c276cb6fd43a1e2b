"""Flight metrics, pure: the figures of summary.json, ONE definition used live and on replay.

The recording sink calls the per-slot and per-tick functions as the flight goes (for the live
plots); ``telemetry.replay.flight_metrics`` calls the same functions on the recorded series (for
summary.json). Both see the same numbers: the sink keeps its times as the recording stores them
(integer nanoseconds, ``telemetry.rerun_sink``), so there is no second computation to keep equal.

Frames: mission NED, horizontal ``[north, east]`` metres; times on the vehicle clock (s).
"""

from __future__ import annotations

import numpy as np

from . import secrecy
from .estimation.metrics import nees as _nees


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


def position_nees(err_ne_m, cov_ne_m2) -> np.ndarray:
    """2-D position NEES per row: ``err_ne_m`` (K, 2), ``cov_ne_m2`` (K, 3) = ``[P_nn, P_ne, P_ee]``.

    NaN where the error or the covariance is not finite or the covariance is not positive
    definite (``estimation.metrics.nees`` on the others).
    """
    e = np.asarray(err_ne_m, float).reshape(-1, 2)
    c3 = np.asarray(cov_ne_m2, float).reshape(-1, 3)
    out = np.full(len(e), np.nan)
    ok = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(c3), axis=1)
    ok &= (c3[:, 0] > 0) & (c3[:, 0] * c3[:, 2] - c3[:, 1] ** 2 > 0)
    if np.any(ok):
        out[ok] = _nees(e[ok], c3[ok][:, [0, 1, 1, 2]].reshape(-1, 2, 2))
    return out


def positions_at(t_query_s, t_s, p_ne_m) -> np.ndarray:
    """Linear interpolation of a sampled track ``(t_s, p_ne_m (K, 2))`` at ``t_query_s``; NaN outside it."""
    t = np.asarray(t_s, float)
    p = np.asarray(p_ne_m, float).reshape(-1, 2)
    tq = np.asarray(t_query_s, float)
    if len(t) == 0:
        return np.full((len(tq), 2), np.nan)
    return np.column_stack([np.interp(tq, t, p[:, i], left=np.nan, right=np.nan) for i in range(2)])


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


def flown_secrecy_per_slot_bps_hz(
    *, truth_t_s, truth_ne_m, slot_t_s, power_w, radio, scene, altitude_m
) -> np.ndarray:
    """Secrecy of each slot at the TRUE position (interpolated at the slot time), planned power.

    The relay cannot forward more than it receives: per slot ``max(min(R_ub, R_au) - R_ue, 0)``
    (``slot_secrecy_bps_hz``). NaN for a slot outside the recorded track (``truth_*`` is the
    track from the mission start on).
    """
    q = positions_at(slot_t_s, truth_t_s, truth_ne_m)
    return slot_secrecy_bps_hz(q, power_w, radio=radio, scene=scene, altitude_m=altitude_m)


def average_secrecy_bps_hz(per_slot_bps_hz) -> float:
    """The average over ALL slots, a slot of unknown (NaN) secrecy counting as 0; NaN if none known."""
    r = np.asarray(per_slot_bps_hz, float)
    known = np.isfinite(r)
    if not np.any(known):
        return float("nan")
    return float(np.sum(r[known]) / len(r))


def flown_secrecy_bps_hz(**kw) -> float:
    """Average of :func:`flown_secrecy_per_slot_bps_hz` (same keywords) over all the plan's slots."""
    return average_secrecy_bps_hz(flown_secrecy_per_slot_bps_hz(**kw))


def planned_secrecy_bps_hz(*, position_ne_m, power_w, radio, scene, altitude_m) -> float:
    """The same relay-limited average secrecy rate, at the planned positions."""
    return secrecy.avg_secrecy_bps_hz(
        np.asarray(position_ne_m, float),
        np.asarray(power_w, float),
        relay_limited=True,
        **_link_budget(radio, scene, altitude_m),
    )
