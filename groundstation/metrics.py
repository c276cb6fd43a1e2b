"""Flight metrics, pure: the figures of summary.json, ONE definition used live and on replay.

The recording sink calls the per-slot and per-tick functions as the flight goes (for the live
plots). ``flight_figures``, ``timing_figures`` and ``link_figures`` make summary.json's figures
of a ``FlightSeries``: the fly command's from the flight's in-memory records
(``flight.records``), ``telemetry.replay.flight_metrics``'s from the recorded series. All see the
same numbers: times are kept as the recording stores them (integer nanoseconds), so there is no
second computation to keep equal.

Frames: mission NED, horizontal ``[north, east]`` metres; times on the vehicle clock (s).
"""

from __future__ import annotations

from dataclasses import dataclass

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


def _link_budget(radio, scene, altitude_m: float, worst_case: bool = False) -> dict:
    """The secrecy functions' radio and geometry arguments from the mission's sections: every
    eavesdropper (``scene.eve``) at its centre, or with ``worst_case`` at its disc's worst point
    (one known Eve: the paper's rates to the bit)."""
    discs = getattr(scene, "eve", ()) or ()
    eves = [(d.position_m, d.radius_m if worst_case else 0.0) for d in discs]
    return {
        "bs_power_w": radio.bs_power_w,
        "gamma0_per_w": secrecy.gamma0_per_w(radio.ref_gain_db, radio.noise_dbm),
        "altitude_m": altitude_m,
        "bs_m": scene.bs_m,
        "bob_m": scene.bob_m,
        "eves": eves or [(scene.eve_m, 0.0)],
    }


def slot_secrecy_bps_hz(
    q_ne_m, power_w, *, radio, scene, altitude_m: float, worst_case: bool = False
) -> np.ndarray:
    """Relay-limited secrecy rate of each slot, ``max(min(R_ub, R_au) - R_ue, 0)`` [bps/Hz].

    ``q_ne_m`` (N, 2) positions, ``power_w`` (N,) the UAV power; ``radio`` and ``scene`` are the
    mission's sections, ``altitude_m`` the flight height. Rows of ``q_ne_m`` that are not finite
    (unknown position) give NaN. ``R_ue`` is the worst eavesdropper's at its centre, or with
    ``worst_case`` at the worst point of its disc (``secrecy.worst_case_rates_bps_hz``).
    """
    q = np.asarray(q_ne_m, float).reshape(-1, 2)
    p = np.asarray(power_w, float).reshape(-1)
    if len(p) != len(q):
        raise ValueError(f"power_w: {len(p)} values for {len(q)} positions: expected one per slot")
    out = np.full(len(q), np.nan)
    known = np.all(np.isfinite(q), axis=1)
    if np.any(known):
        rates = secrecy.worst_case_rates_bps_hz(
            q[known], power_w=p[known], **_link_budget(radio, scene, altitude_m, worst_case)
        )
        out[known] = secrecy.secrecy_per_slot_bps_hz(rates, relay_limited=True)
    return out


def flown_secrecy_per_slot_bps_hz(
    *, truth_t_s, truth_ne_m, slot_t_s, power_w, radio, scene, altitude_m, worst_case=False
) -> np.ndarray:
    """Secrecy of each slot at the TRUE position (interpolated at the slot time), planned power.

    The relay cannot forward more than it receives: per slot ``max(min(R_ub, R_au) - R_ue, 0)``
    (``slot_secrecy_bps_hz``). NaN for a slot outside the recorded track (``truth_*`` is the
    track from the mission start on).
    """
    q = positions_at(slot_t_s, truth_t_s, truth_ne_m)
    return slot_secrecy_bps_hz(
        q, power_w, radio=radio, scene=scene, altitude_m=altitude_m, worst_case=worst_case
    )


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


def planned_secrecy_bps_hz(
    *, position_ne_m, power_w, radio, scene, altitude_m, worst_case: bool = False
) -> float:
    """The same relay-limited average secrecy rate, at the planned positions."""
    return secrecy.avg_worst_case_secrecy_bps_hz(
        np.asarray(position_ne_m, float),
        np.asarray(power_w, float),
        relay_limited=True,
        **_link_budget(radio, scene, altitude_m, worst_case),
    )


