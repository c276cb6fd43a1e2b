"""Benchmark of the tracking MPC in a realistic closed loop, against a naive rebuild-every-step QP.

The loop: the paper-like 60 s plan (fly, hover near Bob, fly on; 0.5 s slots, peak 28 m/s)
resampled at 10 Hz by linear interpolation, flown by the lag vehicle of
``groundstation.control.plant`` (kp 2 1/s, drag 0.3 1/s, 5 m/s^2) in a 5 m/s crosswind with
seeded first-order turbulence; the controller sees the true position (no estimator here).

Every step is an OSQP solve. Per step and horizon N1 it times ``MpcController.solve`` (update
of the linear term and bounds, warm-started OSQP solve, constraint check, extraction of the
command and the predicted path) on the wall clock and on the thread's CPU clock (the machine is
shared: wall-clock tails include preemption by other processes, the CPU clock does not), and
reports OSQP's own run time per step (``osqp_median_us``, ``osqp_p99_us``: ``info.run_time``),
the rest of the step (``overhead_*``: wall minus OSQP, the Python around it) and the totals over
the flight (``total_step_ms``, ``total_osqp_ms``). On the same states it times the naive
baseline: build the condensed QP and its constraints from scratch, set up OSQP, solve, extract
(same settings, R3 reused), after the loop on the recorded states (``--naive-interleaved``:
inside the loop, between the steps; its milliseconds of QP building evict the caches, and every
timed step after it then runs cold). Times in microseconds unless named otherwise.
``osqp_solves`` counts the steps OSQP solved, ``fallbacks`` the steps whose command is not a
converged solution (``early_stops`` of them: a feasible iterate at the iteration or time
limit); iterations and these counts do not depend on the machine's load (with
``--time-limit-s 0``). ``tracking_rmse_m`` is the true position against the reference.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the numerical imports are made by the functions that run (fast --help)
    import numpy as np

    from groundstation.control.mpc import MpcConfig

HELP = "tracking MPC: median and p99 per step (warm OSQP) vs naive rebuild, N1 in 5/10/20/30"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--horizons", type=int, nargs="+", default=[5, 10, 20, 30], help="horizons N1 to time"
    )
    parser.add_argument("--duration-s", type=float, default=60.0, help="plan duration (s)")
    parser.add_argument("--wind-mps", type=float, default=5.0, help="steady crosswind (m/s)")
    parser.add_argument("--turbulence-mps", type=float, default=1.0, help="turbulence std (m/s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the turbulence")
    parser.add_argument(
        "--offset-free",
        action="store_true",
        help="feed the drift (true velocity minus command) to the MPC as a known disturbance",
    )
    parser.add_argument(
        "--naive-every", type=int, default=1, help="time the naive baseline every K-th step"
    )
    parser.add_argument(
        "--naive-interleaved",
        action="store_true",
        help="time the naive baseline inside the loop, between the controller's steps (its ms "
        "of QP building evict the caches, which then slows every timed step); default: after "
        "the loop, on the same recorded states",
    )
    parser.add_argument(
        "--model",
        choices=("paper", "lag"),
        default="paper",
        help="prediction model (lag: state [q; v; v_prev], demand rows up to 12 m/s^2; no naive "
        "baseline, its naive_* fields are NaN; --offset-free feeds the true wind)",
    )

    def _seconds_at_least_zero(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value >= 0.0):
            raise argparse.ArgumentTypeError(f"{text!r}: expected seconds >= 0 (0 = no limit)")
        return value

    parser.add_argument(
        "--time-limit-s",
        type=_seconds_at_least_zero,
        default=None,
        metavar="S",
        help="OSQP's wall-time limit per solve (MpcConfig.time_limit_s, default 0.01 as flown; "
        "0 = none: the same steps whatever the machine's load)",
    )


def _wind_series(n: int, dt_s: float, mean_mps, std_mps: float, seed: int) -> np.ndarray:
    """Steady wind plus first-order Gauss-Markov turbulence (time constant 2 s), (n, 2) m/s."""
    import numpy as np

    rng = np.random.default_rng(seed)
    a = np.exp(-dt_s / 2.0)
    w = np.zeros((n, 2))
    g = np.zeros(2)
    for k in range(n):
        g = a * g + np.sqrt(1.0 - a * a) * std_mps * rng.normal(size=2)
        w[k] = mean_mps + g
    return w


def _naive_step(config: MpcConfig, r3: np.ndarray, x_hat, ref_window, d) -> np.ndarray:
    """The baseline: the QP built and set up from scratch, solved cold; returns the command."""
    import osqp

    from groundstation.control.mpc import build_problem, osqp_settings

    qp, form, cons, p_upper, a = build_problem(config, r3)
    l, u = cons.bounds(x_hat[2:])
    solver = osqp.OSQP()
    solver.setup(p_upper, form.gradient(x_hat, ref_window, d), a, l, u, **osqp_settings(config))
    plan = form.increments(solver.solve(raise_error=False).x, x_hat[2:])
    qp.predict(x_hat, plan, d)
    return x_hat[2:] + plan[0]


def _row(horizon: int, args, ref, wind) -> dict:
    import numpy as np

    from groundstation.control.mpc import MpcConfig, MpcController
    from groundstation.control.plant import LagVehicle

    lag = getattr(args, "model", "paper") == "lag"
    t_lim = getattr(args, "time_limit_s", None)
    limit = {} if t_lim is None else {"time_limit_s": t_lim}
    if lag:  # as adapters.mpc_config_for sets it up for missions/paper.toml (1.5 x 8 m/s^2)
        config = MpcConfig(
            horizon=horizon, model="lag", demand_max_mps2=12.0, accel_polygon_sides=16, **limit
        )
    else:
        config = MpcConfig(horizon=horizon, **limit)
    controller = MpcController(config)
    vehicle = LagVehicle()
    p, v, v_cmd = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    wall_us, cpu_us, naive_us, iterations, err, osqp_us = [], [], [], [], [], []
    early = 0
    interleaved = bool(getattr(args, "naive_interleaved", False))
    naive_states: list[tuple] = []
    for k in range(ref.n_samples - 1):
        if lag:
            x_hat = np.concatenate([p, v, v_cmd])
            window = ref.ground_window(k, horizon)
            d = wind[k] if args.offset_free else None
        else:
            x_hat = np.concatenate([p, v_cmd])
            window = ref.window(k, horizon)
            d = v - v_cmd if args.offset_free else None
        c0 = time.thread_time_ns()
        t0 = time.perf_counter_ns()
        sol = controller.solve(x_hat, window, d)
        t1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
        wall_us.append((t1 - t0) * 1e-3)
        cpu_us.append((c1 - c0) * 1e-3)
        iterations.append(sol.iterations)
        osqp_us.append(sol.solve_s * 1e6)
        early += sol.status.stopped_early
        if k % args.naive_every == 0 and not lag:
            if interleaved:
                t2 = time.perf_counter_ns()
                _naive_step(config, controller.r3, x_hat, window, d)
                naive_us.append((time.perf_counter_ns() - t2) * 1e-3)
            else:
                naive_states.append((x_hat, window, d))
        v_cmd = sol.v_cmd_mps
        p, v = vehicle.step(p, v, v_cmd, wind[k], config.dt_s)
        err.append(float(np.linalg.norm(p - ref.p_m[k + 1])))
    for x_hat, window, d in naive_states:  # the baseline on the same states, after the loop
        t2 = time.perf_counter_ns()
        _naive_step(config, controller.r3, x_hat, window, d)
        naive_us.append((time.perf_counter_ns() - t2) * 1e-3)
    wall, cpu, naive, osqp_run = map(np.array, (wall_us, cpu_us, naive_us, osqp_us))
    outside = wall - osqp_run  # everything but OSQP's own solve: the Python around it
    return {
        "horizon": horizon,
        "naive_interleaved": interleaved,
        "median_us": float(np.median(wall)),
        "p99_us": float(np.percentile(wall, 99)),
        "cpu_median_us": float(np.median(cpu)),
        "cpu_p99_us": float(np.percentile(cpu, 99)),
        "osqp_median_us": float(np.median(osqp_run)),
        "osqp_p99_us": float(np.percentile(osqp_run, 99)),
        "overhead_median_us": float(np.median(outside)),
        "overhead_p99_us": float(np.percentile(outside, 99)),
        "total_step_ms": float(wall.sum() * 1e-3),
        "total_osqp_ms": float(osqp_run.sum() * 1e-3),
        "naive_median_us": float(np.median(naive)) if len(naive) else float("nan"),
        "naive_p99_us": float(np.percentile(naive, 99)) if len(naive) else float("nan"),
        "speedup": float(np.median(naive) / np.median(wall)) if len(naive) else float("nan"),
        "iterations_median": float(np.median(iterations)),
        "iterations_p99": float(np.percentile(iterations, 99)),
        "osqp_solves": controller.osqp_solves,
        "fallbacks": controller.fallbacks,
        "early_stops": int(early),
        "steps": len(wall),
        "tracking_rmse_m": float(np.sqrt(np.mean(np.square(err)))),
    }


def run(args: argparse.Namespace) -> list[dict]:
    """One row per horizon (see the module docstring)."""
    import numpy as np

    from groundstation.control.mpc import MpcConfig
    from groundstation.control.reference import resample_plan
    from groundstation.control.scenarios import paper_like_plan

    if args.naive_every < 1:
        raise ValueError(f"--naive-every: got {args.naive_every!r}, expected an integer >= 1")
    dt_s = MpcConfig().dt_s
    t_plan, p_plan = paper_like_plan(duration_s=args.duration_s)
    ref = resample_plan(t_plan, p_plan, dt_s)
    wind = _wind_series(
        ref.n_samples, dt_s, np.array([0.0, args.wind_mps]), args.turbulence_mps, args.seed
    )
    return [_row(h, args, ref, wind) for h in args.horizons]
