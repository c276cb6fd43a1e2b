"""The recording of a real lockstep flight: replay == summary, the schema, independent checks."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation.telemetry import replay
from groundstation.telemetry.rerun_sink import OPTIONAL, SCHEMA, RerunSink

from .conftest import ROOT, groundstation


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@pytest.fixture(scope="module")
def rec(flight):
    return replay.load(flight[0] / "recording.rrd")


def test_replay_json_reproduces_summary_exactly(flight):
    """Every key of summary.json (computed from the flight's in-memory records), from the
    recording alone, equal (not close): the two paths share the metric functions, not data."""
    run_dir, summary = flight
    r = groundstation("replay", str(run_dir / "recording.rrd"), "--json")
    assert r.returncode == 0, r.stderr
    figures = json.loads(r.stdout)
    assert set(figures) == set(summary), set(figures) ^ set(summary)
    for key, value in summary.items():
        assert _same(figures[key], value), (key, value, figures[key])
    assert figures["status"] == "completed" and figures["recording_complete"] is True
    assert figures["vehicle_exit_code"] == 0 and figures["clock"] == "lockstep"
    assert figures["duration_s"] == 60.0 and figures["landed"] is True
    assert math.isfinite(figures["plan_avg_secrecy_bps_hz"])


def test_schema_every_documented_entity_has_its_archetype(rec):
    for entity, archetype in SCHEMA.items():
        if entity in OPTIONAL and entity not in rec.archetypes:
            continue
        assert entity in rec.archetypes, entity
        assert archetype in rec.archetypes[entity], (entity, rec.archetypes[entity])


def test_docs_list_exactly_the_schema():
    text = (ROOT / "docs" / "recording.md").read_text()
    rows = re.findall(r"^\| `([^`]+)` \| (\w+) \|", text, flags=re.M)
    assert dict(rows) == SCHEMA
    assert len(rows) == len(SCHEMA)


def test_timelines_and_tick_alignment(rec, flight):
    _, summary = flight
    n = summary["setpoints_sent"]
    for entity in replay.TICK_ENTITIES:  # (what replay trims a killed flight's file to)
        assert len(rec[entity].t_s) == n, entity
        assert np.all(np.isfinite(rec[entity].wall_s)), entity
    k = rec["tick/k"].array()
    assert np.array_equal(k, np.arange(n))
    assert np.all(np.diff(rec["tick/k"].t_s) > 0)
    assert int(rec["tick/in_mission"].array().sum()) == round(60.0 / 0.1)
    t0 = rec["mission/t0_s"]
    assert len(t0.values) == 1 and abs(t0.t_s[0] - t0.values[0]) < 1e-6
    assert abs(rec["tick/k"].t_s[0] - t0.values[0]) < 1e-6  # the first tick starts the mission


def test_tracking_rmse_against_an_independent_sum(rec, flight):
    _, summary = flight
    sel = rec["tick/in_mission"].array() > 0.5
    d = rec["tick/truth_ne_m"].array()[sel] - rec["reference/position_ne_m"].array()[sel]
    ok = np.all(np.isfinite(d), axis=1)
    total = sum(float(x) ** 2 + float(y) ** 2 for x, y in d[ok])
    assert summary["tracking_rmse_m"] == pytest.approx(math.sqrt(total / ok.sum()), rel=1e-12)
    # the display series agrees with the exact one
    err = rec["metrics/tracking_error_m"].array()[sel]
    assert np.allclose(err[ok], np.hypot(d[ok, 0], d[ok, 1]), rtol=0, atol=1e-9)


def test_per_slot_secrecy_series_average_to_the_summary(rec, flight):
    """The sink's live per-slot series: the same function on the same numbers as replay."""
    from groundstation import metrics

    _, summary = flight
    n_slots = len(rec.static["plan/slots"]["time_s"])
    planned = rec["secrecy/planned_bps_hz"].array()
    flown = rec["secrecy/flown_bps_hz"].array()
    assert len(planned) == n_slots and len(flown) <= n_slots
    assert metrics.average_secrecy_bps_hz(planned) == summary["avg_secrecy_planned_bps_hz"]
    padded = np.r_[flown, np.full(n_slots - len(flown), np.nan)]
    assert metrics.average_secrecy_bps_hz(padded) == summary["avg_secrecy_flown_bps_hz"]
    # measured: 2.7254 flown vs 2.9398 planned bps/Hz (the 33 m lag costs secrecy)
    assert summary["avg_secrecy_flown_bps_hz"] < summary["avg_secrecy_planned_bps_hz"]


def test_nothing_is_logged_in_the_future_of_the_ticks(rec):
    """The plan's slots are written when the flight reaches them, not all at mission start.

    A planned slot is written once a tick at or after its time exists, a flown slot once a true
    position at or after it does (the track covers it): some such row was written before it.
    """
    for entity, after in (
        ("plan/power_w", "tick/k"),
        ("secrecy/planned_bps_hz", "tick/k"),
        ("secrecy/flown_bps_hz", "truth/position_ned_m"),
    ):
        s, ref = rec[entity], rec[after]
        first_wall_from = np.minimum.accumulate(ref.wall_s[::-1])[::-1]  # min wall of rows j..
        j = np.searchsorted(ref.t_s, s.t_s, side="left")  # the first row at or after the slot
        ok = j < len(ref.t_s)  # (slots past the flight's end: the plan's tail, written at close)
        assert np.all(s.wall_s[ok] >= first_wall_from[j[ok]]), entity


def test_figure_inputs_are_float64(rec):
    truth = rec["truth/position_ned_m"].array()
    assert truth.shape[1] == 3 and truth[:, 2].min() < -95.0
    assert np.any(truth != truth.astype(np.float32).astype(float))  # not float32-rounded
    assert rec["plan/power_w"].array().dtype == np.float64


def test_nees_matches_estimation_metrics(rec):
    from groundstation.estimation.metrics import nees

    cov = rec["estimate/covariance_ne_m2"].array()
    ok = np.all(np.isfinite(cov), axis=1)
    in_mission = rec["tick/in_mission"].array() > 0.5
    # the default mission flies the EKF: a covariance at every tick of the mission
    assert ok[in_mission].all(), f"{np.sum(~ok[in_mission])} mission ticks without a covariance"
    e = rec["estimate/position_ned_m"].array()[:, :2] - rec["tick/truth_ne_m"].array()
    P = cov[:, [0, 1, 1, 2]].reshape(-1, 2, 2)
    good = ok & np.all(np.isfinite(e), axis=1)
    assert np.allclose(rec["metrics/nees"].array()[good], nees(e[good], P[good]), rtol=1e-9)


def test_blueprint_is_saved_with_the_recording(flight):
    import rerun.chunk as rrc

    reader = rrc.RrdReader(str(flight[0] / "recording.rrd"))
    # one: a viewer re-activates every blueprint of a file when it has loaded it, in no fixed order
    assert len(reader.blueprints()) == 1, reader.blueprints()
    entities = {c.entity_path for c in reader.stream(store=reader.blueprints()[0])}
    assert any("view" in e.lower() or "container" in e.lower() for e in entities), entities


def test_rerun_verifies_the_file_and_its_blueprint(flight):
    """Rerun's own verifier (the viewer's loader) accepts every store of the file."""
    exe = Path(sys.executable).with_name("rerun")
    if not exe.exists():
        pytest.skip("the rerun CLI is not installed beside this interpreter")
    r = subprocess.run(
        [str(exe), "rrd", "verify", str(flight[0] / "recording.rrd")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and "verified without error" in r.stdout + r.stderr, r.stderr


def test_link_statistics(rec, flight):
    _, s = flight
    assert s["telemetry_received"] == sum(s["received_by_type"].values())
    assert s["link_rate_hz_by_type"]["SIM_STATE"] == pytest.approx(10.0, rel=0.05)
    counters = rec["link/counters"].array()
    assert np.all(np.diff(counters[:, 0]) >= 0) and counters[-1, 0] <= s["telemetry_received"]


def test_a_recording_is_never_overwritten(flight, tmp_path):
    path = flight[0] / "recording.rrd"
    before = path.stat().st_size
    with pytest.raises(FileExistsError, match="never overwritten"):
        RerunSink(path, recording_name="x")
    assert path.stat().st_size == before


def test_compare_writes_a_table_and_an_overlay(flight, tmp_path):
    path = flight[0] / "recording.rrd"
    out = tmp_path / "overlay.png"
    r = groundstation("compare", str(path), str(path), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "tracking_rmse_m" in r.stdout and "avg_secrecy_flown_bps_hz" in r.stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = groundstation("compare", str(path), str(path), "--out", str(out))
    assert again.returncode == 2 and "exists" in again.stderr
