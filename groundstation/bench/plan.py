"""Benchmark of the planner: wall time of a whole ``plan()`` (all starts) versus duration.

Rows: ``duration_s``, ``n_slots``, ``median_s`` and ``p99_s`` over ``--repeats`` plans after one
untimed warm-up plan (the first plan of a given N also builds the casadi NLPs: ``cold_s``),
``median_cpu_s`` (CPU time of this process: less sensitive to other load on the machine), and
the plan's ``avg_secrecy_bps_hz``, ``method``, ``start`` and the vehicle limits it met
(``model``, ``accel_max_mps2``, ``end_at_rest``). Scenario: the mission file (default
missions/paper.toml: within the vehicle's limits) with ``--set`` overrides (e.g.
``planner.accel_max_mps2=inf``: the paper's problem) and ``mission.duration_s`` overridden.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..commands.common import add_set_argument

HELP = "planner: median and p99 wall time of a whole plan (all starts) versus duration"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mission", type=Path, default=Path("missions/paper.toml"), help="base scenario"
    )
    parser.add_argument(
        "--durations",
        default="60,100,150,200,300",
        help="comma-separated durations in s (default 60,100,150,200,300)",
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed plans per duration")
    parser.add_argument("--method", choices=("joint", "ao", "ao+joint"), default="joint")
    add_set_argument(parser, "mission override, e.g. planner.accel_max_mps2=inf")


def run(args: argparse.Namespace) -> list[dict]:
    import numpy as np

    from groundstation.mission import load_mission
    from groundstation.planning import plan, problem_from_mission

    rows = []
    for d in (float(x) for x in args.durations.split(",")):
        mission = load_mission(args.mission, [*args.set, f"mission.duration_s={d}"])
        problem = problem_from_mission(mission)
        t0 = time.perf_counter()
        r = plan(problem, method=args.method, clock=time.perf_counter)
        cold = time.perf_counter() - t0
        times, cpu = [], []
        for _ in range(max(1, args.repeats)):
            t0, c0 = time.perf_counter(), time.process_time()
            r = plan(problem, method=args.method, clock=time.perf_counter)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        rows.append(
            {
                "duration_s": d,
                "n_slots": problem.n_slots,
                "median_s": float(np.median(times)),
                "p99_s": float(np.percentile(times, 99)),
                "median_cpu_s": float(np.median(cpu)),
                "cold_s": cold,
                "repeats": len(times),
                "avg_secrecy_bps_hz": r.avg_secrecy_bps_hz,
                "method": r.method,
                "start": r.start,
                "model": problem.model,
                "accel_max_mps2": problem.accel_max_mps2 if problem.dynamic else None,
                "end_at_rest": problem.end_at_rest,
            }
        )
    return rows
