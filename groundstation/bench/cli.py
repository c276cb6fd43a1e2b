"""Start-up of the command line: ``groundstation bench cli [--repeats N] [--json]``.

Runs each ``--help`` (``groundstation``, every command, every bench target and figure,
``sim-vehicle``) as a fresh process, ``--repeats`` times, and prints per command the median and
p99 wall time and the median CPU time (user + system of the child, which survives a loaded
machine). The row ``fly: to planning`` is ``groundstation fly missions/paper.toml --plan
MISSING.json``: it exits when the planning step reads its plan file, so its time is how long
``fly`` takes to start planning (aim: 0.5 s; every ``--help``: 0.3 s).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HELP = "command-line start-up: median and p99 of every --help, and of fly until it plans"

ROOT = Path(__file__).resolve().parents[2]
HELP_AIM_S = 0.3
PLAN_AIM_S = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=10, help="runs of each command")


def _commands() -> list[tuple[str, list[str], float]]:
    from groundstation import bench, cli, commands, figures

    gs = [sys.executable, "-m", "groundstation"]
    rows = [("groundstation --help", [*gs, "--help"], HELP_AIM_S)]
    rows += [(f"{c} --help", [*gs, c, "--help"], HELP_AIM_S) for c in cli._COMMANDS]
    for group, pkg in (("bench", bench), ("figures", figures)):
        rows += [
            (f"{group} {n} --help", [*gs, group, n, "--help"], HELP_AIM_S) for n in cli._names(pkg)
        ]
    rows.append(("sim-vehicle --help", [sys.executable, "-m", "sim_vehicle", "--help"], HELP_AIM_S))
    del commands
    return rows


def _time(argv: list[str], expect_rc: int) -> tuple[float, float]:
    """(wall s, CPU s of the child) of one run."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, cwd=ROOT, timeout=120)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != expect_rc:
        raise RuntimeError(f"{' '.join(argv)}: exit {r.returncode}: {r.stderr.decode()[-300:]}")
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return wall, cpu


def _row(name: str, argv: list[str], aim_s: float, repeats: int, expect_rc: int = 0) -> dict:
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = _time(argv, expect_rc)
        walls.append(w)
        cpus.append(c)
    walls.sort()
    return {
        "command": name,
        "runs": repeats,
        "median_s": statistics.median(walls),
        "p99_s": walls[min(len(walls) - 1, round(0.99 * (len(walls) - 1)))],
        "cpu_median_s": statistics.median(cpus),
        "aim_s": aim_s,
        "load_avg_1min": os.getloadavg()[0],
    }


def run(args: argparse.Namespace) -> list[dict]:
    rows = [_row(n, a, aim, args.repeats) for n, a, aim in _commands()]
    with tempfile.TemporaryDirectory() as d:
        missing = str(Path(d) / "missing.json")
        argv = [sys.executable, "-m", "groundstation", "fly", "missions/paper.toml", "--plan"]
        rows.append(_row("fly: to planning", [*argv, missing], PLAN_AIM_S, args.repeats, 2))
    return rows
