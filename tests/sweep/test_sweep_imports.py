"""Dask, pandas and pyarrow stay inside the sweep: only groundstation/sweep/ imports them, and
neither `groundstation --help` nor `groundstation sweep --help` loads them (issue 14's instant
command line)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from test_imports import _in, _users_of  # tests/test_imports.py: the project's import rules

from groundstation.sweep import runner

ROOT = Path(__file__).resolve().parents[2]
SWEEP_ONLY = ("dask", "distributed", "pandas", "pyarrow", "tqdm", "psutil")


def test_only_the_sweep_package_imports_dask_pandas_and_pyarrow():
    users = {lib: _users_of(lib) for lib in SWEEP_ONLY}
    assert users["dask"] and users["pandas"], "the rule would check nothing"
    outside = {u for us in users.values() for u in us if not _in(u.partition(":")[0], ["sweep"])}
    # bench/sweep.py measures the sweep's processes with psutil
    assert outside <= {u for u in users["psutil"] if u.startswith("groundstation.bench.sweep:")}, (
        outside
    )


def test_the_help_loads_no_dask():
    probe = (
        "import sys\nfrom groundstation import cli\n"
        "cli.build_parser(['--help']).format_help()\n"
        "cli.build_parser(['sweep', '--help']).format_help()\n"
        f"print(sorted(m for m in {SWEEP_ONLY!r} if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def _modules_a_command_imports(argv: list[str], log: str, out: str) -> None:
    """In a process of the sweep's forkserver: run the command as a sweep does, then write its
    exit code and the modules it imported beyond what the forkserver had preloaded."""
    before = set(sys.modules)
    try:
        runner.run_command(argv, log)
    except SystemExit as e:
        rc = e.code
    Path(out).write_text(json.dumps({"rc": rc, "new": sorted(set(sys.modules) - before)}))


def test_a_flight_from_the_warm_forkserver_imports_nothing_more(tmp_path):
    """Every module a sweep's flight imports is preloaded by the worker's forkserver before it
    forks (each import left to the flight is paid again by every flight: pandas alone was 0.26 s
    of CPU)."""
    sets = ["mission.duration_s=10", "scene.end_m=[400.0, 100.0]", "mission.altitude_m=20"]
    args = [a for s in sets for a in ("--set", s)]
    mission = str(ROOT / "missions" / "paper.toml")
    plan = tmp_path / "plan.json"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation",
            "plan",
            mission,
            *args,
            "--out",
            str(plan),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    argv = [
        "fly",
        mission,
        *args,
        "--log-dir",
        str(tmp_path / "logs"),
        "--quiet",
        "--plan",
        str(plan),
        "--vehicle-start",
        "fork",
    ]
    out, log = tmp_path / "imports.json", tmp_path / "fly.log"
    probe = runner._context("fork").Process(
        target=_modules_a_command_imports, args=(argv, str(log), str(out))
    )
    probe.start()
    probe.join(300)
    assert probe.exitcode == 0, log.read_text()
    assert json.loads(out.read_text()) == {"rc": 0, "new": []}, log.read_text()[-2000:]
