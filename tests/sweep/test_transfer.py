"""What a sweep's tasks carry (the mission as data, a run's files back), a run landed in the
sweep's directory, the plans kept, and the spec's shared directory (no flights here)."""

from __future__ import annotations

import hashlib
import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.mission import load_mission
from groundstation.sweep import rundir
from groundstation.sweep.spec import SpecError, spec_from_dict
from groundstation.sweep.transfer import MissionData, collect_files, write_files

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper.toml"


def test_a_mission_travels_as_data_and_loads_as_the_file_does(tmp_path):
    src = tmp_path / "client" / "crlf.toml"
    src.parent.mkdir()
    text = PAPER.read_bytes().replace(b'name = "paper"', b"")  # named by the file's stem
    src.write_bytes(text.replace(b"\n", b"\r\n"))  # read without newline translation
    data = pickle.loads(pickle.dumps(MissionData.read(src)))  # as Dask ships it
    assert data.name == "crlf"
    assert data.sha256 == hashlib.sha256(src.read_bytes()).hexdigest()
    (tmp_path / "worker").mkdir()
    copy = data.write(tmp_path / "worker")
    assert copy.name == "crlf.toml" and copy.read_bytes() == src.read_bytes()
    sets = ["mission.duration_s=30", "wind.seed=3"]
    assert load_mission(copy, sets).to_dict() == load_mission(src, sets).to_dict()
    assert load_mission(copy).name == "crlf"  # the file's stem, as on the client


def test_a_run_directory_comes_back_whole_and_nothing_leaves_it(tmp_path):
    worker = tmp_path / "worker" / "run"
    (worker / "paper-20260101T000000Z").mkdir(parents=True)
    (worker / "fly.log").write_text("path\n")
    blob = bytes(range(256)) * 4000  # a recording's bytes, not text
    (worker / "paper-20260101T000000Z" / "recording.rrd").write_bytes(blob)
    files = collect_files(worker)
    assert sorted(files) == ["fly.log", "paper-20260101T000000Z/recording.rrd"]
    client = tmp_path / "client" / "run"
    write_files(client, pickle.loads(pickle.dumps(files)))
    assert (client / "paper-20260101T000000Z" / "recording.rrd").read_bytes() == blob
    assert not list(client.rglob("*.part"))
    for bad in ("../escape", "/etc/x", "a/../../b", ""):
        with pytest.raises(ValueError, match="inside the run directory"):
            write_files(client, {bad: b"x"})
    assert not (tmp_path / "client" / "escape").exists()


def test_a_landed_row_is_stored_with_client_paths_and_resumes(tmp_path):
    ident = {"mission": str(PAPER), "overrides": [], "seed": 0}
    rd = tmp_path / "out" / "runs" / "s000"
    files = {"fly.log": b"x\n", "paper-1/summary.json": b"{}", "paper-1/recording.rrd": b"r"}
    row = {"run_id": "s000", "status": "completed", "summary": "paper-1/summary.json"}
    landed = rundir.land({**row, "files": files}, rd, ident)
    assert "files" not in landed and landed["summary"] == str(rd / "paper-1" / "summary.json")
    assert landed["run_dir"] == str(rd)
    assert json.loads((rd / "result.json").read_text()) == landed
    assert rundir.stored_result(rd, ident) == landed
    assert rundir.stored_result(rd, {**ident, "seed": 1}) is None  # another run
    # an interrupted run: its files and identity, no result (flown again)
    rd2 = rd.parent / "s001"
    rundir.land({"run_id": "s001", "status": "interrupted", "files": files}, rd2, ident)
    assert (rd2 / "paper-1" / "recording.rrd").is_file() and not (rd2 / "result.json").exists()
    # a run never started leaves nothing
    rundir.land({"run_id": "s002", "status": "cancelled"}, rd.parent / "s002", ident)
    assert not (rd.parent / "s002").exists()
    rundir.forget_result(rd)
    assert rundir.stored_result(rd, ident) is None


def test_a_plan_made_now_is_kept_and_found_by_its_identity(tmp_path):
    ident = {"mission": "m", "mission_sha256": "a", "plan_sets": ["x=1"]}
    assert rundir.stored_plan(tmp_path, "k", ident) is None
    rundir.store_plan(tmp_path, "k", ident, {"error": "too short"})  # nothing to keep
    assert not list(tmp_path.iterdir())
    rundir.store_plan(tmp_path, "k", ident, {"plan_json": '{"time_s": []}', "log": "ok\n"})
    assert rundir.stored_plan(tmp_path, "k", ident) == {"plan_json": '{"time_s": []}'}
    assert (tmp_path / "plan-k.log").read_text() == "ok\n"
    assert rundir.stored_plan(tmp_path, "k", {**ident, "mission_sha256": "b"}) is None


def test_a_shared_dir_is_the_sweeps_directory(tmp_path):
    spec = spec_from_dict(
        {"mission": "../missions/paper.toml", "seeds": 1, "shared_dir": "../sweeps/x"},
        base_dir=ROOT / "examples",
    )
    assert spec.shared_dir == ROOT / "sweeps" / "x" and spec.out_dir is None
    with pytest.raises(SpecError, match=r"^shared_dir = '/a': .*expected no out_dir"):
        spec_from_dict({"mission": str(PAPER), "out_dir": "/b", "shared_dir": "/a"})
    with pytest.raises(SpecError, match=r"^shared_dir = 3: expected the path of a directory"):
        spec_from_dict({"mission": str(PAPER), "shared_dir": 3})
    p = tmp_path / "s.toml"
    p.write_text(f'mission = "{PAPER}"\nseeds = 1\nshared_dir = "{tmp_path / "shared"}"\n')
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "sweep", str(p), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"error: --out '{tmp_path / 'o'}': the spec's shared_dir")
