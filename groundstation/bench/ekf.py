"""Benchmark of the drift EKF: wall time of one predict + update (a 5 Hz GPS fix with velocity).

Rows: ``in_order`` (the fix arrives after the previous one: one predict, one update) and
``lagged`` (the fix arrives after the 10 Hz command that followed its sample time, as with
the simulator's 100 ms GPS lag: the command is replayed after the update). Times are per fix,
in microseconds, over ``--fixes`` fixes after ``--warmup`` ones: wall (perf_counter) and the
thread's CPU time (thread_time, less sensitive to other processes on a loaded machine).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from groundstation.estimation import DriftEkf, EkfConfig
from groundstation.frames import LocalFrame

HELP = "drift EKF: median and p99 of one predict + update (GPS fix with velocity)"

_ORIGIN = (-35.363261, 149.165230, 584.0)
_FRAME = LocalFrame(lat_deg=_ORIGIN[0], lon_deg=_ORIGIN[1], alt_m=_ORIGIN[2])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fixes", type=int, default=2000, help="timed fixes per row")
    parser.add_argument("--warmup", type=int, default=50, help="untimed fixes first")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic fixes")


def _fixes(n: int, seed: int) -> list[tuple[float, float, float, float, np.ndarray]]:
    """Noisy fixes of a vehicle flying 5 m/s north at 30 m, 5 Hz."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = 0.2 * k
        p = np.array([5.0 * t, 0.0, -30.0]) + rng.normal(0.0, [1.0, 1.0, 1.5])
        lat, lon, alt = _FRAME.to_geodetic(p[0], p[1], p[2])
        v = np.array([5.0, 0.0]) + rng.normal(0.0, 0.1, 2)
        out.append((t, float(lat), float(lon), float(alt), v))
    return out


def _time_row(name: str, lag: bool, fixes, warmup: int) -> dict:
    ekf = DriftEkf(EkfConfig(), *_ORIGIN)
    v_cmd = np.array([5.0, 0.0])
    times_us, cpu_us = [], []
    ekf.command(0.0, v_cmd)
    for i, (t, lat, lon, alt, v) in enumerate(fixes):
        if lag:
            ekf.command(t + 0.1, v_cmd)
        c0 = time.thread_time_ns()
        t0 = time.perf_counter_ns()
        ekf.update_gps(t, lat, lon, alt, v_ned_mps=v)
        dt_ns = time.perf_counter_ns() - t0
        dc_ns = time.thread_time_ns() - c0
        if i >= warmup:
            times_us.append(dt_ns * 1e-3)
            cpu_us.append(dc_ns * 1e-3)
    arr = np.array(times_us)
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
    fixes = _fixes(n, int(args.seed))
    rows = [
        _time_row("in_order", False, fixes, int(args.warmup)),
        _time_row("lagged", True, fixes, int(args.warmup)),
    ]
    for r in rows:
        if not math.isfinite(r["median_us"]):
            raise RuntimeError(f"bench row {r['name']}: no timing")
    return rows
