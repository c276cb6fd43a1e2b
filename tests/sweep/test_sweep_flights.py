"""`groundstation sweep` with real loopback lockstep flights (short missions): the same flights as
`groundstation fly`, failures recorded with their reason, and a 50-seed sweep that resumes after
Ctrl-C with its table complete."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pandas as pd
import psutil
import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper.toml"
# A 10 s mission at 20 m whose end is 141 m from its start: 47 s simulated, about 2 s of flight.
SHORT = ["mission.duration_s=10", "scene.end_m=[400.0, 100.0]", "mission.altitude_m=20"]
# Figures of a flight that depend only on the mission and the seed (tests/test_fly_loopback.py)
DETERMINISTIC = (
    "status",
    "tracking_rmse_m",
    "ekf_rmse_m",
    "ekf_nees_mean",
    "avg_secrecy_planned_bps_hz",
    "avg_secrecy_flown_bps_hz",
    "mission_start_sim_s",
    "mission_ticks",
    "setpoints_sent",
    "sim_s",
    "landed",
    "disarmed",
)


def _spec(tmp_path: Path, name: str, body: str) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(f'mission = "{PAPER}"\nset = {json.dumps(SHORT)}\n{body}')
    return p


def _sweep(spec: Path, out: Path, *extra: str, env=None, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "groundstation", "sweep", str(spec), "--out", str(out), *extra],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env=env,
    )


def test_a_sweep_flies_what_fly_flies_and_records_a_failed_run_with_its_reason(tmp_path):
    spec = _spec(tmp_path, "two", 'seeds = [1]\n[grid]\n"planner.accel_max_mps2" = [9.0, 1.0]\n')
    r = _sweep(spec, tmp_path / "out", "--workers", "2")
    assert r.returncode == 1, r.stderr  # ran to its end, one run failed
    assert "Traceback" not in r.stderr
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    csv = pd.read_csv(tmp_path / "out" / "results.csv")
    assert len(df) == len(csv) == 2 and list(df.columns) == list(csv.columns)
    ok, bad = (df[df["planner.accel_max_mps2"] == a].iloc[0] for a in (9.0, 1.0))
    assert ok["status"] == "completed" and ok["seed"] == 1
    # the failed run: its plan is too short for 1 m/s^2; the reason is the planner's own line
    assert bad["status"] == "error"
    assert bad["reason"].startswith(
        "plan: exit code 2: error: mission.duration_s = 10.0: too short"
    )

    # the same flight by `groundstation fly MISSION --set ...` (which plans itself)
    sets = [*SHORT, "planner.accel_max_mps2=9.0", "wind.seed=1"]
    f = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation",
            "fly",
            str(PAPER),
            *(a for s in sets for a in ("--set", s)),
            "--log-dir",
            str(tmp_path / "fly"),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert f.returncode == 0, f.stderr
    direct = json.loads(Path(f.stdout.strip().splitlines()[-1]).read_text())
    swept = json.loads(Path(ok["summary"]).read_text())
    for k in DETERMINISTIC:
        assert swept[k] == direct[k], k
        assert ok[k] == direct[k], k  # the table holds the summary's figures
    assert Path(ok["run_dir"], "run.json").is_file()
    assert (Path(ok["summary"]).parent / "recording.rrd").is_file()

    # a new interpreter per flight (--isolation subprocess) flies the same flight
    # ... and so does one without the CPU wake-up latency request (fly --no-cpu-latency-hold)
    r2 = _sweep(
        _spec(tmp_path, "one", "seeds = [1]\n"),
        tmp_path / "sub",
        "--workers",
        "1",
        "--isolation",
        "subprocess",
        "--no-cpu-latency-hold",
    )
    assert r2.returncode == 0, r2.stderr
    (row,) = pd.read_parquet(tmp_path / "sub" / "results.parquet").to_dict("records")
    for k in DETERMINISTIC:
        assert row[k] == direct[k], k
    assert row["cpu_latency_hold"] == "off" and direct["cpu_latency_hold"] == ok["cpu_latency_hold"]


def test_a_run_over_its_time_limit_is_recorded_and_the_sweep_goes_on(tmp_path):
    spec = _spec(tmp_path, "slow", "seeds = [0, 1]\n")
    r = _sweep(spec, tmp_path / "out", "--workers", "2", "--timeout", "0.5")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert list(df["status"]) == ["timeout", "timeout"]
    assert all(s.startswith("timeout after 0.5 s wall") for s in df["reason"])


def _ours(marker: str) -> list[psutil.Process]:
    """Live processes started under this test (the marker is in their environment)."""
    found = []
    for p in psutil.process_iter():
        try:
            if p.environ().get("SWEEP_TEST_MARK") == marker and p.status() != psutil.STATUS_ZOMBIE:
                found.append(p)
        except (psutil.AccessDenied, psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    return found


def _cmdlines(marker: str) -> list[str]:
    out = []
    for p in _ours(marker):
        try:
            out.append(" ".join(p.cmdline()))
        except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
            continue
    return out


def _name(p: psutil.Process) -> str:
    try:
        return p.name()
    except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
        return ""


@pytest.mark.slow
def test_a_50_seed_sweep_resumes_after_ctrl_c_and_writes_its_whole_table(tmp_path):
    spec = _spec(tmp_path, "fifty", "seeds = 50\n")
    out = tmp_path / "out"
    marker = uuid.uuid4().hex
    env = {**os.environ, "SWEEP_TEST_MARK": marker}
    cmd = [
        sys.executable,
        "-m",
        "groundstation",
        "sweep",
        str(spec),
        "--out",
        str(out),
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env
    )
    t0 = time.monotonic()

    def flying() -> bool:  # a sim-vehicle of ours is up: the stop must land a running flight
        return any(_name(p) == "sim-vehicle" for p in _ours(marker))  # forked: by its name

    while len(list(out.glob("runs/*/result.json"))) < 4 or not flying():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 300
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "stopped; " in stderr, stderr
    left = _cmdlines(marker)
    assert left == []  # no worker, forkserver, fly or sim-vehicle left behind
    finished = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("runs/*/result.json")}
    assert 4 <= len(finished) < 50
    first = pd.read_parquet(out / "results.parquet")
    assert sorted(first["run_id"]) == sorted(finished)  # the table of what finished

    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=900)
    assert r.returncode == 0, r.stderr
    assert f"{len(finished)} of 50 runs already done" in r.stderr
    for run_id, mtime in finished.items():  # skipped, not flown again
        assert (out / "runs" / run_id / "result.json").stat().st_mtime_ns == mtime
    df = pd.read_parquet(out / "results.parquet")
    assert len(df) == 50 and sorted(df["seed"]) == list(range(50))
    assert (df["status"] == "completed").all(), df[["run_id", "status", "reason"]]
    for row in df.itertuples():  # every row is its run's summary
        s = json.loads(Path(row.summary).read_text())
        assert (
            row.tracking_rmse_m == s["tracking_rmse_m"] and s["config"]["wind"]["seed"] == row.seed
        )
    assert _cmdlines(marker) == []
