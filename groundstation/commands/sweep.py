"""``groundstation sweep SPEC.toml``: every run of a sweep spec is a real loopback lockstep flight
(``fly MISSION --set ... --quiet`` with its child sim-vehicle) on Dask; one results table.

Exit codes: 0 every run completed; 1 the sweep ran to its end but some runs failed (each with its
reason in the table); 2 a bad spec or option (one line); 130 stopped by Ctrl-C (the flights that
were running land; the table of what finished is written; running it again continues).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from pathlib import Path

from .common import fail

NAME = "sweep"
HELP = "fly every run of a sweep spec (grid / list of --set overrides x seeds) on Dask; one results table"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", type=Path, metavar="SPEC.toml", help="sweep spec (docs/sweep.md)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="the sweep's directory (runs/, plans/, results.parquet, results.csv); default: the "
        "spec's out_dir, else logs/sweeps/<spec name>. Running again skips the runs already done",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes, one thread each (default: one per core); with --scheduler: "
        "wait for N workers",
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run on this existing Dask cluster instead of a local one (its workers need this "
        "package; each run's files come back to --out through Dask, docs/sweep.md)",
    )
    p.add_argument(
        "--isolation",
        choices=("fork", "subprocess"),
        default="fork",
        help="how a worker starts each flight: fork (default: a fork of a warm process that has "
        "imported the ground station) or subprocess (a new interpreter per flight)",
    )
    p.add_argument(
        "--retry-failed", action="store_true", help="fly again the runs that finished but failed"
    )
    p.add_argument(
        "--no-cpu-latency-hold",
        action="store_true",
        help="fly every run with fly --no-cpu-latency-hold (no CPU wake-up latency request)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="wall-time limit of one run (default: the spec's timeout_s, else 600)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress, only the result lines")


def run(args: argparse.Namespace) -> int:
    from ..sweep.engine import Stop, client_for, pending_and_done, run_sweep
    from ..sweep.spec import SpecError, load_spec

    try:
        spec = load_spec(args.spec)
        if args.workers is not None and args.workers < 1:
            raise SpecError(f"--workers {args.workers}: expected a number of workers >= 1")
        if args.timeout is not None and not args.timeout > 0:
            raise SpecError(f"--timeout {args.timeout}: expected a wall-time limit in s > 0")
        if spec.shared_dir and args.out and args.out.resolve() != spec.shared_dir.resolve():
            raise SpecError(
                f"--out {str(args.out)!r}: the spec's shared_dir {str(spec.shared_dir)!r} is the "
                "sweep's directory (its workers write there); expected no --out or the same"
            )
    except SpecError as e:
        return fail(e)
    out = args.out or spec.shared_dir or spec.out_dir or Path("logs") / "sweeps" / args.spec.stem
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    say(f"sweep: {len(spec.runs)} runs of {spec.mission} in {out}")
    stop = Stop()
    retry = args.retry_failed
    todo, _, _ = pending_and_done(spec.runs, Path(out), spec.plan, retry)
    previous = signal.signal(signal.SIGINT, stop.request)  # also while the cluster starts
    try:
        with (
            client_for(args.workers, args.scheduler, say=say) if todo else contextlib.nullcontext()
        ) as client:
            res = run_sweep(
                spec.runs,
                out,
                client,
                timeout_s=args.timeout or spec.timeout_s,
                plan_mode=spec.plan,
                isolation=args.isolation,
                retry_failed=retry,
                fly_args=("--no-cpu-latency-hold",) if args.no_cpu_latency_hold else (),
                stop=stop,
                progress_stream=None if args.quiet else sys.stderr,
                # a local cluster's workers write into OUT; a remote one's too when the spec
                # names the directory they share, else their runs come back through Dask
                shared=True if spec.shared_dir else None,
            )
    except SpecError as e:
        return fail(e)
    finally:
        signal.signal(signal.SIGINT, previous)
    failed = [r for r in res.rows if r.get("status") != "completed"]
    for r in failed[:20]:
        say(f"  failed: {r['run_id']}: {r.get('status')}: {r.get('reason', '')}")
    if len(failed) > 20:
        say(f"  ... and {len(failed) - 20} more (the table has every reason)")
    if res.table_paths:
        pq, csv = res.table_paths
        say(
            f"sweep: {len(res.rows)} of {res.total} runs in the table ({res.flown} flown now, "
            f"{res.skipped} skipped, {res.failed} failed): {pq}, {csv}"
        )
        print(pq, flush=True)
    if res.interrupted:
        say(
            f"sweep: stopped; {res.total - len(res.rows)} runs left: run the same command again "
            "to continue"
        )
        return 130
    return 0 if not failed else 1
