"""``groundstation plan MISSION [--set KEY=VALUE ...] --out PLAN.json [--plot PLAN.png]``.

PLAN.json keys (read by scripts outside the project: keep them): ``time_s`` (N), ``position_m``
(N x 2, paper frame [x, y] = [north, east] m), ``power_w`` (N), ``avg_secrecy_bps_hz``,
``objective_history``, ``method``, ``start``, ``baselines``, ``status``, ``solve_s``, plus the
context ``mission``, ``n_slots``, ``slot_s``, ``altitude_m``, ``frame``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from ..interrupts import deferred_interrupt
from ..mission import MissionError, load_mission
from .common import add_mission_arguments, fail

NAME = "plan"
HELP = "plan the secure trajectory and power schedule of a mission and write PLAN.json"
# planning.planner's METHODS, START_KINDS and DEFAULT_STARTS, here so that `plan --help` does not
# import the solvers (tests/test_cli.py checks they are the same)
METHODS = ("joint", "ao", "ao+joint")
START_KINDS = ("hover", "straight", "dp")
DEFAULT_STARTS = ("hover", "straight")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_mission_arguments(p)
    p.add_argument("--out", type=Path, required=True, metavar="PLAN.json", help="plan file")
    p.add_argument("--plot", type=Path, metavar="PLAN.png", help="also draw the plan as a PNG")
    p.add_argument(
        "--method",
        choices=METHODS,
        default="joint",
        help="joint (default: multi-start joint solve), ao (the paper's alternating scheme), "
        "ao+joint (AO, then the joint solve from its result)",
    )
    p.add_argument(
        "--starts",
        default=",".join(DEFAULT_STARTS),
        help=f"comma-separated starts among {', '.join(START_KINDS)} "
        f"(default {','.join(DEFAULT_STARTS)})",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _json_default(x: object) -> object:
    return None if isinstance(x, float) and not math.isfinite(x) else str(x)


def run(args: argparse.Namespace) -> int:
    from ..planning import PlanError, plan, problem_from_mission

    try:
        mission = load_mission(args.mission, args.set)
        problem = problem_from_mission(mission)
        starts = tuple(s.strip() for s in args.starts.split(",") if s.strip())
        bad = [s for s in starts if s not in START_KINDS]
        if bad or not starts:
            raise PlanError(f"--starts {args.starts!r}: expected a comma list of {START_KINDS}")
    except (MissionError, PlanError) as e:
        return fail(e)

    def progress(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    with deferred_interrupt():
        result = plan(
            problem, method=args.method, starts=starts, progress=progress, clock=time.perf_counter
        )
    out = {
        **result.to_dict(),
        "mission": mission.name,
        "n_slots": problem.n_slots,
        "slot_s": problem.slot_s,
        "altitude_m": problem.altitude_m,
        "frame": "paper [x, y] = [north, east] m, altitude_m above the ground nodes",
    }
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1, default=_json_default) + "\n")
        if args.plot is not None:
            from ..figures.planner import plot_plan

            plot_plan(problem, result, args.plot)
    except OSError as e:
        return fail(e)
    b = result.baselines
    worst = (  # eavesdroppers known only to discs: what the plan guarantees (docs/planning.md)
        f"worst case {result.avg_worst_case_secrecy_bps_hz:.4f} bps/Hz, at the centres "
        if any(r > 0 for _, r in problem.eves)
        else ""
    )
    print(
        f"{mission.name}: average secrecy {worst}{result.avg_secrecy_bps_hz:.4f} bps/Hz "
        f"({result.method}, start {result.start}, {result.status}, {result.solve_s:.2f} s); "
        f"straight flight {b['straight_equal_power']:.4f}, hover bound "
        f"{b['hover_upper_bound']:.4f}; wrote {args.out}"
    )
    return 0
