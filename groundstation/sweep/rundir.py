"""The sweep's directory on the client (``--out``): what a finished run left there (resume), a
run's row landed there (its files written, its identity and row stored), and the plans kept for
the next session.

``OUT/runs/<run_id>/``: ``run.json`` (the run's identity), the run's own files (``fly.log``,
fly's ``<mission>-<stamp>/``: summary.json, recording.rrd, vehicle.log), ``result.json`` (the
row, written last). ``OUT/plans/plan-<key>.json`` (+ ``.id.json``, ``.log``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .transfer import write_files

NOT_FINAL = ("interrupted", "cancelled")


def _write_json_atomic(path: Path, data) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str, allow_nan=True) + "\n")
    os.replace(tmp, path)


def stored_result(run_dir: Path, identity: dict) -> dict | None:
    """The stored row of a finished run whose identity matches, else None (fly it)."""
    try:
        if json.loads((run_dir / "run.json").read_text()) != identity:
            return None
        row = json.loads((run_dir / "result.json").read_text())
    except (OSError, ValueError):
        return None
    if row.get("status") in NOT_FINAL:
        return None
    s = row.get("summary")
    if s is not None and not Path(s).is_file():
        return None
    return row


def forget_result(run_dir: Path) -> None:
    """A run about to fly again: its old row no longer counts (an interrupted retry leaves none)."""
    (run_dir / "result.json").unlink(missing_ok=True)


def land(row: dict, run_dir: Path, identity: dict) -> dict:
    """A run's row as it came back from its worker, landed in ``run_dir``: the files it carries
    (``files``, when the worker did not write into this directory itself) written, ``run.json``,
    and ``result.json`` when the run finished. Returns the row with ``run_dir`` and ``summary``
    as paths of the client's. A run that never started (``cancelled``) leaves nothing."""
    files = row.pop("files", None)
    if row.get("status") == "cancelled":
        return row
    run_dir.mkdir(parents=True, exist_ok=True)
    if files:
        write_files(run_dir, files)
    row["run_dir"] = str(run_dir)
    if row.get("summary"):
        row["summary"] = str(run_dir / row["summary"])
    _write_json_atomic(run_dir / "run.json", identity)
    if row.get("status") not in NOT_FINAL:
        _write_json_atomic(run_dir / "result.json", row)
    return row


# ------------------------------------------------------------------------------------ plans
def stored_plan(plans_dir: Path, key: str, identity: dict) -> dict | None:
    """A plan kept by an earlier session whose identity matches: {"plan_json": text}, else None."""
    path = plans_dir / f"plan-{key}.json"
    try:
        if json.loads(path.with_suffix(".id.json").read_text()) != identity:
            return None
        return {"plan_json": path.read_text()}
    except (OSError, ValueError):
        return None


def store_plan(plans_dir: Path, key: str, identity: dict, answer: dict) -> None:
    """Keep a plan made now (``runner.make_plan``'s answer) with its identity and log."""
    if "plan_json" not in answer:
        return
    plans_dir.mkdir(parents=True, exist_ok=True)
    path = plans_dir / f"plan-{key}.json"
    path.with_suffix(".log").write_text(answer.get("log", ""))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(answer["plan_json"])
    os.replace(tmp, path)
    _write_json_atomic(path.with_suffix(".id.json"), identity)
