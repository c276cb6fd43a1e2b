"""Shared by the flight tests: run `groundstation fly` as a user would and read its one run."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper.toml"
MAVPROXY = shutil.which(
    "mavproxy.py", path=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", "")
)
"""MAVProxy's script (the venv's first: pip install '.[interop]'), or None."""


def fly_command(log_dir: Path, *extra: str, mission: Path = PAPER) -> list[str]:
    return [
        sys.executable,
        "-m",
        "groundstation",
        "fly",
        str(mission),
        "--log-dir",
        str(log_dir),
        *extra,
    ]


def fly(log_dir: Path, *extra: str, mission: Path = PAPER, timeout: float = 240):
    """Fly to the end; returns (completed process, run directory, summary)."""
    r = subprocess.run(
        fly_command(log_dir, *extra, mission=mission),
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    run_dir = only_run(log_dir, r.stdout + r.stderr)
    return r, run_dir, summary(run_dir)


def only_run(log_dir: Path, context: str = "") -> Path:
    runs = [p for p in log_dir.iterdir() if p.is_dir()]
    assert len(runs) == 1, (runs, context)
    return runs[0]


def summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


def alive(pid: int) -> bool:
    """The process runs (a zombie does not: an orphan's zombie waits for init to reap it)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def free_udp_port() -> int:
    """A loopback UDP port free now (never 14550: PX4 SITLs send there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_running_vehicle(port: int, speedup: float, *params: str, log=subprocess.DEVNULL):
    """``sim-vehicle`` on its own, free-running at ``speedup``, sending to 127.0.0.1:``port``, with
    ``SIM_VEL_MAX=40`` and each of ``params`` (``NAME=VALUE``): a vehicle the ground station did
    not start (``--connect``). The caller stops it (``stop``)."""
    cmd = [sys.executable, "-m", "sim_vehicle", "--out", f"127.0.0.1:{port}"]
    cmd += ["--clock", "speedup", "--speedup", str(speedup)]
    for p in ("SIM_VEL_MAX=40", *params):
        cmd += ["--param", p]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen, wait_s: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``wait_s``; reaped either way."""
    proc.terminate()
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@contextlib.contextmanager
def mavproxy(work: Path, master: str, out: str, *options: str):
    """MAVProxy (``MAVPROXY``) between ``master`` and ``out`` as a ground station would run it
    unattended (``--non-interactive --daemon``), in the new directory ``work`` (its logs, and
    its own output in mavproxy.log there); yields the process, stopped on exit."""
    work.mkdir()
    with open(work / "mavproxy.log", "w") as log:
        proc = subprocess.Popen(
            [
                MAVPROXY,
                f"--master={master}",
                f"--out={out}",
                *options,
                "--non-interactive",
                "--daemon",
            ],
            cwd=work,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        try:
            yield proc
        finally:
            stop(proc)
