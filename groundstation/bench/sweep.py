"""Benchmark of the sweep engine: ``groundstation bench sweep [--json]``.

The same short sweep (missions/paper.toml as a 10 s mission at 20 m whose end is 141 m from the
start: 47 s simulated per flight, real loopback lockstep flights with their sim-vehicle child and
recording) on a LocalCluster of 1 and of 2 workers (processes, 1 thread each). Each cluster is
started and its workers warmed (their forkserver has imported the ground station) before the
clock starts, and every configuration flies one plan made beforehand, so ``missions_per_s`` is
flights per wall second of the sweep itself. Per row: ``missions_per_s``, the median and p99 of
one run's wall time (start to result, on its worker), the CPU time of every process of the
sweep (user + sys: ``cpu_s``, ``cpu_s_per_mission``; of it the flights with their vehicles per
mission, and the sweep's own overhead: client, scheduler, workers, forkservers), ``cores_busy``
(``cpu_s`` / wall), ``workers_busy`` (the share of the window each worker had a flight running),
the whole machine's busy cores and the other sessions' share of them (/proc/stat), and the load
average before and after. The 2-worker rows also have ``scaling`` = their missions_per_s over the
1-worker rows' median, and ``cpu_ceiling_scaling`` = min(workers, cores / the 1-worker rows'
``cores_busy``): the most 2 workers can fly if they are CPU-bound (docs/sweep.md).
``--repeats R`` alternates the configurations R times (1, 2, 1, 2, ...), one row each.
``--files dask``: each run's files come back to the sweep's directory through Dask (as on a remote
cluster) instead of being written there by the local workers.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HELP = "the sweep engine: missions per second with 1 and 2 Dask workers on the same short sweep"
SHORT = ("mission.duration_s=10", "scene.end_m=[400.0, 100.0]", "mission.altitude_m=20")
FILES = ("shared", "dask")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mission",
        type=Path,
        default=None,
        help="mission file (default: the repository's missions/paper.toml)",
    )
    parser.add_argument(
        "--seeds", type=int, default=12, help="flights per configuration (default 12)"
    )
    parser.add_argument(
        "--workers", default="1,2", help="comma list of worker counts (default 1,2)"
    )
    parser.add_argument("--repeats", type=int, default=1, help="rounds over the worker counts")
    parser.add_argument(
        "--isolation",
        choices=("fork", "subprocess"),
        default="fork",
        help="how a worker starts each flight (groundstation sweep --isolation)",
    )
    parser.add_argument(
        "--files",
        choices=FILES,
        default="shared",
        help="how each run's files reach the sweep's directory: shared (default: the local "
        "workers write them there) or dask (returned through Dask as a remote cluster's are)",
    )
    parser.add_argument(
        "--no-cpu-latency-hold",
        action="store_true",
        help="fly without the CPU wake-up latency request (groundstation sweep "
        "--no-cpu-latency-hold)",
    )


def _tree_cpu_s() -> tuple[float, float]:
    """(the sweep's own CPU s: this process, the workers and their forkservers; the flights' CPU s:
    what those processes reaped, i.e. every finished flight with its vehicle), user + sys."""
    import psutil

    me = psutil.Process()
    own = flights = 0.0
    for p in [me, *me.children(recursive=True)]:
        try:
            t = p.cpu_times()
        except psutil.NoSuchProcess:
            continue
        own += t.user + t.system
        flights += t.children_user + t.children_system
    return own, flights


def _machine_jiffies() -> tuple[int, int, int]:
    """(busy, steal, total) clock ticks of the whole machine, every CPU (/proc/stat): busy is
    user + nice + system + irq + softirq of every process, ours and the other sessions'."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return 0, 0, 0
    user, nice, system, _idle, _iowait, irq, softirq, steal = v
    return user + nice + system + irq + softirq, steal, sum(v)


