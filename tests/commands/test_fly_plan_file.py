"""`fly --plan PLAN.json`: a plan file flies only within the mission's own limits (issue 10)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from flying import PAPER, ROOT, fly, fly_command


def _plan(tmp_path, *sets: str):
    out = tmp_path / "plan.json"
    args = [sys.executable, "-m", "groundstation", "plan", str(PAPER), "--out", str(out), "--quiet"]
    for s in sets:
        args += ["--set", s]
    r = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def _fly_quietly(logs, plan) -> subprocess.CompletedProcess:
    return subprocess.run(
        fly_command(logs, "--plan", str(plan), "--quiet"),
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def test_the_papers_plan_is_refused_by_the_feasible_mission_and_flies_on_the_papers(tmp_path):
    plan = _plan(tmp_path, "planner.accel_max_mps2=inf")  # the paper's problem: no limit
    assert json.loads(plan.read_text())["accel_max_mps2"] is None  # JSON's spelling of inf
    logs = tmp_path / "logs"
    r = _fly_quietly(logs, plan)
    assert r.returncode == 2, r.stdout + r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line, line
    assert "violates this mission's limits (force_mps2 by" in line
    assert "planner.accel_max_mps2 = 9" in line and "planner.accel_max_mps2=inf" in line
    assert not logs.exists() or not any(logs.iterdir())  # nothing half-written
    # the same file on the paper's problem flies
    r, _, s = fly(logs, "--plan", str(plan), "--set", "planner.accel_max_mps2=inf", "--quiet")
    assert r.returncode == 0 and s["status"] == "completed", r.stdout + r.stderr
    assert abs(s["avg_secrecy_planned_bps_hz"] - 2.9398) < 1e-3


def _processes_using(path) -> list[int]:
    """Processes with an open file under ``path`` (the child vehicle's log is one)."""
    pids = []
    for fd_dir in Path("/proc").glob("[0-9]*/fd"):
        try:
            if any(str(path) in os.readlink(fd) for fd in fd_dir.iterdir()):
                pids.append(int(fd_dir.parent.name))
        except OSError:
            continue
    return pids


def test_a_refused_plan_stops_the_early_child_and_leaves_nothing(tmp_path):
    """``fly`` starts its child vehicle before it plans (docs/performance.md): a plan refused
    afterwards still ends in the one-line error, the child reaped, no run directory left."""
    bad = tmp_path / "plan.json"
    bad.write_text(
        json.dumps(
            {
                "time_s": [0.0],
                "position_m": [[0.0, 0.0]],
                "power_w": [1.0],
                "avg_secrecy_bps_hz": 1.0,
            }
        )
    )
    logs = tmp_path / "logs"
    r = _fly_quietly(logs, bad)
    assert r.returncode == 2, r.stdout + r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line, line
    assert "holds 1 slots, expected 120" in line
    assert logs.is_dir() and not any(logs.iterdir())  # its run directory was made, then removed
    assert _processes_using(logs) == []


def test_a_mission_flown_again_flies_its_cached_plan_and_the_same_flight(tmp_path):
    """The second flight of the same mission takes the plan from the cache and flies what the
    first flew; ``--no-plan-cache`` plans anew (the keys that leave the plan alone: the unit
    tests of tests/test_plan_cache.py)."""
    cache = tmp_path / "plans"
    env = {**os.environ, "GROUNDSTATION_PLAN_CACHE": str(cache)}

    def flight(logs, *extra):
        r = subprocess.run(
            fly_command(tmp_path / logs, *extra),
            capture_output=True,
            text=True,
            timeout=240,
            cwd=ROOT,
            env=env,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        (run,) = (tmp_path / logs).iterdir()
        plan_line = next(ln for ln in r.stdout.splitlines() if ln.startswith("plan: "))
        return plan_line, json.loads((run / "summary.json").read_text())

    line1, s1 = flight("first")
    (entry,) = cache.glob("*.json")
    line2, s2 = flight("again")
    assert "from the plan cache" not in line1 and "from the plan cache" in line2, (line1, line2)
    assert entry.stat().st_size > 0 and list(cache.glob("*.json")) == [entry]
    for k in ("plan_method", "plan_avg_secrecy_bps_hz", "tracking_rmse_m", "ekf_rmse_m"):
        assert s2[k] == s1[k], k
    written = entry.stat().st_mtime_ns
    line3, s3 = flight("anew", "--no-plan-cache")
    assert "from the plan cache" not in line3 and s3["tracking_rmse_m"] == s1["tracking_rmse_m"]
    assert entry.stat().st_mtime_ns == written  # neither read nor written
