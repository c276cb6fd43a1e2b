"""Benchmark of a replan in flight (``planning.replan.replan``): wall time versus remaining slots.

The mission's plan (default missions/paper.toml), then per remaining-slot count M a replan from a
state that lags the plan by ``--lag-slots`` (the plan's position that many slots earlier, 3 m
off, with its velocity), with the vehicle's tilt limit as the remainder's bound, as the flight
does. ``first_s`` is the first replan of that M (it also builds the casadi NLPs of size M: in a
flight every replan has a new M, so this is what a flight pays); ``median_s``/``p99_s`` over
``--repeats`` more (NLPs cached), ``median_cpu_s`` this process's CPU time; the last row
(``M = "all"``) is the median and p99 of ``first_s`` over all M.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

HELP = "replanning: median and p99 wall time of one replan of the rest of the mission"
TILT_MPS2 = 9.80665  # g tan(45 deg), as groundstation.wiring.TILT_ACCEL_MPS2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mission", type=Path, default=Path("missions/paper.toml"), help="base scenario"
    )
    parser.add_argument("--lag-slots", type=int, default=6, help="how far behind the plan")
    parser.add_argument(
        "--repeats", type=int, default=3, help="timed replans per M after the first"
    )
    parser.add_argument(
        "--from-slots", default="12,22,32,42,52,62,72,82,92", help="comma-separated first slots"
    )


def run(args: argparse.Namespace) -> list[dict]:
    import numpy as np

    from groundstation.mission import load_mission
    from groundstation.planning import plan, problem_from_mission
    from groundstation.planning.replan import replan

    problem = problem_from_mission(load_mission(args.mission))
    base = plan(problem)
    q, p, h = base.position_m, base.power_w, problem.slot_s
    rows, firsts = [], []
    for k in (int(x) for x in args.from_slots.split(",")):
        j = max(k - args.lag_slots, 1)
        state = (q[j] + np.array([3.0, 0.0]), (q[j] - q[j - 1]) / h)

        def once(k=k, state=state):
            return replan(
                problem, q, p, k, *state, catch_up_accel_mps2=TILT_MPS2, clock=time.perf_counter
            )

        t0 = time.perf_counter()
        r = once()
        first = time.perf_counter() - t0
        firsts.append(first)
        times, cpu = [], []
        for _ in range(max(1, args.repeats)):
            t0, c0 = time.perf_counter(), time.process_time()
            r = once()
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        rows.append(
            {
                "M": problem.n_slots - k,
                "from_slot": k,
                "first_s": first,
                "median_s": float(np.median(times)),
                "p99_s": float(np.percentile(times, 99)),
                "median_cpu_s": float(np.median(cpu)),
                "accepted": r.accepted,
                "gain_bps_hz": r.gain_bps_hz,
            }
        )
    rows.append(
        {
            "M": "all",
            "from_slot": "",
            "first_s": float(np.median(firsts)),
            "median_s": float(np.median(firsts)),
            "p99_s": float(np.percentile(firsts, 99)),
            "median_cpu_s": float("nan"),
            "accepted": "",
            "gain_bps_hz": float("nan"),
        }
    )
    return rows
