"""Monte-Carlo harness: the simulator's pure cores as truth, the DriftEkf fed like the flight loop.

Truth: sim_vehicle.dynamics (velocity loop, drag, clipping), sim_vehicle.wind (steady wind drawn
from the filter's prior + MIL-F-8785C Dryden turbulence), sim_vehicle.sensors (5 Hz GPS with lag:
fixes reach the filter AFTER the 10 Hz commands that followed them, so every fix is inserted out
of sequence). Fixes go over the wire's geodetic form (pymap3d), velocity horizontal as in
GPS_RAW_INT. Commands are open loop (a fixed pattern), so truth does not depend on the filter and
one simulation serves several filter configurations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from groundstation.estimation import DriftEkf, EkfConfig
from sim_vehicle.dynamics import DynamicsParams, VehicleState, step
from sim_vehicle.geo import (
    PAPER_ORIGIN_ALT_AMSL_M,
    PAPER_ORIGIN_LAT_DEG,
    PAPER_ORIGIN_LON_DEG,
    Home,
)
from sim_vehicle.sensors import GpsParams, GpsSensor
from sim_vehicle.wind import CombinedWind, DrydenTurbulence, SteadyWind, dryden_low_altitude

HOME = Home(
    lat_deg=PAPER_ORIGIN_LAT_DEG, lon_deg=PAPER_ORIGIN_LON_DEG, alt_amsl_m=PAPER_ORIGIN_ALT_AMSL_M
)


def sinus_commands(t_s: float) -> np.ndarray:
    """Smooth, MPC-like horizontal velocity commands (m/s, NED)."""
    return np.array(
        [
            3.0 * math.sin(2.0 * math.pi * t_s / 30.0),
            2.5 * math.sin(2.0 * math.pi * t_s / 20.0 + 1.0),
        ]
    )


@dataclass(frozen=True, kw_only=True)
class Scenario:
    duration_s: float = 40.0
    physics_dt_s: float = 0.01
    command_period_s: float = 0.1
    alt_m: float = 30.0
    sigma_w_mps: float = 0.5  # Dryden vertical intensity 0.1 W20 (horizontal ~1.7x at 30 m)
    steady_wind_sigma_mps: float = 3.0  # per axis, drawn per run (the filter's prior)
    steady_wind_ne_mps: tuple[float, float] | None = None  # fixed instead of drawn
    gps: GpsParams = field(default_factory=GpsParams)
    dynamics: DynamicsParams = field(default_factory=DynamicsParams)
    commands: Callable[[float], np.ndarray] = sinus_commands


def config_for(sc: Scenario, **overrides) -> EkfConfig:
    """The EKF config derived from the scenario's physical quantities (nothing tuned)."""
    turbulence = {}
    if sc.sigma_w_mps > 0.0:  # else the filter keeps its default (light) turbulence
        scales = dryden_low_altitude(sc.alt_m, sc.sigma_w_mps)
        turbulence = dict(
            turbulence_sigma_mps=scales.sigma_u_mps, turbulence_length_scale_m=scales.l_u_m
        )
    base = EkfConfig(
        velocity_gain_per_s=sc.dynamics.velocity_gain_per_s,
        drag_per_s=sc.dynamics.drag_per_s,
        accel_max_mps2=sc.dynamics.accel_xy_max_mps2,
        wind_prior_sigma_mps=sc.steady_wind_sigma_mps,
        gps_horizontal_sigma_m=sc.gps.pos_sigma_h_m,
        gps_vertical_sigma_m=sc.gps.pos_sigma_v_m,
        gps_velocity_sigma_mps=sc.gps.vel_sigma_h_mps,
        **turbulence,
    )
    return replace(base, **overrides)


@dataclass(frozen=True)
class Record:
    """One simulated flight: the filter's inputs in delivery order, and truth at fix times."""

    events: list  # (t_deliver_s, "cmd", t_s, v_cmd) or (t_deliver_s, "fix", t_s, lat, lon, alt, v2)
    truth_t_s: np.ndarray  # (K,) fix sample times
    truth_p_ne_m: np.ndarray  # (K, 2)
    truth_v_ne_mps: np.ndarray  # (K, 2)
    truth_drift_ne_mps: np.ndarray  # (K, 2) g (w - v_cmd)
    truth_wind_ne_mps: np.ndarray  # (K, 2)
    gps_p_ne_m: np.ndarray  # (K, 2) the raw fixes, for comparison


