"""The session's one lockstep flight of the paper mission, as the telemetry tests read it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper.toml"


def groundstation(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


@pytest.fixture(scope="session")
def flight(paper_flight):
    """(run_dir, summary dict) of the session's one lockstep flight of missions/paper.toml
    (tests/conftest.py's ``paper_flight``, shared with the loopback tests)."""
    r, run_dir, summary = paper_flight
    assert r.returncode == 0, r.stdout + r.stderr
    return run_dir, summary