# ------------------------------------------------------------------------------ a flight's figures
@dataclass(frozen=True, kw_only=True)
class FlightSeries:
    """What a flight's figures are computed from, as the recording stores it (times on the vehicle
    clock rounded to integer nanoseconds): from the loop's records live, from the recording on
    replay (``telemetry.replay``). One row per control tick for the ``tick_*`` arrays."""

    tick_t_s: np.ndarray  # (K,)
    tick_wall_s: np.ndarray  # (K,) the loop's wall clock at each tick
    in_mission: np.ndarray  # (K,) bool
    truth_ne_m: np.ndarray  # (K, 2) NaN where unknown
    reference_ne_m: np.ndarray  # (K, 2)
    estimate_ne_m: np.ndarray  # (K, 2) NaN where none
    covariance_ne_m2: np.ndarray | None  # (K, 3) [P_nn, P_ne, P_ee], NaN rows where none
    t0_s: float  # mission start (NaN if it never started)
    track_t_s: np.ndarray  # (N,) the true track (SIM_STATE), the whole flight
    track_ne_m: np.ndarray  # (N, 2)
    plan_t_s: np.ndarray  # (M,) slot times from the mission start
    plan_ne_m: np.ndarray  # (M, 2) the plan flown (replans spliced in)
    plan_power_w: np.ndarray  # (M,)
    telemetry_age_s: np.ndarray  # (J,) vehicle time from each position's stamp to its arrival


def flight_figures(s: FlightSeries, *, radio, scene, altitude_m: float) -> dict:
    """The tracking, estimation and secrecy figures of summary.json.

    Tracking over the mission's ticks (all ticks if none is in the mission): true vs reference
    position; the estimate vs the truth (``estimate_rmse_m``); with a covariance also
    ``ekf_rmse_m`` and the mean 2-D position NEES over the ticks where it is defined (NaN
    otherwise); planned and flown average secrecy (bps/Hz, flown on the true track from the
    mission start on); the telemetry age's median and 99th percentile (s).
    """
    in_mission = np.asarray(s.in_mission, bool)
    sel = in_mission if np.any(in_mission) else np.ones(len(in_mission), bool)
    truth, ref, est = s.truth_ne_m[sel], s.reference_ne_m[sel], s.estimate_ne_m[sel]
    ekf_rmse = ekf_nees = float("nan")
    if s.covariance_ne_m2 is not None:
        nees = position_nees(est - truth, s.covariance_ne_m2[sel])
        ok = np.isfinite(nees)
        if np.any(ok):
            ekf_rmse = tracking_rmse_m(est[ok], truth[ok])
            ekf_nees = float(np.mean(nees[ok]))
    kw = {"radio": radio, "scene": scene, "altitude_m": altitude_m}
    planned, flown = _secrecy_figures(s, **kw)
    worst_planned, worst_flown = _secrecy_figures(s, **kw, worst_case=True)
    age = s.telemetry_age_s[np.isfinite(s.telemetry_age_s)]
    figures = {
        "tracking_rmse_m": tracking_rmse_m(truth, ref),
        "tracking_mse_m2": tracking_mse_m2(truth, ref),
        "estimate_rmse_m": tracking_rmse_m(est, truth),
        "ekf_rmse_m": ekf_rmse,
        "ekf_nees_mean": ekf_nees,
        "avg_secrecy_planned_bps_hz": planned,
        "avg_secrecy_flown_bps_hz": flown,
        # every eavesdropper at the worst point of its disc (equal when every radius is 0)
        "avg_secrecy_worst_case_planned_bps_hz": worst_planned,
        "avg_secrecy_worst_case_flown_bps_hz": worst_flown,
        "mission_start_sim_s": float(s.t0_s) if np.isfinite(s.t0_s) else None,
        "mission_ticks": int(np.sum(in_mission)),
        "setpoints_sent": len(in_mission),
        "telemetry_age_median_s": float(np.median(age)) if len(age) else float("nan"),
        "telemetry_age_p99_s": float(np.quantile(age, 0.99)) if len(age) else float("nan"),
    }
    return with_reasons(figures, _why_unavailable(s, sel))


# ------------------------------------------------------------------------------ unavailable figures
_NO_TRUTH = "no true position (SIM_STATE / SIMSTATE) received during the mission"


def _why_unavailable(s: FlightSeries, sel) -> dict[str, str]:
    """Why each figure that may be undefined would be, from the series alone (so that the
    summary and a replay give the same reason)."""
    truth = s.truth_ne_m[sel]
    has_truth = bool(np.any(np.all(np.isfinite(truth), axis=1)))
    est_ok = bool(np.any(np.all(np.isfinite(s.estimate_ne_m[sel]), axis=1)))
    ekf = (
        _NO_TRUTH
        if not has_truth
        else "the estimator gives no covariance"
        if s.covariance_ne_m2 is None
        else "no tick with a finite estimate, covariance and truth"
    )
    if not np.isfinite(s.t0_s):
        flown = "the mission did not start"
    elif np.sum(s.track_t_s >= s.t0_s) <= 1:
        flown = "no true track (SIM_STATE / SIMSTATE) after the mission start"
    else:
        flown = "no slot of the plan within the true track"
    no_tick = "no control tick"
    return {
        "tracking_rmse_m": _NO_TRUTH if len(truth) else no_tick,
        "tracking_mse_m2": _NO_TRUTH if len(truth) else no_tick,
        "estimate_rmse_m": _NO_TRUTH
        if not has_truth
        else "no estimate during the mission"
        if not est_ok
        else "no tick with both an estimate and the truth",
        "ekf_rmse_m": ekf,
        "ekf_nees_mean": ekf,
        "avg_secrecy_flown_bps_hz": flown,
        "avg_secrecy_worst_case_flown_bps_hz": flown,
        "telemetry_age_median_s": "no GLOBAL_POSITION_INT received",
        "telemetry_age_p99_s": "no GLOBAL_POSITION_INT received",
    }


