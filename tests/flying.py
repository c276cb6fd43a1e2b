"""Shared by the flight tests: run `groundstation fly` as a user would and read its one run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper.toml"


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
