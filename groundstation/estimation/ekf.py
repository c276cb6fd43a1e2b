"""DriftEkf: the ground station's estimate of the vehicle's state from its noisy telemetry.

An extended Kalman filter (``LeanKalman``: filterpy's ExtendedKalmanFilter equations, Joseph
form, without its object; filterpy is the tests' reference) with the non-linear process
model of ``process`` (the onboard velocity loop driven by the commands this ground station sent,
with drag, wind drift and Dryden turbulence). Every time is the VEHICLE's sample time in seconds
(GPS_RAW_INT.time_usec, the time a command takes effect): the filter keeps a short history of
events (commands and fixes) with the state after each, so a late or out-of-order measurement or
command is inserted at its time and the later events are replayed. Duplicated fixes (the same fix
repeated by several messages) are recognised by their sample time or their values and ignored.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from .config import EkfConfig
from .linear import linear_model
from .measurement import GeodeticOrigin, Linearisation, R, linearised_fix, measured_z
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

    Immutable; a NamedTuple (issue 14: about half the construction cost of a frozen dataclass,
    one per fix)."""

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
    # the last fix's linearisation point (measurement.Linearisation): the next fix's Newton
    # seed; None before the first fix after a (re)start
    lin: Linearisation | None = None

    def commanded_at(self, t_s, x, P, v_cmd_ne_mps, v_cmd_d_mps) -> _Snapshot:
        """After a command at t_s (x, P: the state there)."""
        return _Snapshot(
            t_s, x, P, v_cmd_ne_mps, v_cmd_d_mps, True, self.n_fixes, self.n_gated,
            self.t_last_fix_s, self.nis, self.lin,
        )  # fmt: skip

    def fused_at(self, t_s, x, P, n_fixes: int, nis: float, lin=None) -> _Snapshot:
        """After a fix at t_s was fused (or (re)started the filter: n_fixes = 1)."""
        return _Snapshot(
            t_s, x, P, self.v_cmd_ne_mps, self.v_cmd_d_mps, self.commanded, n_fixes, 0, t_s, nis,
            lin,
        )  # fmt: skip

    def gated_at(self, t_s, x, P, lin=None) -> _Snapshot:
        """After a fix at t_s was gated: the prior (x, P) kept, one more gated fix in a row."""
        return _Snapshot(
            t_s, x, P, self.v_cmd_ne_mps, self.v_cmd_d_mps, self.commanded, self.n_fixes,
            self.n_gated + 1, self.t_last_fix_s, self.nis, lin,
        )  # fmt: skip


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


class LeanKalman:
    """The EKF's two steps on fixed-size numpy arrays: the equations of filterpy's
    ``ExtendedKalmanFilter.predict`` / ``update`` (Joseph form) without its object, copies and
    generic inverse. Stateless: every call returns new arrays, the inputs are not modified.

    tests/estimation/test_kernel.py runs the whole DriftEkf on recorded inputs with a kernel
    built on filterpy's own ``predict`` / ``update`` instead and finds the same estimates to
    1e-12 (relative).
    """

    @staticmethod
    def predict(x, p, propagate_fn):
        """(x, P) after one interval: ``propagate_fn(x) -> (f(x), F, Q)``; P = F P F' + Q."""
        x_new, f_mat, q_mat = propagate_fn(x)
        return x_new, _dot(_dot(f_mat, p), f_mat.T) + q_mat

    @staticmethod
    def update(x, p, z, h_mat, z_pred, r_mat):
        """(x, P, NIS) after fusing ``z`` with the linearisation ``z ~ z_pred + H (x' - x)``.

        One Cholesky solve (LAPACK dposv) gives S^-1 [H P, y], hence K = (S^-1 H P)^T (P
        symmetric) and the NIS y' S^-1 y; P is updated in Joseph form.
        """
        n = p.shape[0]
        hp = _dot(h_mat, p)
        s_mat = _dot(hp, h_mat.T) + r_mat
        rhs = np.empty((z.size, n + 1))  # [H P, y]: one solve for the gain and the NIS
        rhs[:, :n] = hp
        np.subtract(z, z_pred, out=rhs[:, n])  # y; the longitude wrap is inside geodetic_to_z
        _, sol, info = _dposv(s_mat, rhs)  # Cholesky solve (S is SPD); LAPACK, no checks
        if info != 0:  # not positive definite numerically: LU (raises if singular)
            sol = np.linalg.solve(s_mat, rhs)
        k = sol[:, :n].T  # K = P H' S^-1 = (S^-1 H P)' (P symmetric)
        y = rhs[:, n]
        x_new = x + _dot(k, y)
        i_kh = _I_STATE - _dot(k, h_mat)
        p_new = _dot(_dot(i_kh, p), i_kh.T) + _dot(_dot(k, r_mat), k.T)
        return x_new, p_new, float(_dot(y, sol[:, n]))


_I_STATE = np.eye(N_STATE)
_dot = np.dot  # for these tiny matrices about half the cost of the @ operator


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
        *,
        kernel=None,
    ) -> None:
        """``kernel``: the predict / update equations (``LeanKalman`` unless given; the tests
        pass one built on filterpy's ExtendedKalmanFilter as the reference)."""
        if not isinstance(config, EkfConfig):
            raise ValueError(f"config = {config!r}: expected an EkfConfig")
        self._cfg = config
        self._origin = GeodeticOrigin(
            lat_deg=origin_lat_deg, lon_deg=origin_lon_deg, alt_m=origin_alt_m
        )
        self._kernel = LeanKalman() if kernel is None else kernel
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
        the same interval (issue 14: a quarter of the flight's predictions). The same inputs
        give the same arrays, so the second one is served from here."""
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
        out = self._kernel.predict(
            x, p, lambda x0: propagate(x0, v_cmd_ne_mps, dt_s, cfg, linear, v_cmd_d_mps)
        )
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
        z_pred, h_mat, lin = linearised_fix(x_prior, self._origin, fix.geo_rad, dof - 3, s.lin)
        x_post, p_post, nis = self._kernel.update(x_prior, p_prior, fix.z, h_mat, z_pred, fix.R)
        if nis > gate:  # reject: back to the prior
            if s.n_gated + 1 >= cfg.reinit_after_gated:
                return self._initialise(s, event, fix, gate, nis=nis)
            return s.gated_at(event.t_s, x_prior, p_prior, lin), UpdateResult(
                t_s=event.t_s, status=UpdateStatus.GATED, nis=nis, dof=dof, gate=gate
            )
        np.add(p_post, p_post.T, out=p_post)  # symmetrised in place (p_post is new)
        p_post *= 0.5
        new = s.fused_at(event.t_s, x_post, p_post, s.n_fixes + 1, nis, lin)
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
