"""Benchmark of the drift EKF: wall time of one predict + update (a 5 Hz GPS fix with velocity).

Rows: ``in_order`` (the fix arrives after the previous one: one predict, one update) and
``lagged`` (the fix arrives after the 10 Hz command that followed its sample time, as with
the simulator's 100 ms GPS lag: the command is replayed after the update), each a whole
``DriftEkf.update_gps``; then filterpy's own steps timed apart on the same fixes in order,
``filterpy_predict`` (``DriftFilter.predict``: the process model's f, F, Q and P = F P F' + Q)
and ``filterpy_update`` (``ExtendedKalmanFilter.update`` with the fix's linearisation, made
outside the timed call). Times are per call, in microseconds, over ``--fixes`` fixes after
``--warmup`` ones: wall (perf_counter) and the thread's CPU time (thread_time, less sensitive
to other processes on a loaded machine).
"""

from __future__ import annotations

import argparse
import math
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the numerical imports are made by the functions that run (fast --help)
    import numpy as np

HELP = "drift EKF: median and p99 of one predict + update (GPS fix with velocity)"

_ORIGIN = (-35.363261, 149.165230, 584.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fixes", type=int, default=2000, help="timed fixes per row")
    parser.add_argument("--warmup", type=int, default=50, help="untimed fixes first")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic fixes")


def _fixes(n: int, seed: int) -> list[tuple[float, float, float, float, np.ndarray]]:
    """Noisy fixes of a vehicle flying 5 m/s north at 30 m, 5 Hz."""
    import numpy as np

    from groundstation.frames import LocalFrame

    frame = LocalFrame(lat_deg=_ORIGIN[0], lon_deg=_ORIGIN[1], alt_m=_ORIGIN[2])
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = 0.2 * k
        p = np.array([5.0 * t, 0.0, -30.0]) + rng.normal(0.0, [1.0, 1.0, 1.5])
        lat, lon, alt = frame.to_geodetic(p[0], p[1], p[2])
        v = np.array([5.0, 0.0]) + rng.normal(0.0, 0.1, 2)
        out.append((t, float(lat), float(lon), float(alt), v))
    return out


class _Timer:
    """Wall and thread-CPU time of the calls made inside ``with timer:`` blocks."""

    def __init__(self) -> None:
        self.wall_us: list[float] = []
        self.cpu_us: list[float] = []

    def __enter__(self) -> None:
        self._c0 = time.thread_time_ns()
        self._t0 = time.perf_counter_ns()

    def __exit__(self, *_exc) -> None:
        dt_ns = time.perf_counter_ns() - self._t0
        dc_ns = time.thread_time_ns() - self._c0
        self.wall_us.append(dt_ns * 1e-3)
        self.cpu_us.append(dc_ns * 1e-3)

    def row(self, name: str, warmup: int) -> dict:
        return _row(name, self.wall_us[warmup:], self.cpu_us[warmup:])


def _time_row(name: str, lag: bool, fixes, warmup: int) -> dict:
    import numpy as np

    from groundstation.estimation import DriftEkf, EkfConfig

    ekf = DriftEkf(EkfConfig(), *_ORIGIN)
    v_cmd = np.array([5.0, 0.0])
    timer = _Timer()
    ekf.command(0.0, v_cmd)
    for t, lat, lon, alt, v in fixes:
        if lag:
            ekf.command(t + 0.1, v_cmd)
        with timer:
            ekf.update_gps(t, lat, lon, alt, v_ned_mps=v)
    return timer.row(name, warmup)


def _time_filterpy_steps(fixes, warmup: int) -> list[dict]:
    """filterpy's predict and update of one DriftFilter stepped through the fixes in order,
    from the state DriftEkf initialises from the first one."""
    import numpy as np

    from groundstation.estimation import DriftEkf, EkfConfig
    from groundstation.estimation.ekf import DriftFilter, Interval, fix_jacobian, fix_prediction
    from groundstation.estimation.linear import linear_model
    from groundstation.estimation.measurement import R, linearise, measured_z

    cfg = EkfConfig()
    ekf = DriftEkf(cfg, *_ORIGIN)
    v_cmd = np.array([5.0, 0.0])
    ekf.command(0.0, v_cmd)
    t_prev, lat, lon, alt, v = fixes[0]
    ekf.update_gps(t_prev, lat, lon, alt, v_ned_mps=v)
    est = ekf.estimate(t_prev)
    kf = DriftFilter()
    kf.x, kf.P = est.state, est.covariance
    kf.x[6:8] = 0.0  # the turbulence (not reported by the estimate): its prior mean
    r_mat = R(cfg.gps_horizontal_sigma_m, cfg.gps_vertical_sigma_m, cfg.gps_velocity_sigma_mps, 2)
    predict, update = _Timer(), _Timer()
    for t, lat, lon, alt, v in fixes[1:]:
        dt_s = t - t_prev
        u = Interval(v_cmd, None, dt_s, cfg, linear_model(dt_s, cfg))
        with predict:
            kf.predict(u)
        geo = (math.radians(lat), math.radians(lon), alt)
        z = measured_z(geo, ekf.origin, v)
        lin = linearise(kf.x, ekf.origin, 2, geo)
        with update:
            kf.update(z, fix_jacobian, fix_prediction, R=r_mat, args=(lin,), hx_args=(lin,))
        t_prev = t
    return [predict.row("filterpy_predict", warmup), update.row("filterpy_update", warmup)]


def _row(name: str, wall_us: list[float], cpu_us: list[float]) -> dict:
    import numpy as np

    arr = np.array(wall_us)
    cpu = np.array(cpu_us)
    return {
        "name": name,
        "median_us": float(np.median(arr)),
        "p99_us": float(np.percentile(arr, 99)),
        "mean_us": float(arr.mean()),
        "cpu_median_us": float(np.median(cpu)),
        "cpu_p99_us": float(np.percentile(cpu, 99)),
        "n": int(arr.size),
    }


def run(args: argparse.Namespace) -> list[dict]:
    n = int(args.fixes) + int(args.warmup)
    if n <= int(args.warmup) or int(args.warmup) < 0:
        raise ValueError(f"--fixes = {args.fixes!r}: expected >= 1 (and --warmup >= 0)")
    fixes = _fixes(n + 1, int(args.seed))  # filterpy's steps start from the first fix
    rows = [
        _time_row("in_order", False, fixes[:n], int(args.warmup)),
        _time_row("lagged", True, fixes[:n], int(args.warmup)),
        *_time_filterpy_steps(fixes, int(args.warmup)),
    ]
    for r in rows:
        if not math.isfinite(r["median_us"]):
            raise RuntimeError(f"bench row {r['name']}: no timing")
    return rows
