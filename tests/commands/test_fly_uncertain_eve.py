"""`fly missions/paper-uncertain-eve.toml`: the robust plan (worst case over two eavesdroppers
known only to discs) flown in lockstep on sim-vehicle; the summary's worst-case secrecy, the
recording's discs, replay's figures equal to the summary's."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from flying import ROOT, fly

pytestmark = pytest.mark.flight

MISSION = ROOT / "missions" / "paper-uncertain-eve.toml"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return fly(tmp_path_factory.mktemp("uncertain_eve"), "--quiet", mission=MISSION)


def test_flown_worst_case_within_one_percent_of_planned(flight):
    r, _, s = flight
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] is True
    assert s["tracking_rmse_m"] <= 1.5
    planned, flown = (
        s["avg_secrecy_worst_case_planned_bps_hz"],
        s["avg_secrecy_worst_case_flown_bps_hz"],
    )
    assert math.isfinite(planned) and planned > 0
    assert abs(flown - planned) <= 0.01 * planned, (flown, planned)
    # the worst case is what the plan guarantees: below the rate against the centre points
    assert planned < s["avg_secrecy_planned_bps_hz"]
    assert s["avg_secrecy_worst_case_flown_bps_hz"] < s["avg_secrecy_flown_bps_hz"]


def test_recording_draws_every_disc_and_replays_the_summary(flight):
    from groundstation.telemetry import replay

    _, run_dir, s = flight
    rec = replay.load(run_dir / "recording.rrd")
    assert "LineStrips2D" in rec.archetypes["map/scene/eve_discs"]
    assert "LineStrips3D" in rec.archetypes["world/scene/eve_discs"]
    out = subprocess.run(
        [sys.executable, "-m", "groundstation", "replay", str(run_dir / "recording.rrd"), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    figures = json.loads(out.stdout)
    for key in ("avg_secrecy_worst_case_planned_bps_hz", "avg_secrecy_worst_case_flown_bps_hz"):
        assert figures[key] == s[key]
