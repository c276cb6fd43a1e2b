"""`groundstation bench sweep --json`: one row per worker count with the figures it names (the
speed itself is the benchmark's to print, not a test's to assert)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_sweep_prints_a_row_per_worker_count():
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "bench", "sweep", "--seeds", "2", "--json"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [row["workers"] for row in rows] == [1, 2]
    for row in rows:
        assert row["missions"] == row["completed"] == 2
        assert abs(row["missions_per_s"] - 2 / row["wall_s"]) < 1e-3 and row["missions_per_s"] > 0
        assert 0 < row["run_wall_median_s"] <= row["run_wall_p99_s"] <= row["wall_s"]
        # a flight is two processes: the CPU time must at least be there, and is counted
        assert row["flight_cpu_s_per_mission"] > 0.5 and row["cpu_s"] > 1.0
        assert row["load_avg_1m_start"] >= 0
        # every flight held the CPU wake-up latency request, or says why not (cpu_latency.py)
        writable = os.access("/dev/cpu_dma_latency", os.W_OK)
        assert (
            row["cpu_latency_hold"] == "held"
            if writable
            else "unavailable" in row["cpu_latency_hold"]
        )
        # every process of the sweep is counted, and ours are part of the machine's busy cores
        assert row["cpu_s_per_mission"] >= row["flight_cpu_s_per_mission"]
        assert abs(row["cores_busy"] - row["cpu_s"] / row["wall_s"]) < 0.01
        assert 0 < row["workers_busy"] <= 1.0
        # /proc/stat counts in clock ticks (10 ms): ours may exceed the machine's by that much
        assert row["cores_busy"] <= row["machine_cores_busy"] + 0.1
        assert row["machine_cores_busy"] <= os.cpu_count() + 0.05
    assert abs(rows[1]["scaling"] - rows[1]["missions_per_s"] / rows[0]["missions_per_s"]) < 2e-3
    # the CPU ceiling of 2 workers: the cores over what one worker kept busy, at most 2
    ncpu = os.cpu_count()
    assert abs(rows[1]["cpu_ceiling_scaling"] - min(2, ncpu / rows[0]["cores_busy"])) < 2e-3
