"""The results table (types, Parquet = CSV), what counts as a finished run on resume, and the
figures' flights as sweep runs (no flights here)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from groundstation.figures.mpc import run_specs, sweep_runs
from groundstation.sweep import rundir, table
from groundstation.sweep.engine import identity, pending_and_done
from groundstation.sweep.spec import spec_from_dict

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper.toml"


def test_the_table_keeps_scalars_orders_columns_and_reads_back_the_same(tmp_path):
    summary = {
        "status": "completed",
        "reason": "",
        "tracking_rmse_m": 0.5,
        "setpoints_sent": 120,
        "landed": True,
        "speedup": None,
        "events": ["a"],
        "config": {"x": 1},
    }
    row = {"run_id": "r1", "seed": 3, "control.horizon": 10, **table.row_from_summary(summary)}
    assert "events" not in row and "config" not in row  # lists and tables stay in summary.json
    failed = {
        "run_id": "r2",
        "seed": 4,
        "control.horizon": "x",
        "status": "error",
        "reason": "exit code 2: error: ...",
    }
    pq, csv = table.write([row, failed], tmp_path, ["control.horizon"])
    df, back = pd.read_parquet(pq), pd.read_csv(csv, keep_default_na=False)
    assert list(df.columns[:5]) == ["run_id", "seed", "status", "reason", "control.horizon"]
    assert list(df.columns) == list(back.columns)
    assert list(df["control.horizon"]) == ["10", "x"]  # mixed int / text: text
    assert df["tracking_rmse_m"][0] == 0.5 and math.isnan(df["tracking_rmse_m"][1])
    assert list(df["status"]) == list(back["status"]) == ["completed", "error"]
    assert back["reason"][1] == "exit code 2: error: ..."


def _finish(run_dir: Path, ident: dict, status: str) -> None:
    run_dir.mkdir(parents=True)
    s = run_dir / "paper-x" / "summary.json"
    s.parent.mkdir()
    s.write_text("{}")
    (run_dir / "run.json").write_text(json.dumps(ident))
    (run_dir / "result.json").write_text(json.dumps({"status": status, "summary": str(s)}))


def test_a_run_is_skipped_only_when_it_finished_with_the_same_identity(tmp_path):
    spec = spec_from_dict({"mission": str(PAPER), "seeds": 4})
    sha = pending_and_done(spec.runs, tmp_path, "shared")[2][spec.runs[0].run_id]["mission_sha256"]
    ids = [identity(r, sha, "shared") for r in spec.runs]
    _finish(tmp_path / "runs" / spec.runs[0].run_id, ids[0], "completed")
    _finish(tmp_path / "runs" / spec.runs[1].run_id, ids[1], "timeout")  # failed, but finished
    _finish(tmp_path / "runs" / spec.runs[2].run_id, ids[2], "interrupted")  # stopped: fly again
    changed = {**ids[3], "mission_sha256": "other"}  # the mission file changed since
    _finish(tmp_path / "runs" / spec.runs[3].run_id, changed, "completed")
    todo, done, _ = pending_and_done(spec.runs, tmp_path, "shared")
    assert sorted(done) == sorted(r.run_id for r in spec.runs[:2])
    assert [r.run_id for r in todo] == [r.run_id for r in spec.runs[2:]]
    todo, done, _ = pending_and_done(spec.runs, tmp_path, "shared", retry_failed=True)
    assert list(done) == [spec.runs[0].run_id]
    # a stored summary that has gone: fly again
    Path(
        json.loads((tmp_path / "runs" / spec.runs[0].run_id / "result.json").read_text())["summary"]
    ).unlink()
    assert rundir.stored_result(tmp_path / "runs" / spec.runs[0].run_id, ids[0]) is None


def test_the_figures_fly_the_same_arguments_as_before_the_sweep_engine():
    """figures mpc's flights before the engine: ``fly MISSION --plan P --set <spec.sets...>
    [--set control.disturbance=D]`` with P = ``plan MISSION --set mission.duration_s=T [--set
    planner.accel_max_mps2=inf]``: the sweep runs carry exactly these."""
    specs = run_specs(("fig5", "fig4", "crosswind", "lag", "feasible"), [0, 1])
    runs = sweep_runs(specs, PAPER)
    assert [r.run_id for r in runs] == [s.key for s in specs]
    for s, r in zip(specs, runs, strict=True):
        dist = () if s.disturbance is None else (f"control.disturbance={s.disturbance}",)
        assert r.fly_sets() == (*s.sets, *dist) and r.seed is None
        paper = ("planner.accel_max_mps2=inf",) if s.plan == "paper" else ()
        assert r.plan_sets == (f"mission.duration_s={s.duration_s:g}", *paper)
