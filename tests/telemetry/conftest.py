"""One lockstep flight of the paper mission per test session, shared by the telemetry tests."""

from __future__ import annotations

import json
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
def flight(tmp_path_factory):
    """(run_dir, summary dict) of one completed lockstep flight of missions/paper.toml."""
    tmp = tmp_path_factory.mktemp("telemetry_fly")
    r = groundstation("fly", str(PAPER), "--log-dir", str(tmp), "--quiet", timeout=240)
    runs = sorted(p for p in tmp.iterdir() if p.is_dir())
    assert r.returncode == 0 and runs, r.stdout + r.stderr
    return runs[-1], json.loads((runs[-1] / "summary.json").read_text())
