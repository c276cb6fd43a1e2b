"""DriftEkf: the ground station's estimate of the vehicle's state from its noisy telemetry.

An extended Kalman filter (filterpy's ``ExtendedKalmanFilter``: its predict, and its update in
Joseph form) with the non-linear process model of ``process`` (the onboard velocity loop driven
by the commands this ground station sent, with drag, wind drift and Dryden turbulence) and the
non-linear geodetic GPS measurement of ``measurement``. Every time is the VEHICLE's sample time
in seconds (GPS_RAW_INT.time_usec, the time a command takes effect): the filter keeps a short
history of events (commands and fixes) with the state after each, so a late or out-of-order
measurement or command is inserted at its time and the later events are replayed. Duplicated
fixes (the same fix repeated by several messages) are recognised by their sample time or their
values and ignored.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from .config import EkfConfig
from .linear import linear_model
from .measurement import GeodeticOrigin, LinearisedFix, R, linearise, measured_z
from .process import propagate
from .state import N_STATE, change_command, wind_from_state


class EstimatorStatus(Enum):
    INITIALISING = "initialising"  # no fix yet, or fewer than init_min_fixes since (re)start
    OK = "ok"
    DEGRADED = "degraded"  # no accepted fix for degraded_timeout_s: predicting only


class UpdateStatus(Enum):
    INITIALISED = "initialised"  # the fix (re)started the filter
    ACCEPTED = "accepted"
    GATED = "gated"  # rejected by the chi-square innovation gate
    DUPLICATE = "duplicate"  # a fix already seen (same sample time or same values)
    STALE = "stale"  # older than the history window: dropped


class UpdateResult(NamedTuple):
    """Outcome of one measurement. ``nis`` is y^T S^-1 y (NaN when no innovation was formed).

    Immutable."""

    t_s: float
    status: UpdateStatus
    nis: float
    dof: int
    gate: float

    @property
    def accepted(self) -> bool:
        return self.status in (UpdateStatus.ACCEPTED, UpdateStatus.INITIALISED)


@dataclass(frozen=True, kw_only=True)
class Estimate:
    """The state at vehicle time t_s, local NED frame at the mission origin, SI units.

    Before the first fix every array is NaN and status is INITIALISING. ``covariance`` is the
    full 10x10 covariance in the order of ``state.STATE_NAMES``.
    """

    t_s: float
    p_ne_m: np.ndarray  # (2,) north, east
    v_ne_mps: np.ndarray  # (2,)
    drift_ne_mps: np.ndarray  # (2,) d = g (w - v_cmd): v -> v_cmd + d with the command held
    wind_ne_mps: np.ndarray  # (2,) the air's velocity, d / g + v_cmd
    p_down_m: float
    v_down_mps: float
    v_cmd_ne_mps: np.ndarray  # (2,) the command in force at t_s
    covariance: np.ndarray  # (10, 10)
    status: EstimatorStatus
    nis: float  # NIS of the last fused fix (NaN if none)

    @property
    def state(self) -> np.ndarray:
        """The full state vector in the order of state.STATE_NAMES."""
        return np.concatenate(
            [
                self.p_ne_m,
                self.v_ne_mps,
                self.drift_ne_mps,
                np.full(2, np.nan),
                [self.p_down_m, self.v_down_mps],
            ]
        )


class _Snapshot(NamedTuple):
    """Everything the filter is, at one time; restored to replay out-of-sequence events."""

    t_s: float
    x: np.ndarray | None
    P: np.ndarray | None
    v_cmd_ne_mps: np.ndarray
    v_cmd_d_mps: float | None  # vertical command [m/s, down], None: none sent (NCV vertical)
    commanded: bool  # a command has been received since the (re)start
    n_fixes: int
    n_gated: int
    t_last_fix_s: float
    nis: float

    def commanded_at(self, t_s, x, P, v_cmd_ne_mps, v_cmd_d_mps) -> _Snapshot:
        """After a command at t_s (x, P: the state there)."""
        return self._replace(
            t_s=t_s, x=x, P=P, v_cmd_ne_mps=v_cmd_ne_mps, v_cmd_d_mps=v_cmd_d_mps, commanded=True
        )

    def fused_at(self, t_s, x, P, n_fixes: int, nis: float) -> _Snapshot:
        """After a fix at t_s was fused (or (re)started the filter: n_fixes = 1)."""
        return self._replace(
            t_s=t_s, x=x, P=P, n_fixes=n_fixes, n_gated=0, t_last_fix_s=t_s, nis=nis
        )

    def gated_at(self, t_s, x, P) -> _Snapshot:
        """After a fix at t_s was gated: the prior (x, P) kept, one more gated fix in a row."""
        return self._replace(t_s=t_s, x=x, P=P, n_gated=self.n_gated + 1)


@dataclass
class _Event:
    t_s: float
    kind: str  # "cmd" or "fix"
    payload: object
    after: _Snapshot | None = None


class _Fix(NamedTuple):
    t_us: int
    z: np.ndarray  # scaled geodetic position, then velocity
    geo_deg: tuple[float, float, float]
    geo_rad: tuple[float, float, float]  # lat, lon in radians, alt in metres
    v_ned_mps: np.ndarray | None
    R: np.ndarray


_F64 = np.dtype(float)


class Interval(NamedTuple):
    """The control input of one prediction: the command held over dt_s, the model's config and
    the unsaturated (F, B, Q) for dt_s (cached)."""

    v_cmd_ne_mps: np.ndarray
    v_cmd_d_mps: float | None
    dt_s: float
    cfg: EkfConfig
    linear: tuple[np.ndarray, np.ndarray, np.ndarray]


class DriftFilter(ExtendedKalmanFilter):
    """filterpy's ExtendedKalmanFilter with the drift model's non-linear f.

    ``predict(u)`` with u an ``Interval``: ``predict_x`` (filterpy's hook for a non-linear
    process) sets x = f(x) and the interval's F and Q (``process.propagate``), then filterpy
    forms P = F P F' + Q. ``update`` is filterpy's, with the fix's ``LinearisedFix`` as the
    argument of HJacobian and Hx (``fix_jacobian``, ``fix_prediction``). filterpy assigns new
    arrays to x and P and never writes into the ones it was given, so the snapshots of the
    history are set as they are.
    """

    def __init__(self) -> None:
        super().__init__(dim_x=N_STATE, dim_z=3)

    def predict_x(self, u: Interval) -> None:
        self.x, self.F, self.Q = propagate(
            self.x, u.v_cmd_ne_mps, u.dt_s, u.cfg, u.linear, u.v_cmd_d_mps
        )


def fix_jacobian(_x: np.ndarray, lin: LinearisedFix) -> np.ndarray:
    return lin.H


def fix_prediction(_x: np.ndarray, lin: LinearisedFix) -> np.ndarray:
    return lin.z_pred


def _set_wind_prior(x: np.ndarray, p: np.ndarray, v_cmd_ne_mps: np.ndarray, cfg: EkfConfig) -> None:
    """Drift and turbulence (x[4:8]) from the wind prior, in place: E[w] = 0, so d = -g v_cmd;
    their covariance the prior's, uncorrelated with position, velocity and altitude."""
    g = cfg.drift_gain
    var_t = cfg.turbulence_sigma_mps**2
    var_w = cfg.wind_prior_sigma_mps**2 + var_t
    x[4:6] = -g * v_cmd_ne_mps
    x[6:8] = 0.0
    p[4:8, :] = 0.0
    p[:, 4:8] = 0.0
    for i_d, i_t in ((4, 6), (5, 7)):
        p[i_d, i_d] = g * g * var_w
        p[i_t, i_t] = var_t
        p[i_d, i_t] = p[i_t, i_d] = g * var_t


