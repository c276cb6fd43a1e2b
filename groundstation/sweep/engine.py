"""The sweep engine (the client side): which runs are still to fly, their plans, Dask, the
progress, a stop that lands every flight, and the results table.

Every run is a task on a Dask worker (:func:`runner.execute`: ``groundstation fly MISSION --set
... --quiet`` with its child sim-vehicle). A task carries what its run needs as data (the mission's
text, the plan's), and its run's directory ends up in ``OUT/runs/<run_id>/`` on the client: the
worker writes it there when it sees ``OUT`` at the same path (a local cluster's workers, or a
shared directory the spec names), else returns its files through Dask and the client writes them
(:mod:`.rundir`). With ``plan = "shared"`` the runs whose planning problems are equal fly one plan
(``groundstation plan``, a task the runs depend on, kept in ``OUT/plans/``), as ``fly --plan``
does; ``"per_run"``: each flight plans itself.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import signal
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from . import rundir, runner, table
from .progress import Progress
from .spec import RunSpec, SpecError
from .transfer import MissionData

ISOLATIONS = runner.ISOLATIONS
PLAN_TIMEOUT_S = 600.0  # a plan is not a flight: the runs' --timeout does not apply
OK = ("completed",)  # a run whose status is not one of these counts as failed


NOT_FINAL = rundir.NOT_FINAL


def read_missions(runs: Sequence[RunSpec]) -> dict[Path, MissionData]:
    """Each mission file the runs fly, read once on the client: the tasks carry its text."""
    out: dict[Path, MissionData] = {}
    for r in runs:
        if r.mission not in out:
            out[r.mission] = MissionData.read(r.mission)
    return out


def identity(run: RunSpec, mission_sha: str, plan_mode: str) -> dict:
    return {**run.identity(), "mission_sha256": mission_sha, "plan_mode": plan_mode}


def plan_key(run: RunSpec) -> tuple[str, tuple[str, ...]]:
    """(hash of the planning problem, the overrides to plan with): runs with equal problems
    share one plan. The problem is the planner's own input (``problem_from_mission``)."""
    from ..mission import load_mission
    from ..planning import problem_from_mission

    sets = run.fly_sets() if run.plan_sets is None else run.plan_sets
    try:
        problem = problem_from_mission(load_mission(run.mission, sets))
        text = repr(problem)
    except ValueError as e:  # too short for its limits: the run fails with fly's own reason
        text = f"error: {e}"
    return hashlib.sha1(text.encode()).hexdigest()[:12], tuple(sets)


def plan_identity(mission: Path, mission_sha: str, sets) -> dict:
    """What must match for a stored plan to be reused (``plans/plan-<key>.id.json``)."""
    return {"mission": str(mission), "mission_sha256": mission_sha, "plan_sets": list(sets)}


# ------------------------------------------------------------------------------------ cluster
WORKERS_TIMEOUT_S = 120.0  # --scheduler: how long to wait for the workers asked for
LOCAL_CLUSTER_CONFIG = {
    # An idle 2-worker LocalCluster used 14 % of a core with Dask's defaults (the workers'
    # statistical profiler samples every 10 ms, the event-loop tick is 20 ms, memory monitors run
    # every 100 ms) and 1.9 % with these (measured here, 10 s idle); a flight is seconds long.
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    # each run is a multiprocessing child of its worker (runner.py), which a daemonic process may
    # not have; the nanny still stops its worker, and the runs' vehicles exit with their flights
    "distributed.worker.daemon": False,
}


@contextlib.contextmanager
def client_for(
    workers: int | None = None,
    scheduler: str | None = None,
    say: Callable[[str], None] = lambda _m: None,
) -> Iterator:
    """A Dask client: a LocalCluster of ``workers`` processes (default: one per core), one
    thread each, or the cluster at ``scheduler`` (tcp://HOST:PORT; waits for ``workers``).

    The local workers ignore SIGINT: a terminal's Ctrl-C is the sweep's, which stops the flights
    itself (they land) before the workers are shut down."""
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as e:
            raise SpecError(
                f"--scheduler {scheduler!r}: no Dask scheduler answered ({e})"
            ) from None
        try:
            try:  # at least one: the runs would wait for ever on a cluster without workers
                client.wait_for_workers(workers or 1, timeout=WORKERS_TIMEOUT_S)
            except TimeoutError:
                raise SpecError(
                    f"--scheduler {scheduler!r}: {len(client.scheduler_info()['workers'])} "
                    f"workers after {WORKERS_TIMEOUT_S:g} s; expected {workers or 1}"
                ) from None
            say(f"sweep: scheduler {scheduler}, {len(client.scheduler_info()['workers'])} workers")
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        # SIGINT ignored while the cluster starts: its worker processes inherit that (a
        # terminal's Ctrl-C reaches the whole process group; the sweep handles it: the flights
        # land, then the workers are shut down), and the preload keeps it so for a worker
        # started later. A Ctrl-C in these 1-3 s is lost (a blocked signal is not inherited by
        # multiprocessing's spawned workers, an ignored one is).
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        cluster = client = None
        try:
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.CRITICAL,  # a failed run is in its row; shutdown is quiet
                preload=["groundstation.sweep.workerinit"],
            )
            client = Client(cluster)
            signal.signal(signal.SIGINT, previous)
            say(f"sweep: local cluster, {n} worker processes x 1 thread")
            yield client
        finally:
            signal.signal(signal.SIGINT, previous)
            if client is not None:
                with contextlib.suppress(Exception):
                    client.close()
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()


