"""DriftEkf (filterpy's ExtendedKalmanFilter, the history and its replays) against an independent
sequential EKF written here with plain numpy: every event taken once, in the order of its
effective time (a fix at t_s - gps_stamp_lag_s, a command at t_s + command_delay_s), the gain
from ``np.linalg.solve``, the covariance in Joseph form. Only the models are shared
(``process.propagate``, ``measurement.linearise``, ``state.change_command``).

Where the events that have arrived are exactly the first ones in effective time (nothing still
to come belongs before them), DriftEkf's estimate must equal the reference's state there, to
1e-9 of the largest entry (state and covariance). Measured: within 1e-11 on all three runs
(rounding: filterpy inverts S, the reference solves).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.adapters import ekf_config_for
from groundstation.bench import ekf as bench_ekf
from groundstation.estimation import DriftEkf, EkfConfig, UpdateStatus
from groundstation.estimation.measurement import R, linearise, measured_z
from groundstation.estimation.process import propagate
from groundstation.estimation.state import N_STATE, change_command
from groundstation.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "arducopter" / "ekf_flight.json"
RTOL = 1e-9


class ReferenceEkf:
    """A plain sequential EKF of the drift model, one event at a time in time order."""

    def __init__(self, ekf: DriftEkf) -> None:
        self.cfg, self.origin = ekf.config, ekf.origin
        self.t_s, self.x, self.P = -math.inf, None, None
        self.v_cmd, self.v_cmd_d, self.commanded = np.zeros(2), None, False
        self.n_gated = self.reinitialised = 0

    def _wind_prior(self) -> None:
        g, cfg = self.cfg.drift_gain, self.cfg
        var_t = cfg.turbulence_sigma_mps**2
        self.x[4:6], self.x[6:8] = -g * self.v_cmd, 0.0
        self.P[4:8, :], self.P[:, 4:8] = 0.0, 0.0
        for i_d, i_t in ((4, 6), (5, 7)):
            self.P[i_d, i_d] = g * g * (cfg.wind_prior_sigma_mps**2 + var_t)
            self.P[i_t, i_t] = var_t
            self.P[i_d, i_t] = self.P[i_t, i_d] = g * var_t

    def _model(self) -> EkfConfig:
        """The config with the turbulence time constant at the estimated airspeed (0.1 m/s)."""
        cfg, x, g = self.cfg, self.x, self.cfg.drift_gain
        wind = x[4:6] / g + self.v_cmd - x[6:8] if g else 0.0  # g = 0: no drift, still air
        bucket = round(math.hypot(*(x[2:4] - wind)) / 0.1)
        return cfg.scheduled_variant(cfg.turbulence_time_constant_at(bucket * 0.1))

    def _predict(self, t_s: float) -> None:
        dt = t_s - self.t_s
        if self.x is not None and dt > 0.0:
            x, f_mat, q_mat = propagate(self.x, self.v_cmd, dt, self._model(), None, self.v_cmd_d)
            self.x, self.P = x, f_mat @ self.P @ f_mat.T + q_mat
        self.t_s = max(self.t_s, t_s)

    def command(self, t_s: float, v_ne, v_d) -> None:
        self._predict(t_s)
        if self.x is not None:
            if self.commanded:
                self.x = change_command(self.x, self.v_cmd, v_ne, self.cfg)
                self.v_cmd = v_ne
            else:
                self.x, self.P, self.v_cmd = self.x.copy(), self.P.copy(), v_ne
                self._wind_prior()
        self.v_cmd, self.v_cmd_d, self.commanded = v_ne, v_d, True

    def fix(self, t_s: float, lat_deg, lon_deg, alt_m, v_ne) -> None:
        cfg = self.cfg
        geo = (math.radians(lat_deg), math.radians(lon_deg), alt_m)
        z = measured_z(geo, self.origin, v_ne)
        r_mat = R(
            cfg.gps_horizontal_sigma_m,
            cfg.gps_vertical_sigma_m,
            cfg.gps_velocity_sigma_mps,
            len(v_ne),
        )
        self._predict(t_s)
        if self.x is not None:
            lin = linearise(self.x, self.origin, len(v_ne), geo)
            h_mat, y = lin.H, z - lin.z_pred
            s_mat = h_mat @ self.P @ h_mat.T + r_mat
            gain = np.linalg.solve(s_mat, h_mat @ self.P).T  # P H' S^-1 (S, P symmetric)
            if float(y @ np.linalg.solve(s_mat, y)) <= cfg.gate_threshold(z.size):
                self.n_gated = 0
                i_kh = np.eye(N_STATE) - gain @ h_mat
                self.x = self.x + gain @ y
                self.P = i_kh @ self.P @ i_kh.T + gain @ r_mat @ gain.T
                self.P = 0.5 * (self.P + self.P.T)
                return
            self.n_gated += 1  # gated: the prior kept, or after too many the fix restarts
            self.reinitialised += self.n_gated >= cfg.reinit_after_gated
        if self.x is None or self.n_gated >= cfg.reinit_after_gated:
            self.n_gated = 0  # (re)initialise: position and velocity from the fix
            self.x, self.P = np.zeros(N_STATE), np.zeros((N_STATE, N_STATE))
            self.x[[0, 1, 8]] = self.origin.to_ned(lat_deg, lon_deg, alt_m)
            self.x[2:4] = v_ne
            self.P[[0, 1, 8], [0, 1, 8]] = r_mat.diagonal()[:3]
            self.P[2, 2] = self.P[3, 3] = cfg.gps_velocity_sigma_mps**2
            self.P[9, 9] = cfg.vertical_velocity_prior_sigma_mps**2
            self._wind_prior()


def _fly_both(ekf: DriftEkf, arrivals) -> int:
    """Feed ``arrivals`` (in arrival order: ("cmd", t, v) or ("fix", t, lat, lon, alt, v)) to
    the filter; at every prefix in effective time, compare its estimate with the reference fed
    that prefix in time order. Returns the number of comparisons."""
    cfg = ekf.config
    effective = []
    for ev in arrivals:
        lag = cfg.command_delay_s if ev[0] == "cmd" else -cfg.gps_stamp_lag_s
        effective.append(ev[1] + lag)
    # the earliest effective time still to come after each arrival
    remaining_min = np.minimum.accumulate([math.inf, *effective[::-1]])[::-1][1:]
    ref, pending, arrived_max, compared = ReferenceEkf(ekf), [], -math.inf, 0
    for k, ev in enumerate(arrivals):
        if ev[0] == "cmd":
            v = np.asarray(ev[2], float)
            ekf.command(ev[1], v)
            pending.append((effective[k], 0, ev))
        else:
            result = ekf.update_gps(*ev[1:5], v_ned_mps=ev[5])
            assert result.status is not UpdateStatus.STALE
            if result.status is not UpdateStatus.DUPLICATE:
                pending.append((effective[k], 1, ev))
        arrived_max = max(arrived_max, effective[k])
        if arrived_max >= remaining_min[k] or not pending:
            continue  # an event still to come belongs before the ones that arrived
        for t_eff, _, e in sorted(pending, key=lambda p: (p[0], p[1])):
            if e[0] == "cmd":
                v = np.asarray(e[2], float)
                ref.command(t_eff, v[:2].copy(), float(v[2]) if v.size == 3 else None)
            else:
                ref.fix(t_eff, *e[2:5], e[5])
        pending.clear()
        if ref.x is None:
            continue
        est = ekf.estimate(ref.t_s)
        assert est.t_s == ref.t_s
        scale = max(1.0, float(np.abs(ref.x).max()))
        got = np.concatenate(
            [est.p_ne_m, est.v_ne_mps, est.drift_ne_mps, [est.p_down_m], [est.v_down_mps]]
        )
        want = ref.x[[0, 1, 2, 3, 4, 5, 8, 9]]
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * scale, err_msg=str(k))
        p_ref = 0.5 * (ref.P + ref.P.T)
        np.testing.assert_allclose(
            est.covariance, p_ref, rtol=RTOL, atol=RTOL * np.abs(p_ref).max(), err_msg=str(k)
        )
        compared += 1
    return compared


@pytest.mark.parametrize("lagged", [False, True])
def test_filter_equals_an_independent_sequential_ekf_on_the_bench_fixes(lagged):
    """The bench's 5 Hz fixes; lagged: each fix arrives after the command that followed its
    sample time, so each replays that command (the out-of-order path)."""
    ekf = DriftEkf(EkfConfig(), *bench_ekf._ORIGIN)
    v_cmd = np.array([5.0, 0.0])
    arrivals = [("cmd", 0.0, v_cmd)]
    for t, lat, lon, alt, v in bench_ekf._fixes(300, 3):
        if lagged:
            arrivals.append(("cmd", t + 0.1, v_cmd * (1.0 + 0.1 * np.sin(t))))
        arrivals.append(("fix", t, lat, lon, alt, v))
    assert _fly_both(ekf, arrivals) > 250


def test_filter_equals_an_independent_sequential_ekf_on_recorded_arducopter_telemetry():
    """tests/data/arducopter/ekf_flight.json: every GPS_RAW_INT and command of a SITL flight,
    in arrival order, through the flight's config (clipped loop, vertical commands, GPS stamp
    lag and command delay: fixes and commands replayed)."""
    mission = load_mission(ROOT / "missions" / "arducopter.toml", [])
    o = mission.origin
    cfg = ekf_config_for(mission)
    assert cfg.gps_stamp_lag_s > 0.0 and cfg.command_delay_s > 0.0
    ekf = DriftEkf(cfg, o.lat_deg, o.lon_deg, o.alt_m)
    d = json.loads(DATA.read_text())
    events = [(g[7], 1, g) for g in d["gps"]] + [(c[0], 0, c) for c in d["cmd"]]
    events += [(t, 0, None) for t in d["autopilot_s"]]
    arrivals, last_key = [], None
    for t, kind, x in sorted(events, key=lambda e: (e[0], e[1])):
        if kind == 0:
            arrivals.append(("cmd", t, np.zeros(2) if x is None else np.array(x[1:])))
        elif x[1] >= 3 and (x[0], x[2], x[3]) != last_key:  # EkfEstimator.on_record
            last_key = (x[0], x[2], x[3])
            course = math.radians(x[6] * 1e-2)
            v = x[5] * 1e-2 * np.array([math.cos(course), math.sin(course)])
            arrivals.append(("fix", x[0] * 1e-6, x[2] * 1e-7, x[3] * 1e-7, x[4] * 1e-3, v))
    assert _fly_both(ekf, arrivals) > 300