def simulate(seed: int, sc: Scenario) -> Record:
    rng = np.random.default_rng(seed)
    if sc.steady_wind_ne_mps is None:
        w_ne = rng.normal(0.0, sc.steady_wind_sigma_mps, 2)
    else:
        w_ne = np.asarray(sc.steady_wind_ne_mps, float)
    speed = float(math.hypot(*w_ne))
    from_deg = math.degrees(math.atan2(-w_ne[1], -w_ne[0])) if speed > 0 else 0.0
    steady = SteadyWind(speed_mps=speed, from_deg=from_deg)
    turb = None
    if sc.sigma_w_mps > 0.0:
        turb = DrydenTurbulence(
            sigma_w_mps=sc.sigma_w_mps,
            rng=np.random.default_rng(seed + 10_000),
            mean_from_deg=from_deg,
        )
    wind = CombinedWind(steady=steady, turbulence=turb)
    gps = GpsSensor(sc.gps, np.random.default_rng(seed + 20_000))
    g = sc.dynamics.drag_per_s / (sc.dynamics.velocity_gain_per_s + sc.dynamics.drag_per_s)
    state = VehicleState(p_ned_m=np.array([0.0, 0.0, -sc.alt_m]), landed=False)
    n_steps = int(round(sc.duration_s / sc.physics_dt_s))
    cmd_every = int(round(sc.command_period_s / sc.physics_dt_s))
    events, tt, tp, tv, td, tw, gp = [], [], [], [], [], [], []
    v_cmd = np.zeros(2)
    for k in range(n_steps + 1):
        t = k * sc.physics_dt_s
        if k % cmd_every == 0:
            v_cmd = np.asarray(sc.commands(t), float)
            events.append((t, "cmd", t, v_cmd.copy()))
        w = wind.sample(t, state.p_ned_m, state.v_ned_mps)
        for fix in gps.poll(t, state):
            lat, lon, alt = HOME.ned_to_geodetic(fix.p_ned_m)
            events.append(
                (fix.t_available_s, "fix", fix.t_sample_s, lat, lon, alt, fix.v_ned_mps[:2])
            )
            gp.append(fix.p_ned_m[:2])
        if abs(t - round(t * sc.gps.rate_hz) / sc.gps.rate_hz) < 1e-9:
            tt.append(t)
            tp.append(state.p_ned_m[:2])
            tv.append(state.v_ned_mps[:2])
            td.append(g * (w[:2] - v_cmd))
            tw.append(w[:2])
        state = step(state, np.array([v_cmd[0], v_cmd[1], 0.0]), w, sc.dynamics, sc.physics_dt_s)
    events.sort(key=lambda e: e[0])
    return Record(
        events=events,
        truth_t_s=np.array(tt),
        truth_p_ne_m=np.array(tp),
        truth_v_ne_mps=np.array(tv),
        truth_drift_ne_mps=np.array(td),
        truth_wind_ne_mps=np.array(tw),
        gps_p_ne_m=np.array(gp),
    )


@dataclass(frozen=True)
class Run:
    """Filter output at each fix sample time after the first (accepted or gated fixes)."""

    t_s: np.ndarray  # (K,)
    err: np.ndarray  # (K, 6) [p_n, p_e, v_n, v_e, d_n, d_e] estimate - truth
    P: np.ndarray  # (K, 6, 6)
    nis: np.ndarray  # (K,)
    nis_dof: int
    wind_err_ne_mps: np.ndarray  # (K, 2)
    n_gated: int


def run_filter(rec: Record, cfg: EkfConfig) -> Run:
    ekf = DriftEkf(cfg, HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m)
    truth_index = {int(round(t * 1e6)): i for i, t in enumerate(rec.truth_t_s)}
    ts, errs, ps, niss, werr = [], [], [], [], []
    dof, n_gated = 0, 0
    for ev in rec.events:
        if ev[1] == "cmd":
            ekf.command(ev[2], ev[3])
            continue
        _, _, t, lat, lon, alt, v2 = ev
        res = ekf.update_gps(t, lat, lon, alt, v_ned_mps=v2)
        if res.status.value == "gated":
            n_gated += 1
        i = truth_index.get(int(round(t * 1e6)))
        if i is None or res.status.value not in ("accepted", "gated"):
            continue
        est = ekf.estimate(t)
        x = np.concatenate([est.p_ne_m, est.v_ne_mps, est.drift_ne_mps])
        truth = np.concatenate(
            [rec.truth_p_ne_m[i], rec.truth_v_ne_mps[i], rec.truth_drift_ne_mps[i]]
        )
        ts.append(t)
        errs.append(x - truth)
        ps.append(est.covariance[:6, :6])
        niss.append(res.nis)
        werr.append(est.wind_ne_mps - rec.truth_wind_ne_mps[i])
        dof = res.dof
    return Run(
        t_s=np.array(ts),
        err=np.array(errs),
        P=np.array(ps),
        nis=np.array(niss),
        nis_dof=dof,
        wind_err_ne_mps=np.array(werr),
        n_gated=n_gated,
    )


@dataclass(frozen=True)
class Consistency:
    """Bar-Shalom's ensemble test: at each step the NEES (NIS) averaged over the N runs is
    chi-square(N n) / N distributed for a consistent filter; its two-sided 95 % band."""

    n_runs: int
    nees_mean: float  # time average of the ensemble-average NEES
    nis_mean: float
    nees_band: tuple[float, float]
    nis_band: tuple[float, float]
    nees_frac_in_band: float
    nis_frac_in_band: float

    def passes(self, min_fraction: float = 0.9) -> bool:
        return self.nees_frac_in_band >= min_fraction and self.nis_frac_in_band >= min_fraction


def consistency(runs: list[Run]) -> Consistency:
    from scipy.stats import chi2

    from groundstation.estimation import nees

    n = len(runs)
    k = min(len(r.t_s) for r in runs)
    for r in runs:  # the same sample times in every run
        np.testing.assert_allclose(r.t_s[:k], runs[0].t_s[:k])
    e = np.stack([nees(r.err[:k], r.P[:k]) for r in runs]).mean(axis=0)
    s = np.stack([r.nis[:k] for r in runs]).mean(axis=0)
    dx, dz = runs[0].err.shape[1], runs[0].nis_dof
    eb = tuple(float(v) for v in chi2.ppf([0.025, 0.975], n * dx) / n)
    sb = tuple(float(v) for v in chi2.ppf([0.025, 0.975], n * dz) / n)
    return Consistency(
        n_runs=n,
        nees_mean=float(e.mean()),
        nis_mean=float(s.mean()),
        nees_band=eb,
        nis_band=sb,
        nees_frac_in_band=float(np.mean((e >= eb[0]) & (e <= eb[1]))),
        nis_frac_in_band=float(np.mean((s >= sb[0]) & (s <= sb[1]))),
    )