# ------------------------------------------------------------------------------------ the sweep
class Stop:
    """A stop request (Ctrl-C): the first stops the sweep (flights land), a second stops waiting
    for them. ``request`` is safe in a signal handler."""

    def __init__(self):
        self.requests = 0

    def request(self, *_args) -> None:
        self.requests += 1

    def is_set(self) -> bool:
        return self.requests > 0

    @property
    def hard(self) -> bool:
        return self.requests > 1


@dataclass
class SweepResult:
    rows: list[dict]  # one per finished run, in the spec's order
    flown: int  # finished in this session
    skipped: int  # found finished
    failed: int
    total: int
    interrupted: bool
    table_paths: tuple[Path, Path] | None = None
    started: list[dict] = field(default_factory=list)  # every row received (incl. interrupted)

    @property
    def complete(self) -> bool:
        return len(self.rows) == self.total


def pending_and_done(
    runs: Sequence[RunSpec],
    out_dir: Path,
    plan_mode: str,
    retry_failed: bool = False,
    missions: dict[Path, MissionData] | None = None,
) -> tuple[list[RunSpec], dict[str, dict], dict]:
    """(runs still to fly, {run_id: stored row}, {run_id: identity}) for a sweep in out_dir."""
    missions = read_missions(runs) if missions is None else missions
    todo, done, ids = [], {}, {}
    for r in runs:
        ids[r.run_id] = identity(r, missions[r.mission].sha256, plan_mode)
        row = rundir.stored_result(out_dir / "runs" / r.run_id, ids[r.run_id])
        if row is not None and not (retry_failed and row.get("status") not in OK):
            done[r.run_id] = row
        else:
            todo.append(r)
    return todo, done, ids


def workers_share(client) -> bool:
    """Whether ``client``'s workers see the client's files at the same paths: a LocalCluster
    this process started (its workers are its own processes, on this machine)."""
    from dask.distributed import LocalCluster

    return isinstance(getattr(client, "cluster", None), LocalCluster)


def run_sweep(
    runs: Sequence[RunSpec],
    out_dir: Path,
    client,
    *,
    timeout_s: float = 600.0,
    plan_mode: str = "shared",
    isolation: str = "fork",
    retry_failed: bool = False,
    fly_args: Sequence[str] = (),
    stop: Stop | None = None,
    progress_stream=sys.stderr,
    say: Callable[[str], None] | None = None,
    write_table: bool = True,
    plans_dir: Path | None = None,
    shared: bool | None = None,
) -> SweepResult:
    """Fly every run not already finished in ``out_dir`` on ``client``'s workers, then write
    ``out_dir/results.parquet`` and ``results.csv`` (every finished run, also after a stop).

    ``shared``: the workers see ``out_dir`` at the same path and write the run directories there
    themselves; False: each run's files come back through Dask and are written here; None
    (default): shared for a LocalCluster this process started (:func:`workers_share`), else not.
    """
    out_dir = Path(out_dir)
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    stop = stop or Stop()
    shared = workers_share(client) if shared is None and client is not None else bool(shared)
    plans_dir = out_dir / "plans" if plans_dir is None else Path(plans_dir)
    missions = read_missions(runs)
    todo, stored, ids = pending_and_done(runs, out_dir, plan_mode, retry_failed, missions)
    quiet = progress_stream is None
    progress = Progress(
        len(runs),
        skipped=len(stored),
        stream=open(os.devnull, "w") if quiet else progress_stream,  # noqa: SIM115
        bar=False if quiet else None,
    )
    say = say or progress.say
    if stored:
        say(f"sweep: {len(stored)} of {len(runs)} runs already done in {out_dir}, skipped")
    sweep_id = uuid.uuid4().hex[:12]
    plans: dict[str, object] = {}  # plan key -> a stored plan (data) or the task making it
    making: dict[str, tuple[object, dict]] = {}  # plan key -> (its task, its identity)
    futures = {}
    runs_dir = out_dir.resolve() / "runs"
    try:
        if stop.is_set():  # stopped while the cluster started: nothing starts
            todo = []
        keys = {r.run_id: plan_key(r) for r in todo} if plan_mode == "shared" else {}
        for r in todo if keys else ():
            key, sets = keys[r.run_id]
            if key in plans:
                continue
            ident = plan_identity(r.mission, ids[r.run_id]["mission_sha256"], sets)
            plans[key] = rundir.stored_plan(plans_dir, key, ident)
            if plans[key] is None:
                plans[key] = client.submit(
                    runner.make_plan,
                    sweep_id,
                    missions[r.mission],
                    list(sets),
                    timeout_s=max(timeout_s, PLAN_TIMEOUT_S),
                    isolation=isolation,
                    key=f"plan-{key}-{sweep_id}",
                    priority=len(todo) + 1,
                    pure=False,
                )
                making[key] = (plans[key], ident)
        for i, r in enumerate(todo):
            rundir.forget_result(runs_dir / r.run_id)
            futures[r.run_id] = client.submit(
                runner.execute,
                sweep_id,
                r.run_id,
                missions[r.mission],
                list(r.fly_sets()),
                columns=_columns(r),
                timeout_s=timeout_s,
                isolation=isolation,
                plan=plans[keys[r.run_id][0]] if keys else None,
                fly_args=tuple(fly_args),
                shared_dir=str(runs_dir.parent) if shared else None,
                key=f"fly-{r.run_id}-{sweep_id}",
                priority=len(todo) - i,
                pure=False,
            )

        def land(row: dict) -> dict:  # the row's paths absolute: the table is read anywhere
            return rundir.land(row, runs_dir / row["run_id"], ids[row["run_id"]])

        def keep_plan(key: str, ident: dict, answer: dict) -> None:
            rundir.store_plan(plans_dir, key, ident, answer)

        new = _collect(client, futures, making, progress, stop, sweep_id, say, land, keep_plan)
    finally:
        progress.close()
    rows_by_id = {**stored, **{k: v for k, v in new.items() if v["status"] not in NOT_FINAL}}
    rows = [rows_by_id[r.run_id] for r in runs if r.run_id in rows_by_id]
    result = SweepResult(
        rows=rows,
        flown=sum(1 for v in new.values() if v["status"] not in NOT_FINAL),
        skipped=len(stored),
        failed=sum(1 for v in rows if v.get("status") not in OK),
        total=len(runs),
        interrupted=stop.is_set(),
        started=list(new.values()),
    )
    if write_table and rows:
        result.table_paths = table.write(rows, out_dir, [k for r in runs for k in _columns(r)])
    return result


