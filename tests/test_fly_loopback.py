"""Spine integration: fly missions/paper.toml end to end over real UDP on loopback, in lockstep.

Two real processes (the ground station and its sim-vehicle child) and real MAVLink 2 frames; the
test checks the flight completed, the vehicle landed and disarmed, the recording reads back and
agrees with the summary, and the tracking error is bounded.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation.telemetry.replay import load

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper.toml"


def fly(
    tmp_path: Path, *extra: str, timeout: float = 240
) -> tuple[subprocess.CompletedProcess, Path]:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation",
            "fly",
            str(PAPER),
            "--log-dir",
            str(tmp_path),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    runs = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    assert runs, r.stdout + r.stderr
    return r, runs[-1]


@pytest.fixture(scope="module")
def paper_flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fly")
    r, run_dir = fly(tmp)
    return r, run_dir, json.loads((run_dir / "summary.json").read_text())


def test_mission_completes_lands_and_disarms(paper_flight):
    r, run_dir, s = paper_flight
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed", s
    assert s["landed"] and s["disarmed"]
    assert s["vehicle_exit_code"] == 0
    assert s["setpoints_sent"] >= round(60.0 / 0.1)  # the mission, then settling on the end
    assert s["telemetry_received"] > 1000
    for key in (
        "mission",
        "duration_s",
        "wall_s",
        "speedup",
        "setpoints_sent",
        "telemetry_received",
        "tracking_rmse_m",
        "avg_secrecy_planned_bps_hz",
        "avg_secrecy_flown_bps_hz",
    ):
        assert key in s
    assert s["mission"] == "paper" and s["duration_s"] == 60.0


def test_tracking_is_bounded_and_secrecy_is_close_to_plan(paper_flight):
    _, _, s = paper_flight
    assert s["tracking_rmse_m"] < 60.0, s["tracking_rmse_m"]
    assert s["avg_secrecy_flown_bps_hz"] > 0.8 * s["avg_secrecy_planned_bps_hz"] > 0


def test_recording_reads_back_and_agrees_with_summary(paper_flight):
    _, run_dir, s = paper_flight
    rec = load(run_dir / "recording.rrd")
    for entity in (
        "world/truth/position",
        "world/telemetry/global_position",
        "world/reference/position",
        "control/setpoint/v_north_mps",
        "world/plan/path",
        "world/scene/eve",
    ):
        assert entity in rec, entity
    ref = rec["world/reference/position"]
    assert len(ref.t_s) == s["setpoints_sent"]
    assert np.all(np.diff(ref.t_s) > 0)
    assert ref.t_s[-1] - ref.t_s[0] >= 60.0 - 0.1 - 1e-6
    truth = rec["world/truth/position"].array()
    assert truth[:, 2].min() < -95.0  # it really flew at altitude (NED: down is negative)


def test_a_run_never_overwrites_another(paper_flight, tmp_path):
    _, run_dir, _ = paper_flight
    from groundstation.commands.fly import new_run_dir

    a = new_run_dir(tmp_path, "paper")
    b = new_run_dir(tmp_path, "paper")
    assert a != b and a.is_dir() and b.is_dir()


@pytest.mark.parametrize(
    "mission",
    sorted(p for p in (ROOT / "missions").glob("*.toml") if p.name != "paper.toml"),
    ids=lambda p: p.name,
)
def test_every_other_mission_file_flies(mission, tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "fly", str(mission), "--log-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    (run_dir,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["status"] == "completed" and s["landed"] and s["disarmed"]
    assert s["avg_secrecy_flown_bps_hz"] > 0.8 * s["avg_secrecy_planned_bps_hz"]