def with_reasons(figures: dict, why: dict[str, str]) -> dict:
    """``figures`` with every non-finite number as None and, beside it, ``<name>_unavailable``:
    the reason (summary.json never says NaN)."""
    out = {}
    for k, v in figures.items():
        if isinstance(v, float) and not np.isfinite(v):
            out[k] = None
            out[f"{k}_unavailable"] = why.get(k, "not computable from this flight's records")
        else:
            out[k] = v
    return out


def _secrecy_figures(
    s: FlightSeries, *, radio, scene, altitude_m: float, worst_case: bool = False
) -> tuple[float, float]:
    """Planned and flown average secrecy (bps/Hz; flown on the true track from the mission start
    on, NaN without one); ``worst_case``: against every eavesdropper at the worst point of its
    disc (``scene.eve``)."""
    kw = {"radio": radio, "scene": scene, "altitude_m": altitude_m, "worst_case": worst_case}
    flown = float("nan")
    if np.isfinite(s.t0_s):
        after = s.track_t_s >= s.t0_s
        if np.sum(after) > 1:
            flown = flown_secrecy_bps_hz(
                truth_t_s=s.track_t_s[after],
                truth_ne_m=s.track_ne_m[after],
                slot_t_s=s.t0_s + s.plan_t_s,
                power_w=s.plan_power_w,
                **kw,
            )
    planned = planned_secrecy_bps_hz(position_ne_m=s.plan_ne_m, power_w=s.plan_power_w, **kw)
    return planned, flown


def rounded(x, nd: int):
    """``x`` to ``nd`` decimals; None for None and non-finite values (never NaN in a summary)."""
    return None if x is None or not np.isfinite(x) else round(float(x), nd)


@dataclass(frozen=True, kw_only=True)
class FlightOutcome:
    """How the flight ended, as the loop and the recording sink saw it."""

    status: str
    reason: str
    wall_s: float
    sim_s: float  # vehicle time from the first message heard to the end
    sink_cost_s: float  # wall time spent recording, all of the flight
    sink_loop_cost_s: float  # ... from the first control tick to the last


def timing_figures(tick_t_s, tick_wall_s, outcome: FlightOutcome | None) -> dict:
    """The loop's pace (wall and vehicle seconds of its ticks, the tick period's median and 99th
    percentile) and, with the outcome, the flight's and the recording's own cost."""
    wall = np.asarray(tick_wall_s, float)
    t = np.asarray(tick_t_s, float)
    loop_wall = float(wall[-1] - wall[0]) if len(wall) > 1 else float("nan")
    loop_sim = float(t[-1] - t[0]) if len(t) > 1 else float("nan")
    period = np.diff(wall)
    out = {
        "loop_wall_s": rounded(loop_wall, 6),
        "loop_sim_s": rounded(loop_sim, 6),
        "loop_period_median_ms": rounded(float(np.median(period)) * 1e3, 6)
        if len(period)
        else None,
        "loop_period_p99_ms": rounded(float(np.quantile(period, 0.99)) * 1e3, 6)
        if len(period)
        else None,
        "recording_complete": outcome is not None,
    }
    if outcome is None:
        return out
    o = outcome
    out.update(
        {
            "status": o.status,
            "reason": o.reason,
            "wall_s": rounded(o.wall_s, 3),
            "sim_s": rounded(o.sim_s, 3),
            "speedup": round(o.sim_s / o.wall_s, 2) if o.wall_s > 0 else None,
            "recording_cost_s": rounded(o.sink_cost_s, 6),
            "recording_cost_fraction": rounded(o.sink_cost_s / o.wall_s, 6)
            if o.wall_s > 0
            else None,
            "recording_loop_cost_fraction": rounded(o.sink_loop_cost_s / loop_wall, 6)
            if loop_wall > 0
            else None,
        }
    )
    return out


def link_figures(*, received: int, sent: int, lost: int, by_type: dict, span_s: float) -> dict:
    """The link's counters, its loss ratio and each message type's rate over ``span_s`` of
    vehicle time."""
    ok = bool(span_s) and np.isfinite(span_s) and span_s > 0
    return {
        "telemetry_received": received,
        "link_sent": sent,
        "link_lost": lost,
        "link_loss_ratio": (lost / (received + lost)) if received + lost else 0.0,
        "received_by_type": dict(sorted(by_type.items())),
        "link_rate_hz_by_type": {
            k: (round(v / span_s, 3) if ok else None) for k, v in sorted(by_type.items())
        },
    }
