"""Lockstep flight speed: ``groundstation bench lockstep [--runs N] [--mission M] [--set K=V]
[--json]``.

Plans the mission once (``groundstation plan``), then flies it ``--runs`` times with that plan
(``groundstation fly MISSION --plan PLAN.json``: the planner's time is not in the figures), each a
fresh process pair (the ground station and its child sim-vehicle) with the full recording. Prints
the median and p99 over the runs of the summary's ``wall_s``, the median and worst ``speedup`` (simulated seconds
per wall second of the flight), the CPU time (user + system) of the whole command, the child
vehicle included, and the load average; and the flight's figures, which must not change from run
to run (lockstep is deterministic): ``identical`` says whether they did not. The flights hold the
CPU wake-up latency request as ``fly`` does (``cpu_latency_hold`` says what they got);
``--no-cpu-latency-hold`` flies without it. ``--set KEY=VALUE`` (repeatable) is passed to every
``plan`` and ``fly`` (``--set link.loss_pct=20 --set link.latency_ms=100``: the lossy link).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from ..commands.common import add_set_argument

HELP = "lockstep flight: median and p99 of wall time, speed-up and CPU per flight (paper mission)"

ROOT = Path(__file__).resolve().parents[2]
FIGURES = (
    "tracking_rmse_m",
    "avg_secrecy_flown_bps_hz",
    "ekf_rmse_m",
    "mission_ticks",
    "sim_s",
)  # what lockstep makes deterministic (telemetry_received is not: wall-clock heartbeats count)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=5, help="flights to time")
    parser.add_argument(
        "--mission", type=Path, default=Path("missions/paper.toml"), help="mission to fly"
    )
    add_set_argument(parser, "override a mission key for plan and fly, e.g. --set link.loss_pct=20")
    parser.add_argument(
        "--no-cpu-latency-hold",
        action="store_true",
        help="fly without the CPU wake-up latency request (fly --no-cpu-latency-hold)",
    )


def _p99(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(0.99 * (len(xs) - 1)))]


def _gs(*args: str) -> list[str]:
    return [sys.executable, "-m", "groundstation", *args]


def run(args: argparse.Namespace) -> list[dict]:
    walls, speedups, cpus, loads, figures, holds = [], [], [], [], [], []
    sets = [a for kv in args.set for a in ("--set", kv)]
    with tempfile.TemporaryDirectory() as d:
        plan = Path(d) / "plan.json"
        r = subprocess.run(
            _gs("plan", str(args.mission), *sets, "--out", str(plan), "--quiet"),
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            raise RuntimeError(f"plan: {r.stderr.strip()}")
        for i in range(args.runs):
            log_dir = Path(d) / f"run{i}"
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            r = subprocess.run(
                _gs(
                    "fly",
                    str(args.mission),
                    "--plan",
                    str(plan),
                    "--log-dir",
                    str(log_dir),
                    "--quiet",
                    *sets,
                    *(["--no-cpu-latency-hold"] if args.no_cpu_latency_hold else []),
                ),
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            if r.returncode != 0:
                raise RuntimeError(f"fly: exit {r.returncode}: {r.stderr.strip()[-300:]}")
            s = json.loads(Path(r.stdout.strip().splitlines()[-1]).read_text())
            walls.append(s["wall_s"])
            speedups.append(s["speedup"])
            cpus.append((after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime))
            loads.append(os.getloadavg()[0])
            figures.append({k: s[k] for k in FIGURES})
            holds.append(s["cpu_latency_hold"])
    return [
        {
            "runs": args.runs,
            "wall_s_median": statistics.median(walls),
            "wall_s_p99": _p99(walls),
            "speedup_median": statistics.median(speedups),
            "speedup_min": min(speedups),
            "cpu_s_median": statistics.median(cpus),
            "cpu_s_p99": _p99(cpus),
            "load_avg_1min": statistics.median(loads),
            "identical": all(f == figures[0] for f in figures),
            # "held" in every run, or each distinct outcome (fly --cpu-latency-hold)
            "cpu_latency_hold": "; ".join(sorted(set(holds))),
            **figures[0],
        }
    ]
