"""GPS-grade sensor: white Gaussian position/velocity noise, fixed rate, latency, dropouts.

Seeded: the numpy Generator is passed in. Time is passed in (s since boot, simulated). Fixes are
sampled on the grid t = k / rate_hz from the true state at that instant and delivered lag_s later.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim_vehicle.dynamics import Vec3, VehicleState

_EPS_S = 1e-9


@dataclass(frozen=True, kw_only=True)
class GpsParams:
    """GPS noise sigmas (white Gaussian, per axis), rate, latency and dropouts.

    pos_sigma_h_m (SIM_GPS1_NOISE), pos_sigma_v_m (SIM_GPS1_NOISE_Z), vel_sigma_h_mps
    (SIM_GPS1_VNOISE), vel_sigma_v_mps (SIM_GPS1_VNOISEZ), rate_hz (SIM_GPS1_HZ), lag_s
    (SIM_GPS1_LAG_MS / 1000), dropout_prob: chance per fix that an outage of dropout_s starts
    (SIM_GPS1_DROP_P, SIM_GPS1_DROP_S), one scheduled outage: no fix sampled in
    [outage_start_s, outage_start_s + outage_s) (SIM_GPS1_OUT_T, SIM_GPS1_OUT_S; 0 s: none), num_sats (SIM_GPS1_NUMSATS), enabled (not SIM_GPS1_DISABLE).
    """

    pos_sigma_h_m: float = 1.0
    pos_sigma_v_m: float = 1.5
    vel_sigma_h_mps: float = 0.1
    vel_sigma_v_mps: float = 0.15
    rate_hz: float = 5.0
    lag_s: float = 0.1
    dropout_prob: float = 0.0
    dropout_s: float = 1.0
    outage_start_s: float = 0.0
    outage_s: float = 0.0
    num_sats: int = 10
    enabled: bool = True

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("pos_sigma_h_m", 0.0, 1e3),
            ("pos_sigma_v_m", 0.0, 1e3),
            ("vel_sigma_h_mps", 0.0, 1e2),
            ("vel_sigma_v_mps", 0.0, 1e2),
            ("lag_s", 0.0, 10.0),
            ("dropout_prob", 0.0, 1.0),
            ("dropout_s", 0.0, 3600.0),
            ("outage_start_s", 0.0, 1e7),
            ("outage_s", 0.0, 3600.0),
        ):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"GpsParams.{name}={v!r}: expected a number in [{lo}, {hi}]")
        if not (isinstance(self.rate_hz, int | float) and 0.1 <= self.rate_hz <= 100.0):
            raise ValueError(f"GpsParams.rate_hz={self.rate_hz!r}: expected 0.1..100 Hz")
        if not (isinstance(self.num_sats, int) and 0 <= self.num_sats <= 255):
            raise ValueError(f"GpsParams.num_sats={self.num_sats!r}: expected an int 0..255")

    @property
    def cov_pos_ned_m2(self) -> np.ndarray:
        """Diagonal position noise covariance (m^2), NED."""
        return np.diag([self.pos_sigma_h_m**2, self.pos_sigma_h_m**2, self.pos_sigma_v_m**2])


@dataclass(frozen=True, kw_only=True)
class GpsFix:
    """One fix: sampled at t_sample_s, delivered at t_available_s (s since boot, sim time).

    p_ned_m / v_ned_mps: noisy NED position (from home) and velocity. fix_type 3 = 3D fix.
    """

    t_sample_s: float
    t_available_s: float
    p_ned_m: Vec3
    v_ned_mps: Vec3
    fix_type: int
    num_sats: int
    pos_sigma_h_m: float
    pos_sigma_v_m: float
    vel_sigma_h_mps: float


class GpsSensor:
    """Produces GpsFix objects from true states; call poll() at every physics tick."""

    def __init__(self, params: GpsParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._k = -1  # index of the next sample on the grid k / rate_hz (-1: anchor at next poll)
        self._pending: deque[GpsFix] = deque()
        self._outage_until_s = -math.inf

    def set_params(self, params: GpsParams) -> None:
        """Change parameters at run time; the sample grid restarts at the next instant."""
        if params.rate_hz != self.params.rate_hz:
            self._k = -1  # re-anchored on next poll
        self.params = params

    def poll(self, t_s: float, state: VehicleState) -> list[GpsFix]:
        """Sample if a grid instant has come (state must be the true state at t_s); return the
        fixes whose delivery time has come, oldest first."""
        if self._due(t_s):
            self._pending.append(self._sample(t_s, state.p_ned_m, state.v_ned_mps))
        pending, out = self._pending, []
        while pending and pending[0].t_available_s <= t_s + _EPS_S:
            out.append(pending.popleft())
        return out

    def _due(self, t_s: float) -> bool:
        """Whether a fix is to be sampled at t_s (advances the grid; draws the dropout)."""
        rate = self.params.rate_hz
        if self._k < 0:
            self._k = math.ceil(t_s * rate - _EPS_S)
        if self._k / rate > t_s + _EPS_S:
            return False
        while self._k / rate <= t_s + _EPS_S:
            self._k += 1  # grid instants passed since the last poll collapse into one sample
        p = self.params
        scheduled = p.outage_start_s <= t_s < p.outage_start_s + p.outage_s
        if p.enabled and t_s >= self._outage_until_s and not scheduled:
            if p.dropout_prob > 0.0 and self._rng.random() < p.dropout_prob:
                self._outage_until_s = t_s + p.dropout_s
                return False
            return True
        return False

    def _sample(self, t_s: float, p_ned_m: Vec3, v_ned_mps: Vec3) -> GpsFix:
        p = self.params
        n0, n1, n2, n3, n4, n5 = self._rng.standard_normal(6).tolist()
        (p0, p1, p2), (v0, v1, v2) = p_ned_m, v_ned_mps
        s_ph, s_pv, s_vh, s_vv = (
            p.pos_sigma_h_m,
            p.pos_sigma_v_m,
            p.vel_sigma_h_mps,
            p.vel_sigma_v_mps,
        )
        return GpsFix(
            t_sample_s=t_s,
            t_available_s=t_s + p.lag_s,
            p_ned_m=(p0 + s_ph * n0, p1 + s_ph * n1, p2 + s_pv * n2),
            v_ned_mps=(v0 + s_vh * n3, v1 + s_vh * n4, v2 + s_vv * n5),
            fix_type=3,
            num_sats=p.num_sats,
            pos_sigma_h_m=p.pos_sigma_h_m,
            pos_sigma_v_m=p.pos_sigma_v_m,
            vel_sigma_h_mps=p.vel_sigma_h_mps,
        )