def _columns(r: RunSpec) -> dict:
    """The run's override values and seed as table columns (dotted mission keys)."""
    cols = {"seed": r.seed, **dict(r.columns)}
    if r.name:
        cols["name"] = r.name
    return cols


STOP_WAIT_S = runner.STOP_GRACE_S + 15.0


def _collect(
    client,
    futures: dict,
    plans: dict,
    progress: Progress,
    stop: Stop,
    sweep_id: str,
    say,
    land: Callable[[dict], dict],
    keep_plan: Callable[[str, dict, dict], None],
) -> dict[str, dict]:
    """Wait for every run, landing each row as it comes (``land``: its files written under the
    sweep's directory) and keeping each plan made (``keep_plan``); on ``stop`` tell the workers
    to stop the sweep (flights land, queued runs return at once) and wait for what is running,
    at most STOP_WAIT_S. ``futures`` and ``plans`` are emptied as they finish: a finished task is
    released at once (its row, files included, no longer held on its worker)."""
    rows: dict[str, dict] = {}
    pending = futures
    stop_at = None
    while pending:
        if stop.is_set() and stop_at is None:
            stop_at = time.monotonic()
            say(
                "sweep: stopping: the running flights land, no new run starts (Ctrl-C again to "
                "stop waiting)"
            )
            with contextlib.suppress(Exception):
                client.run(runner.stop, sweep_id)
        if stop_at is not None and (stop.hard or time.monotonic() - stop_at > STOP_WAIT_S):
            with contextlib.suppress(Exception):
                client.run(runner.kill, sweep_id)
            with contextlib.suppress(Exception):
                client.cancel(list(pending.values()))
            break
        for key in [k for k, (f, _) in plans.items() if f.done()]:
            f, ident = plans.pop(key)
            try:
                answer = f.result()
            except Exception:  # noqa: BLE001 - a lost plan: its runs say why
                continue
            keep_plan(key, ident, answer)
        finished = [rid for rid, f in pending.items() if f.done()]
        for rid in finished:
            f = pending.pop(rid)
            try:
                row = land(f.result())
            except Exception as e:  # noqa: BLE001 - a worker died, a bug: recorded, never fatal
                row = {"run_id": rid, "status": "error", "reason": f"{type(e).__name__}: {e}"}
            f.release()
            rows[rid] = row
            if row["status"] not in NOT_FINAL:
                progress.update(failed=row["status"] not in OK)
                if row["status"] not in OK:
                    say(f"sweep: {rid}: {row['status']}: {row.get('reason', '')}")
        if not finished and pending:
            _wait_first([*pending.values(), *(f for f, _ in plans.values())], 0.1)
    return rows


def _wait_first(futures: list, timeout_s: float) -> None:
    """Until one of the futures is done, at most timeout_s (the loop checks for a stop at least
    that often). Not a fixed sleep: the last run's row is taken at once (a 0.1 s sleep was 1 %
    of the bench's 12-flight sweep)."""
    from dask.distributed import wait

    try:
        wait(futures, timeout=timeout_s, return_when="FIRST_COMPLETED")
    except TimeoutError:
        pass