def _finite(name: str, value) -> float:
    if type(value) is float and value - value == 0.0:  # the common case: a finite float
        return value
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{name} = {value!r}: expected a finite number")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value!r}: expected a finite number")
    return value


def _vector(name: str, value, sizes: tuple[int, ...]) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == _F64 and value.ndim == 1:
        if value.size in sizes and math.isfinite(sum(value.tolist())):  # the common case
            return value
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.size not in sizes or not math.isfinite(arr.sum()):
        raise ValueError(f"{name} = {value!r}: expected a finite vector of length {sizes}")
    return arr


class DriftEkf:
    """EKF of horizontal position, velocity and wind drift (plus turbulence and altitude).

    ``origin_*`` is the geodetic origin of the mission's local NED frame (WGS84, altitude MSL).
    """

    _CACHE_SIZE = 256

    def __init__(
        self,
        config: EkfConfig,
        origin_lat_deg: float,
        origin_lon_deg: float,
        origin_alt_m: float = 0.0,
    ) -> None:
        if not isinstance(config, EkfConfig):
            raise ValueError(f"config = {config!r}: expected an EkfConfig")
        self._cfg = config
        self._origin = GeodeticOrigin(
            lat_deg=origin_lat_deg, lon_deg=origin_lon_deg, alt_m=origin_alt_m
        )
        self._filter = DriftFilter()
        self._cache: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._variants: dict[int, EkfConfig] = {}
        self._r_cache: dict[tuple[float, int], np.ndarray] = {}
        self._events: list[_Event] = []
        self._times: list[float] = []
        self._recent_fix_keys: deque[tuple] = deque(maxlen=32)
        self._fix_times_us: set[int] = set()
        # (x, P, v_cmd_ne, v_cmd_d, dt_s, (x', P')) of the last prediction (see _predict)
        self._last_predict: tuple | None = None
        self._restart(np.zeros(2))

    def _restart(
        self, v_cmd_ne_mps: np.ndarray, v_cmd_d_mps: float | None = None, commanded: bool = False
    ) -> None:
        """Forget everything but the command in force: waiting for a first fix."""
        self._events.clear()
        self._times.clear()
        self._fix_times_us.clear()
        self._recent_fix_keys.clear()
        self._state = _Snapshot(
            t_s=-math.inf,
            x=None,
            P=None,
            v_cmd_ne_mps=v_cmd_ne_mps,
            v_cmd_d_mps=v_cmd_d_mps,
            commanded=commanded,
            n_fixes=0,
            n_gated=0,
            t_last_fix_s=-math.inf,
            nis=math.nan,
        )
        self._base = self._state

    @property
    def config(self) -> EkfConfig:
        return self._cfg

    @property
    def origin(self) -> GeodeticOrigin:
        return self._origin

    # ------------------------------------------------------------------ public measurements

    def command(self, t_s: float, v_cmd_ned_mps) -> None:
        """Record the velocity command the ground station sent, effective from vehicle time t_s.

        (2,) north/east, or (3,) with the down component: then the vertical channel follows the
        vehicle's vertical loop (vertical.vertical_flow) from this command on; without one it is
        nearly-constant velocity. A command older than the history window is dropped. It takes
        effect at t_s + config.command_delay_s.
        """
        t_s = _finite("t_s", t_s) + self._cfg.command_delay_s
        v = _vector("v_cmd_ned_mps", v_cmd_ned_mps, (2, 3))
        v_d = float(v[2]) if v.size == 3 else None
        self._insert(_Event(t_s=t_s, kind="cmd", payload=(v[:2].copy(), v_d)))

    def update_gps(
        self,
        t_s: float,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        v_ned_mps=None,
        eph_m: float | None = None,
    ) -> UpdateResult:
        """Fuse a GPS fix taken at vehicle time t_s (WGS84 degrees, altitude MSL in metres).

        ``v_ned_mps``: optional GPS velocity, (2,) north/east or (3,) with down. ``eph_m``: the
        receiver's horizontal 1-sigma in metres, used only when config.use_reported_eph.
        ``t_s`` is the fix's time stamp: the fix is fused at t_s - config.gps_stamp_lag_s, its
        sample time (the result's t_s).
        """
        t_s = _finite("t_s", t_s) - self._cfg.gps_stamp_lag_s
        lat = _finite("lat_deg", lat_deg)
        lon = _finite("lon_deg", lon_deg)
        alt = _finite("alt_m", alt_m)
        if not -90.0 <= lat <= 90.0:
            raise ValueError(f"lat_deg = {lat_deg!r}: expected a latitude in [-90, 90]")
        if not -180.0 <= lon <= 180.0:
            raise ValueError(f"lon_deg = {lon_deg!r}: expected a longitude in [-180, 180]")
        vel = None if v_ned_mps is None else _vector("v_ned_mps", v_ned_mps, (2, 3))
        n_vel = 0 if vel is None else vel.size
        t_us = int(round(t_s * 1e6))
        key = (round(lat, 9), round(lon, 9), round(alt, 4))
        gate_dof = 3 + n_vel
        by_value = self._cfg.duplicate_by_value and key in self._recent_fix_keys
        if t_us in self._fix_times_us or by_value:
            return UpdateResult(
                t_s=t_s, status=UpdateStatus.DUPLICATE, nis=math.nan, dof=gate_dof, gate=math.nan
            )
        sigma_h = self._cfg.gps_horizontal_sigma_m
        if self._cfg.use_reported_eph and eph_m is not None:
            sigma_h = _finite("eph_m", eph_m)
            if sigma_h <= 0.0:
                raise ValueError(f"eph_m = {eph_m!r}: expected a 1-sigma > 0 in metres")
        geo_rad = (math.radians(lat), math.radians(lon), alt)
        z = measured_z(geo_rad, self._origin, vel)
        r = self._r_cache.get((sigma_h, n_vel))
        if r is None:
            r = R(sigma_h, self._cfg.gps_vertical_sigma_m, self._cfg.gps_velocity_sigma_mps, n_vel)
            if len(self._r_cache) < self._CACHE_SIZE:
                self._r_cache[(sigma_h, n_vel)] = r
        fix = _Fix(t_us=t_us, z=z, geo_deg=(lat, lon, alt), geo_rad=geo_rad, v_ned_mps=vel, R=r)
        result = self._insert(_Event(t_s=t_s, kind="fix", payload=fix))
        if result.status is not UpdateStatus.STALE:
            self._recent_fix_keys.append(key)
        return result

    # ----------------------------------------------------------------------------- estimate

    def estimate(self, t_s: float) -> Estimate:
        """The state predicted to vehicle time t_s (does not change the filter).

        A t_s earlier than the filter's latest event is served from the history; earlier than
        the history window, the oldest retained state is returned with its own t_s.
        """
        t_s = _finite("t_s", t_s)
        snap = self._snapshot_at(t_s)
        cfg = self._cfg
        if snap.x is None:
            nan2 = np.full(2, np.nan)
            return Estimate(
                t_s=t_s,
                p_ne_m=nan2,
                v_ne_mps=nan2.copy(),
                drift_ne_mps=nan2.copy(),
                wind_ne_mps=nan2.copy(),
                p_down_m=math.nan,
                v_down_mps=math.nan,
                v_cmd_ne_mps=snap.v_cmd_ne_mps.copy(),
                covariance=np.full((N_STATE, N_STATE), np.nan),
                status=EstimatorStatus.INITIALISING,
                nis=math.nan,
            )
        t_out = max(t_s, snap.t_s)
        x, p = self._predicted(snap, t_out)
        if snap.n_fixes < cfg.init_min_fixes:
            status = EstimatorStatus.INITIALISING
        elif t_out - snap.t_last_fix_s > cfg.degraded_timeout_s:
            status = EstimatorStatus.DEGRADED
        else:
            status = EstimatorStatus.OK
        return Estimate(
            t_s=t_out,
            p_ne_m=x[0:2].copy(),
            v_ne_mps=x[2:4].copy(),
            drift_ne_mps=x[4:6].copy(),
            wind_ne_mps=wind_from_state(x, snap.v_cmd_ne_mps, cfg),
            p_down_m=float(x[8]),
            v_down_mps=float(x[9]),
            v_cmd_ne_mps=snap.v_cmd_ne_mps.copy(),
            covariance=p,
            status=status,
            nis=snap.nis,
        )

    # ------------------------------------------------------------------------------ internals

    _AIRSPEED_BUCKET_MPS = 0.1

    def _model_config(self, x: np.ndarray, v_cmd_ne_mps: np.ndarray) -> tuple[EkfConfig, int]:
        """The config with the turbulence correlation time scheduled at the estimated airspeed
        (bucketed to 0.1 m/s), and its bucket; the base config when not scheduled."""
        cfg = self._cfg
        if cfg.turbulence_length_scale_m is None:
            return cfg, -1
        g = cfg.drift_gain
        v_n, v_e, d_n, d_e, t_n, t_e = x[2:8].tolist()
        if g == 0.0:  # no drift, no wind estimate: the air taken as still
            airspeed = math.hypot(v_n, v_e)
        else:  # the steady wind wind_from_state(x) - t, on floats (the same arithmetic)
            c_n, c_e = v_cmd_ne_mps[0], v_cmd_ne_mps[1]
            airspeed = math.hypot(v_n - (d_n / g + c_n - t_n), v_e - (d_e / g + c_e - t_e))
        bucket = int(round(airspeed / self._AIRSPEED_BUCKET_MPS))
        variant = self._variants.get(bucket)
        if variant is None:
            tau = cfg.turbulence_time_constant_at(bucket * self._AIRSPEED_BUCKET_MPS)
            variant = cfg.scheduled_variant(tau)  # == replace(cfg, ..., length scale None)
            self._variants[bucket] = variant
        return variant, bucket

    def _linear(
        self, dt_s: float, cfg: EkfConfig, bucket: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, B, Q) of the unsaturated model for dt_s, cached by whole microseconds."""
        key = (int(round(dt_s * 1e6)), bucket)
        hit = self._cache.get(key)
        if hit is None:
            if len(self._cache) >= self._CACHE_SIZE:
                self._cache.clear()
            hit = linear_model(dt_s, cfg)
            self._cache[key] = hit
        return hit

    def _predict(
        self, x, p, v_cmd_ne_mps: np.ndarray, v_cmd_d_mps: float | None, dt_s: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x, P) predicted over dt_s with the command held (x, P themselves for dt_s <= 0).

        The last prediction is remembered with its inputs (the very objects: snapshots are never
        modified in place, and neither are the arrays returned here): in flight each tick's
        ``estimate(t)`` and the command stamped t that follows predict the same snapshot over
        the same interval (a quarter of the flight's predictions)."""
        if dt_s <= 0.0:
            return x, p
        m = self._last_predict
        if (
            m is not None
            and m[0] is x
            and m[1] is p
            and m[2] is v_cmd_ne_mps
            and m[3] == v_cmd_d_mps
            and m[4] == dt_s
        ):
            return m[5]
        cfg, bucket = self._model_config(x, v_cmd_ne_mps)
        linear = self._linear(dt_s, cfg, bucket)
        kf = self._filter
        kf.x, kf.P = x, p
        kf.predict(Interval(v_cmd_ne_mps, v_cmd_d_mps, dt_s, cfg, linear))
        out = (kf.x, kf.P)
        self._last_predict = (x, p, v_cmd_ne_mps, v_cmd_d_mps, dt_s, out)
        return out

    def _predicted(self, snap: _Snapshot, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        x, p = self._predict(snap.x, snap.P, snap.v_cmd_ne_mps, snap.v_cmd_d_mps, t_s - snap.t_s)
        return x, 0.5 * (p + p.T)

    def _snapshot_at(self, t_s: float) -> _Snapshot:
        if t_s >= self._state.t_s:
            return self._state
        i = bisect.bisect_right(self._times, t_s)
        return self._events[i - 1].after if i > 0 else self._base

    def _insert(self, event: _Event) -> UpdateResult | None:
        if event.kind == "fix" and event.t_s < self._base.t_s - self._cfg.clock_reset_s:
            s = self._state  # the vehicle's clock went back: it rebooted
            self._restart(s.v_cmd_ne_mps, s.v_cmd_d_mps, s.commanded)
        if event.t_s < self._base.t_s:
            return UpdateResult(
                t_s=event.t_s, status=UpdateStatus.STALE, nis=math.nan, dof=0, gate=math.nan
            )
        i = bisect.bisect_right(self._times, event.t_s)
        start = self._events[i - 1].after if i > 0 else self._base
        self._events.insert(i, event)
        self._times.insert(i, event.t_s)
        if event.kind == "fix":
            self._fix_times_us.add(event.payload.t_us)
        self._state = start
        result = None
        for j in range(i, len(self._events)):
            r = self._apply(self._events[j])
            if j == i:
                result = r
        self._prune()
        return result

    def _prune(self) -> None:
        horizon = self._state.t_s - self._cfg.history_s
        # the events before the horizon (the times are sorted), keeping at least one
        n = min(bisect.bisect_left(self._times, horizon), len(self._events) - 1)
        if n > 0:
            self._base = self._events[n - 1].after
            for ev in self._events[:n]:
                if ev.kind == "fix":
                    self._fix_times_us.discard(ev.payload.t_us)
            del self._events[:n]
            del self._times[:n]

    def _apply(self, event: _Event) -> UpdateResult | None:
        """Advance self._state through one event; records the snapshot after it."""
        s = self._state
        result = None
        if event.kind == "cmd":
            v_new_ne_mps, v_new_d_mps = event.payload
            if s.x is None:
                x, p = None, None
            else:
                x, p = self._predict(s.x, s.P, s.v_cmd_ne_mps, s.v_cmd_d_mps, event.t_s - s.t_s)
                if s.commanded:
                    x = change_command(x, s.v_cmd_ne_mps, v_new_ne_mps, self._cfg)
                else:  # the first command: the vehicle was not flying our velocity loop
                    # (e.g. its own take-off controller holding position against the wind),
                    # so what the filter learnt of the drift is void: back to the wind prior
                    x, p = x.copy(), p.copy()
                    _set_wind_prior(x, p, v_new_ne_mps, self._cfg)
            new = s.commanded_at(event.t_s, x, p, v_new_ne_mps, v_new_d_mps)
        else:
            new, result = self._apply_fix(s, event)
        event.after = new
        self._state = new
        return result

    def _apply_fix(self, s: _Snapshot, event: _Event) -> tuple[_Snapshot, UpdateResult]:
        cfg = self._cfg
        fix: _Fix = event.payload
        dof = fix.z.size
        gate = cfg.gate_threshold(dof)
        if s.x is None:
            return self._initialise(s, event, fix, gate)
        # snapshots are never modified in place: every step makes new arrays
        x_prior, p_prior = self._predict(s.x, s.P, s.v_cmd_ne_mps, s.v_cmd_d_mps, event.t_s - s.t_s)
        lin = linearise(x_prior, self._origin, dof - 3, fix.geo_rad)
        kf = self._filter
        kf.x, kf.P = x_prior, p_prior
        kf.update(fix.z, fix_jacobian, fix_prediction, R=fix.R, args=(lin,), hx_args=(lin,))
        nis = kf.mahalanobis**2  # y' S^-1 y
        if nis > gate:  # reject: back to the prior
            if s.n_gated + 1 >= cfg.reinit_after_gated:
                return self._initialise(s, event, fix, gate, nis=nis)
            return s.gated_at(event.t_s, x_prior, p_prior), UpdateResult(
                t_s=event.t_s, status=UpdateStatus.GATED, nis=nis, dof=dof, gate=gate
            )
        p_post = kf.P
        np.add(p_post, p_post.T, out=p_post)  # symmetrised in place (filterpy's new array)
        p_post *= 0.5
        new = s.fused_at(event.t_s, kf.x, p_post, s.n_fixes + 1, nis)
        return new, UpdateResult(
            t_s=event.t_s, status=UpdateStatus.ACCEPTED, nis=nis, dof=dof, gate=gate
        )

    def _initialise(
        self, s: _Snapshot, event: _Event, fix: _Fix, gate: float, nis: float = math.nan
    ) -> tuple[_Snapshot, UpdateResult]:
        """(Re)start from one fix: position and velocity from the fix, drift from the wind prior."""
        cfg = self._cfg
        o = self._origin
        lat, lon, alt = fix.geo_deg
        n, e, d = o.to_ned(lat, lon, alt)
        x = np.zeros(N_STATE)
        p = np.zeros((N_STATE, N_STATE))
        x[0], x[1], x[8] = float(n), float(e), float(d)
        p[0, 0] = fix.R[0, 0]
        p[1, 1] = fix.R[1, 1]
        p[8, 8] = fix.R[2, 2]
        sv = cfg.gps_velocity_sigma_mps
        if fix.v_ned_mps is not None:
            x[2:4] = fix.v_ned_mps[:2]
            p[2, 2] = p[3, 3] = sv**2
        else:
            p[2, 2] = p[3, 3] = cfg.horizontal_velocity_prior_sigma_mps**2
        if fix.v_ned_mps is not None and fix.v_ned_mps.size == 3:
            x[9] = fix.v_ned_mps[2]
            p[9, 9] = sv**2
        else:
            p[9, 9] = cfg.vertical_velocity_prior_sigma_mps**2
        _set_wind_prior(x, p, s.v_cmd_ne_mps, cfg)
        return s.fused_at(event.t_s, x, p, 1, nis), UpdateResult(
            t_s=event.t_s, status=UpdateStatus.INITIALISED, nis=nis, dof=fix.z.size, gate=gate
        )
