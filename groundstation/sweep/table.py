"""The sweep's results table: one row per run, every scalar figure of its summary.json, the
overrides and the seed as columns, the status and the failure reason; Parquet and CSV."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

# first columns, in this order (the rest: overrides, then summary figures, alphabetically)
LEAD = ("run_id", "seed", "status", "reason")
TAIL = ("exit_code", "run_wall_s", "worker_pid", "worker_host", "run_dir", "summary")


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def row_from_summary(summary: Mapping[str, Any]) -> dict:
    """Every scalar key of a summary.json (nested tables and lists are left to the file)."""
    return {k: v for k, v in summary.items() if _scalar(v)}


def frame(rows: Iterable[Mapping[str, Any]], override_keys: Iterable[str] = ()):
    """A pandas DataFrame of the rows, columns ordered: LEAD, overrides, figures, TAIL. A column
    whose values mix types (e.g. an override that is 5 in one run and "x" in another) is text."""
    import pandas as pd

    rows = [dict(r) for r in rows]
    keys = list(dict.fromkeys(k for r in rows for k in r))
    over = [k for k in dict.fromkeys(override_keys) if k in keys and k not in LEAD + TAIL]
    lead = [k for k in LEAD if k in keys]
    tail = [k for k in TAIL if k in keys]
    rest = sorted(set(keys) - set(lead) - set(over) - set(tail))
    df = pd.DataFrame(rows, columns=[*lead, *over, *rest, *tail])
    for col in df.columns:
        kinds = {_kind(v) for v in df[col] if not _missing(v)}
        if len(kinds) > 1 and kinds != {"int", "float"}:
            df[col] = [None if _missing(v) else str(v) for v in df[col]]
    return df


def _missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int | float):
        return "int" if isinstance(v, int) else "float"
    return type(v).__name__


def write(
    rows, out_dir: Path, override_keys: Iterable[str] = (), stem: str = "results"
) -> tuple[Path, Path]:
    """``out_dir/<stem>.parquet`` and ``<stem>.csv`` (written whole, then renamed into place)."""
    import os

    df = frame(rows, override_keys)
    pq, csv = out_dir / f"{stem}.parquet", out_dir / f"{stem}.csv"
    df.to_parquet(pq.with_suffix(".parquet.tmp"), index=False, engine="pyarrow")
    df.to_csv(csv.with_suffix(".csv.tmp"), index=False)
    os.replace(pq.with_suffix(".parquet.tmp"), pq)
    os.replace(csv.with_suffix(".csv.tmp"), csv)
    return pq, csv