def measure(
    mission: Path,
    seeds: int,
    workers: int,
    work: Path,
    plans_dir: Path,
    isolation: str = "fork",
    fly_args: tuple[str, ...] = (),
    files: str = "shared",
) -> dict:
    import numpy as np

    from groundstation.sweep import runner
    from groundstation.sweep.engine import client_for, run_sweep
    from groundstation.sweep.spec import RunSpec, run_id_of

    runs = [
        RunSpec(
            run_id=run_id_of("", {}, s, (*SHORT, f"wind.seed={s}")),
            mission=mission,
            overrides=SHORT,
            seed=s,
        )
        for s in range(seeds)
    ]
    out = Path(tempfile.mkdtemp(prefix=f"w{workers}-", dir=work))
    with client_for(workers) as client:
        client.run(runner.warm)
        load0 = os.getloadavg()
        (own0, fl0), m0, t0 = _tree_cpu_s(), _machine_jiffies(), time.monotonic()
        res = run_sweep(
            runs,
            out,
            client,
            plan_mode="shared",
            isolation=isolation,
            fly_args=fly_args,
            progress_stream=None,
            plans_dir=plans_dir,
            write_table=False,
            shared=files == "shared",
        )
        wall = time.monotonic() - t0
        own1, fl1 = _tree_cpu_s()
        m1 = _machine_jiffies()
        own, flights = own1 - own0, fl1 - fl0
        load1 = os.getloadavg()
    walls = np.array([r["run_wall_s"] for r in res.rows if "run_wall_s" in r])
    done = sum(r.get("status") == "completed" for r in res.rows)
    ncpu = os.cpu_count() or 1
    ticks = max(m1[2] - m0[2], 1)
    machine = (m1[0] - m0[0]) / ticks * ncpu  # cores busy, every process on the machine
    ours = (own + flights) / wall
    return {
        "workers": workers,
        "isolation": isolation,
        "files": files,
        "cpu_latency_hold": "; ".join(sorted({str(r.get("cpu_latency_hold")) for r in res.rows})),
        "missions": len(runs),
        "completed": done,
        "wall_s": round(wall, 3),
        "missions_per_s": round(done / wall, 4),
        "run_wall_median_s": round(float(np.median(walls)), 3) if len(walls) else None,
        "run_wall_p99_s": round(float(np.percentile(walls, 99)), 3) if len(walls) else None,
        "cpu_s": round(own + flights, 2),
        "cpu_s_per_mission": round((own + flights) / max(done, 1), 3),
        "flight_cpu_s_per_mission": round(flights / max(done, 1), 3),
        "sweep_overhead_cpu_s": round(own, 2),
        "cores_busy": round(ours, 3),
        # the run's flights were running this share of the time on each worker (the rest: a
        # worker between two runs: Dask's hand-over, the run directory, the row)
        "workers_busy": round(float(walls.sum()) / (wall * workers), 3) if len(walls) else None,
        "machine_cores_busy": round(machine, 3),
        "other_cores_busy": round(max(machine - ours, 0.0), 3),
        "steal_cores": round((m1[1] - m0[1]) / ticks * ncpu, 3),
        "load_avg_1m_start": round(load0[0], 2),
        "load_avg_1m_end": round(load1[0], 2),
    }


def run(args: argparse.Namespace) -> list[dict]:
    import numpy as np

    if args.mission is None:
        args.mission = ROOT / "missions" / "paper.toml"

    from groundstation.sweep import rundir, runner
    from groundstation.sweep.engine import client_for, plan_identity, plan_key
    from groundstation.sweep.spec import RunSpec
    from groundstation.sweep.transfer import MissionData

    counts = [int(w) for w in str(args.workers).split(",") if w.strip()]
    if not counts or min(counts) < 1 or args.seeds < 1 or args.repeats < 1:
        print(
            f"error: --workers {args.workers!r} / --seeds {args.seeds} / --repeats "
            f"{args.repeats}: expected positive counts",
            file=sys.stderr,
        )
        raise SystemExit(2)
    rows = []
    fly_args = ("--no-cpu-latency-hold",) if args.no_cpu_latency_hold else ()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as d:
        work = Path(d)
        plans = work / "plans"
        with client_for(1) as client:  # the one plan every configuration flies, made untimed
            r0 = RunSpec(run_id="plan", mission=args.mission, overrides=SHORT, seed=0)
            key, sets = plan_key(r0)
            mission = MissionData.read(args.mission)
            answer = client.submit(
                runner.make_plan,
                "bench",
                mission,
                list(sets),
                timeout_s=600,
                isolation=args.isolation,
                pure=False,
            ).result()
            ident = plan_identity(args.mission, mission.sha256, sets)
            rundir.store_plan(plans, key, ident, answer)
        for _ in range(args.repeats):
            for w in counts:
                rows.append(
                    measure(
                        args.mission,
                        args.seeds,
                        w,
                        work,
                        plans,
                        args.isolation,
                        fly_args,
                        args.files,
                    )
                )
    one = [r for r in rows if r["workers"] == 1]
    if one:
        base = float(np.median([r["missions_per_s"] for r in one]))
        # the CPU ceiling: w workers on n cores fly at most n / (CPU s per mission) missions/s,
        # i.e. n / (cores one worker keeps busy) times one worker's rate, and never more than w
        cores1 = float(np.median([r["cores_busy"] for r in one]))
        ncpu = os.cpu_count() or 1
        for r in rows:
            if r["workers"] != 1:
                r["scaling"] = round(r["missions_per_s"] / base, 3)
                r["cpu_ceiling_scaling"] = round(min(r["workers"], ncpu / cores1), 3)
    return rows
