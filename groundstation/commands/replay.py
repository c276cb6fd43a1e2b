"""``groundstation replay RECORDING.rrd``: recompute every figure of summary.json from a recording."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from .common import fail

NAME = "replay"
HELP = "recompute a flight's summary figures from its recording alone (--json, --view)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", type=Path, metavar="RECORDING.rrd", help="a flight recording")
    p.add_argument(
        "--json", action="store_true", help="print the figures as JSON (as in summary.json)"
    )
    p.add_argument("--view", action="store_true", help="also open the Rerun viewer on the file")


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.6g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items()) or "-"
    return str(v)


def _json_default(x):
    return str(x)


def run(args: argparse.Namespace) -> int:
    from ..telemetry.replay import RecordingError, flight_metrics, load

    try:
        rec = load(args.recording)
        figures = flight_metrics(rec)
    except RecordingError as e:
        return fail(e)
    if args.json:
        print(json.dumps(figures, indent=2, allow_nan=True, default=_json_default))
    else:
        if not rec.complete:
            print(
                f"note: {args.recording}: truncated tail (a killed flight?); read what was written"
            )
        width = max(len(k) for k in figures)
        for k, v in figures.items():
            print(f"{k:<{width}}  {_fmt(v)}")
    if args.view:
        from ..telemetry.rerun_sink import open_viewer

        msg = open_viewer(args.recording)
        if msg:
            print(msg)
    return 0
