"""`groundstation sweep --scheduler tcp://...` on a real cluster: a `dask scheduler` and `dask
worker` processes (the venv's dask CLI, random free ports) started in a directory of their own,
which holds none of the project's files. The spec names its mission by a path relative to the spec
and the sweep's --out relative to the client's directory: the tasks carry the mission and the plan
as data, and every run's files come back through Dask to the client's --out, with the same
figures as the same sweep on a local cluster (lockstep flights are deterministic)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pandas as pd
import psutil

from tests.sweep.test_forked_vehicle import WALL_KEYS, _flat
from tests.sweep.test_sweep_flights import _cmdlines

ROOT = Path(__file__).resolve().parents[2]
DASK = str(Path(sys.executable).with_name("dask"))
# A 10 s mission at 20 m whose end is 141 m from its start: 47 s simulated, about 2 s of flight.
SHORT = ["mission.duration_s=10", "scene.end_m=[400.0, 100.0]", "mission.altitude_m=20"]
# Dask's idle costs cut as docs/sweep.md says to start remote workers
OUTS = ("out-remote", "out-local")
QUIET_DASK = {
    "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False",
    "DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL": "1s",
    "DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL": "1s",
}


def _project(tmp_path: Path) -> Path:
    """A user's project: missions/paper.toml and sweeps/remote.toml naming it relatively."""
    project = tmp_path / "project"
    (project / "missions").mkdir(parents=True)
    (project / "sweeps").mkdir()
    shutil.copy(ROOT / "missions" / "paper.toml", project / "missions" / "paper.toml")
    (project / "sweeps" / "remote.toml").write_text(
        f'mission = "../missions/paper.toml"\nset = {json.dumps(SHORT)}\nseeds = [0, 1]\n'
    )
    return project


def _sweep(project: Path, out: str, *extra: str, env=None):
    return subprocess.run(
        [sys.executable, "-m", "groundstation", "sweep", "sweeps/remote.toml", "--out", out]
        + list(extra),
        capture_output=True,
        text=True,
        timeout=600,
        cwd=project,
        env=env,
    )


def _start(argv: list[str], cwd: Path, env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def _tree_pids(proc: subprocess.Popen) -> set[int]:
    try:
        p = psutil.Process(proc.pid)
        return {p.pid, *(c.pid for c in p.children(recursive=True))}
    except psutil.NoSuchProcess:
        return set()


def _runs(out: Path) -> dict[str, dict]:
    """run_id -> its row, from the table; each row's files checked to be under ``out``."""
    out = out.resolve()
    df = pd.read_parquet(out / "results.parquet")
    rows = {r["run_id"]: r for r in df.to_dict("records")}
    for rid, row in rows.items():
        run_dir = out / "runs" / rid
        assert Path(row["run_dir"]) == run_dir  # absolute: the client's --out
        summary = Path(row["summary"])
        assert summary.is_file() and summary.parent.parent == Path(row["run_dir"])
        assert (summary.parent / "recording.rrd").stat().st_size > 10_000
        assert (summary.parent / "vehicle.log").is_file()
        assert (run_dir / "run.json").is_file() and (run_dir / "result.json").is_file()
        assert (run_dir / "fly.log").read_text().strip().endswith("summary.json")
    return rows


def test_a_sweep_on_workers_started_elsewhere_lands_every_run_under_out(tmp_path):
    project = _project(tmp_path)
    cluster_dir = tmp_path / "cluster"  # the cluster's working directory: none of the project
    # the workers' own disk (TMPDIR): short, a forkserver's AF_UNIX socket path lives there
    # (at most 107 bytes; pytest's tmp_path under an xdist worker is longer)
    worker_tmp = Path(tempfile.mkdtemp(prefix="dw-", dir="/tmp"))
    cluster_dir.mkdir()
    marker = uuid.uuid4().hex
    env = {**os.environ, **QUIET_DASK, "SWEEP_TEST_MARK": marker, "TMPDIR": str(worker_tmp)}
    env.pop("PYTHONPATH", None)  # the workers import the installed package, nothing of ours
    sched_file = cluster_dir / "scheduler.json"
    procs = [
        _start(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
            + ["--scheduler-file", str(sched_file)],
            cluster_dir,
            env,
        )
    ]
    worker = ["worker", "--nthreads", "1", "--no-dashboard"]
    try:
        t0 = time.monotonic()
        while not sched_file.is_file() or not sched_file.read_text().strip():
            assert time.monotonic() - t0 < 60 and procs[0].poll() is None
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]

        # a nanny's worker is daemonic by default: it cannot start the runs' processes
        procs.append(_start([DASK, *worker, address, "--nworkers", "1"], cluster_dir, env))
        r = _sweep(project, "daemonic", "--scheduler", address, "--workers", "1")
        assert r.returncode == 1 and "DASK_DISTRIBUTED__WORKER__DAEMON=False" in r.stderr, r.stderr
        daemonic = procs.pop()
        daemonic.terminate()
        daemonic.wait(timeout=30)

        good = {**env, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
        procs.append(_start([DASK, *worker, address, "--nworkers", "2"], cluster_dir, good))
        r = _sweep(project, "out-remote", "--scheduler", address, "--workers", "2")
        assert r.returncode == 0, r.stderr
        assert f"scheduler {address}, 2 workers" in r.stderr
        workers = _tree_pids(procs[-1])
        remote = _runs(project / "out-remote")
        assert sorted(row["seed"] for row in remote.values()) == [0, 1]
        assert all(row["status"] == "completed" for row in remote.values())
        assert {row["worker_pid"] for row in remote.values()} <= workers  # flown on the cluster
        assert list((project / "out-remote" / "plans").glob("plan-*.json"))  # the plan, kept
        # nothing of a run stayed on the workers' side: not in their directory, not in their
        # temporary one (each run flew there and came back through Dask)
        assert not list(cluster_dir.rglob("*.rrd")) and not list(cluster_dir.rglob("runs"))
        assert not list(worker_tmp.glob("gs-sweep-*"))
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)
        shutil.rmtree(worker_tmp, ignore_errors=True)
    t0 = time.monotonic()
    while _cmdlines(marker) and time.monotonic() - t0 < 30:  # workers, forkservers: gone
        time.sleep(0.2)
    assert _cmdlines(marker) == []

    # the same sweep on a local cluster: the same figures, run by run
    r = _sweep(project, "out-local", "--workers", "2")
    assert r.returncode == 0, r.stderr
    local = _runs(project / "out-local")
    assert sorted(local) == sorted(remote)
    for rid in remote:
        a = _flat(json.loads(Path(remote[rid]["summary"]).read_text()))
        b = _flat(json.loads(Path(local[rid]["summary"]).read_text()))
        same = [k for k in b if not any(w in k for w in WALL_KEYS)]
        assert len(same) > 100 and set(a) == set(b)
        assert {k: a[k] for k in same} == {k: b[k] for k in same}, rid
        # the same identity: the same mission (its SHA-256), overrides, seed, plan mode
        a, b = (json.loads((project / o / "runs" / rid / "run.json").read_text()) for o in OUTS)
        assert a == b

    # run again: every run is found done under --out, no cluster is needed
    r = _sweep(project, "out-remote", "--scheduler", "tcp://127.0.0.1:9")
    assert r.returncode == 0 and "2 of 2 runs already done" in r.stderr, r.stderr
    r = _sweep(project, "gone", "--scheduler", "tcp://127.0.0.1:9")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert (
        r.stderr.strip()
        .splitlines()[-1]
        .startswith("error: --scheduler 'tcp://127.0.0.1:9': no Dask scheduler answered")
    )
