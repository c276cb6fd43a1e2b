"""``groundstation replay RECORDING.rrd``: recompute every figure of summary.json from a recording."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .common import fail, format_figure

NAME = "replay"
HELP = "recompute a flight's summary figures from its recording alone (--json, --view, --web)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", type=Path, metavar="RECORDING.rrd", help="a flight recording")
    p.add_argument(
        "--json", action="store_true", help="print the figures as JSON (as in summary.json)"
    )
    p.add_argument(
        "--view",
        action="store_true",
        help="also open the native Rerun viewer on the file (needs a display; exit 1 if it "
        "cannot open)",
    )
    p.add_argument(
        "--web",
        action="store_true",
        help="also serve the file in Rerun's web viewer on 127.0.0.1 and print the URL to open "
        "in a browser (headless machines, ssh); runs until Ctrl-C",
    )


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
            print(f"{k:<{width}}  {format_figure(v)}")
    if args.view:
        from ..telemetry.viewer import open_native

        result = open_native(args.recording)
        print(result.message, file=sys.stdout if result.opened else sys.stderr)
        if not result.opened:
            return 1
    if args.web:
        return _serve(args.recording)
    return 0


def _serve(path: Path) -> int:
    """Serve the recording in the web viewer on 127.0.0.1 until Ctrl-C; print the URL."""
    import signal

    from ..telemetry.viewer import serve_web

    try:
        server = serve_web(path)
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1

    stopping: list[int] = []

    def _stop(*_):  # the first SIGTERM stops the wait; any later one waits for the stop too
        if not stopping:
            stopping.append(1)
            raise KeyboardInterrupt

    # SIGTERM is handled from before the URL is printed (whoever reads the URL may stop us at
    # once) until the viewer has been stopped (a SIGTERM then must not kill us with the viewer
    # left running): CI saw exit -15 once under load.
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        print(f"web viewer: {server.url}", flush=True)
        print(
            "(on 127.0.0.1 only: from another machine, forward both ports of the URL with ssh -L; "
            "Ctrl-C stops)",
            flush=True,
        )
        rc = server.proc.wait()
        print(f"error: the web viewer exited by itself (exit code {rc})", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        server.stop()
        signal.signal(signal.SIGTERM, previous)
