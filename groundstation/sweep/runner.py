"""One sweep run on a worker: ``groundstation fly MISSION --set ... --quiet`` with a wall-time
limit, a stop that lands the vehicle, and one result row.

Two ways to start the command (``isolation``), both ``multiprocessing`` contexts running the
same function (:func:`run_command`: ``groundstation.cli.main(argv)``) in a process of its own (its
own session: a terminal's Ctrl-C reaches only the sweep, which stops the runs one by one):
``"fork"`` (default) forks it from this worker's forkserver, which has imported what a flight
uses (``PRELOAD``, ground station and vehicle program) once, and the flight forks its vehicle in
turn (``fly --vehicle-start fork``): about 1.5-2 s of CPU less per flight than new interpreters;
``"subprocess"`` spawns a new interpreter per run, whose vehicle is ``python -m sim_vehicle``.

A task carries what its run needs as data (the mission's text, the plan's, the overrides) and
needs nothing of the client's disk: the worker writes the mission and the plan into a temporary
directory of its own and flies from there. The run's files (``fly.log`` and fly's own
``<mission>-<UTC stamp>/``: summary.json, recording.rrd, vehicle.log) are written into the
sweep's directory directly when the worker sees it at the client's path (``shared_dir``), else
returned with the row (``files``); the client lands them under its ``--out`` (:mod:`.rundir`).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

from ..vehicle_child import VEHICLE_MODULES, as_new_process
from .table import row_from_summary
from .transfer import MissionData, collect_files

STOP_GRACE_S = 30.0  # after SIGINT (fly lands in lockstep within about 1 s), then SIGKILL

_lock = threading.Lock()
_running: dict[str, tuple[str, int]] = {}  # run key -> (sweep id, pid)
_stopped: set[str] = set()  # sweep ids asked to stop on this worker


# ------------------------------------------------------------------------------------ stopping
def stop(sweep_id: str) -> int:
    """Stop a sweep on this worker: runs not started return "cancelled", running flights get
    SIGINT (they land and exit 130). Returns how many flights were signalled."""
    with _lock:
        _stopped.add(sweep_id)
        pids = [pid for sid, pid in _running.values() if sid == sweep_id]
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGINT)
    return len(pids)


def kill(sweep_id: str) -> int:
    """SIGKILL this sweep's commands on this worker, with their children (a second Ctrl-C)."""
    with _lock:
        _stopped.add(sweep_id)
        pids = [pid for sid, pid in _running.values() if sid == sweep_id]
    for pid in pids:
        _kill_tree(pid)
    return len(pids)


def stopped(sweep_id: str) -> bool:
    with _lock:
        return sweep_id in _stopped


def _kill_tree(pid: int) -> None:
    """SIGKILL a command and its children (its sim-vehicle lives in a session of its own)."""
    import psutil

    try:
        proc = psutil.Process(pid)
        procs = [*proc.children(recursive=True), proc]
    except psutil.NoSuchProcess:
        return
    for p in procs:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()


# ------------------------------------------------------------------------------------ starters
PRELOAD = (
    "groundstation.cli",  # first: it sets OPENBLAS_NUM_THREADS before numpy is imported
    # pyarrow imports pandas the first time it converts a Python list (rerun's ViewCoordinates,
    # when the recording opens): 0.26 s of CPU in every flight otherwise
    "pandas",
    "pyarrow.pandas_compat",
    "pyarrow.vendored.version",
    "osqp",
    "groundstation.adapters",
    "groundstation.commands.fly",
    "groundstation.commands.plan",
    "groundstation.control.arducopter",
    "groundstation.control.mpc",
    "groundstation.control.osqp_backend",
    "groundstation.control.reference",
    "groundstation.link.mavlink_link",
    "groundstation.planning",
    "groundstation.telemetry.replay",
    "groundstation.telemetry.rerun_sink",
    "groundstation.wiring",
    # the flights fork their vehicles (fly --vehicle-start fork)
    "multiprocessing.popen_fork",
    *VEHICLE_MODULES,
)
"""What a flight and a plan import, imported once per worker by its forkserver before it forks
each of them (tests/sweep/test_sweep_imports.py checks a flight imports nothing more)."""


ISOLATIONS = ("fork", "subprocess")
DAEMONIC_WORKER = (
    "this Dask worker is a daemonic process (a nanny's default), which may not start the runs' "
    "processes: start the workers with DASK_DISTRIBUTED__WORKER__DAEMON=False in their "
    "environment (or dask worker --no-nanny)"
)


def _context(isolation: str):
    """The multiprocessing context that starts each command: "fork" forks it from this worker's
    forkserver, a single-threaded process that imports ``PRELOAD`` once (when it starts, on first
    use); "subprocess" spawns a new interpreter per command."""
    if isolation == "subprocess":
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(PRELOAD))  # effective until the forkserver has started
    return context


def run_command(argv: list[str], log: str) -> None:
    """``groundstation <argv>`` in the process of its own that a context started: its own
    session, stdout and stderr to ``log``, SIGINT as on a terminal (the flight lands and exits
    130; the sweep's local workers ignore SIGINT, and an ignored signal is inherited), the
    command's exit code as the process's."""
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    as_new_process(fd)
    os.close(fd)
    from groundstation import cli

    try:
        rc = int(cli.main(argv) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr, flush=True)
        rc = 130
    sys.exit(rc)


class _Command:
    """``run_command(argv, log)`` as a process started by the ``isolation``'s context."""

    def __init__(self, isolation: str, argv: list[str], log: Path):
        if multiprocessing.current_process().daemon:
            raise RuntimeError(DAEMONIC_WORKER)
        self.process = _context(isolation).Process(target=run_command, args=(argv, str(log)))
        self.process.start()
        self.pid = self.process.pid

    def wait(self, timeout_s: float) -> int | None:
        self.process.join(timeout_s)
        return self.process.exitcode


def warm() -> float:
    """Start this worker's forkserver now (it imports ``PRELOAD`` before its first fork): the
    bench times warm workers. Returns how long that took (s)."""
    t0 = time.monotonic()
    process = _context("fork").Process(target=int)  # a no-op: the server's start is the work
    process.start()
    process.join()
    return time.monotonic() - t0


# ------------------------------------------------------------------------------------ one run
def _reason_from_log(log: Path, rc: int | None) -> str:
    """The command's own last error line (``error: ...``, a traceback's last line)."""
    try:
        lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        lines = []
    errors = [ln for ln in lines if ln.startswith("error:")]
    last = errors[-1] if errors else (lines[-1] if lines else "")
    return f"exit code {rc}: {last}" if last else f"exit code {rc} without output"


def _summary_path(log: Path, run_dir: Path, started_wall: float) -> Path | None:
    """The summary fly printed (its last stdout line), else the newest one written since."""
    with contextlib.suppress(OSError):
        for ln in reversed(log.read_text(errors="replace").splitlines()):
            if ln.strip().endswith("summary.json") and Path(ln.strip()).is_file():
                return Path(ln.strip())
    found = [p for p in run_dir.glob("*/summary.json") if p.stat().st_mtime >= started_wall - 1]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def _run_command(
    sweep_id: str,
    key: str,
    argv: list[str],
    log: Path,
    timeout_s: float,
    isolation: str,
    poll_s: float = 0.05,
) -> tuple[int | None, float, bool]:
    """Run ``groundstation <argv>`` to its end: (exit code, wall s, timed out). At the time limit
    or a stop it gets SIGINT (a flight lands and writes its summary), SIGKILL (with its children)
    STOP_GRACE_S later."""
    t0 = time.monotonic()
    cmd = _Command(isolation, list(argv), log)
    with _lock:
        _running[key] = (sweep_id, cmd.pid)
    timed_out = False
    try:
        deadline, kill_at, rc = t0 + timeout_s, None, None
        while rc is None:
            rc = cmd.wait(poll_s)
            if rc is not None:
                break
            now = time.monotonic()
            if kill_at is None and now > deadline:
                timed_out = True
                with contextlib.suppress(ProcessLookupError):
                    os.kill(cmd.pid, signal.SIGINT)
                kill_at = now + STOP_GRACE_S
            elif kill_at is None and stopped(sweep_id):
                kill_at = now + STOP_GRACE_S  # stop() has sent the SIGINT
            elif kill_at is not None and now > kill_at:
                _kill_tree(cmd.pid)
                kill_at = now + 3600.0
    finally:
        with _lock:
            _running.pop(key, None)
    return rc, time.monotonic() - t0, timed_out


def _set_args(sets) -> list[str]:
    return [a for s in sets for a in ("--set", s)]


def execute(
    sweep_id: str,
    run_id: str,
    mission: MissionData,
    sets: list[str],
    *,
    columns: dict,
    timeout_s: float,
    isolation: str = "fork",
    plan: dict | None = None,
    fly_args: tuple[str, ...] = (),
    shared_dir: str | None = None,
) -> dict:
    """Fly ``groundstation fly MISSION --set <sets> --quiet [--plan PLAN]`` and return its row.

    Everything the run needs comes with the task: ``mission`` (the file's text), ``plan`` (a
    :func:`make_plan` answer: the plan's JSON text), the overrides. The worker writes them to a
    directory of its own (its temporary directory) and flies from there, so it may run anywhere,
    in any working directory. The run's directory is ``<shared_dir>/runs/<run_id>/`` when the
    client and this worker see ``shared_dir`` at the same path; otherwise it is made in the
    temporary directory and comes back in the row as ``files`` ({relative path: bytes}: fly.log,
    fly's ``<mission>-<stamp>/``), which the client writes under its ``--out``. The row's
    ``summary`` is relative to the run's directory."""
    base = {"run_id": run_id, **columns}
    if stopped(sweep_id):
        return {**base, "status": "cancelled", "reason": "the sweep was stopped"}
    if plan is not None and "error" in plan:
        return {**base, "status": "error", "reason": f"plan: {plan['error']}"}
    with tempfile.TemporaryDirectory(prefix=f"gs-sweep-{run_id[:40]}-") as tmp:
        work = Path(tmp)
        argv = ["fly", str(mission.write(work)), *_set_args(sets)]
        if plan is not None:
            (work / "plan.json").write_text(plan["plan_json"])
            argv += ["--plan", str(work / "plan.json")]
        rd = work / run_id if shared_dir is None else Path(shared_dir) / "runs" / run_id
        rd.mkdir(parents=True, exist_ok=True)
        argv += ["--log-dir", str(rd), "--quiet", *fly_args]
        if isolation == "fork":  # the flight has the vehicle program imported: it forks its vehicle
            argv.append("--vehicle-start")
            argv.append("fork")
        log = rd / "fly.log"
        wall0 = time.time()
        rc, wall, timed_out = _run_command(
            sweep_id, f"{sweep_id}/{run_id}", argv, log, timeout_s, isolation
        )
        row = {**base, **_outcome(log, rd, wall0, rc, timed_out, timeout_s, sweep_id)}
        row.update(
            exit_code=rc,
            run_wall_s=round(wall, 3),
            worker_pid=os.getpid(),
            worker_host=socket.gethostname(),
        )
        if shared_dir is None:
            row["files"] = collect_files(rd)
    return row


def _outcome(
    log: Path, rd: Path, wall0: float, rc, timed_out: bool, timeout_s: float, sweep_id: str
) -> dict:
    """The row's status and figures: the summary's (``summary`` relative to ``rd``) when fly
    wrote one, else why not."""
    summary = _summary_path(log, rd, wall0)
    if summary is not None:
        row = row_from_summary(json.loads(summary.read_text()))
        row["summary"] = summary.relative_to(rd).as_posix()
        if timed_out:
            row["reason"] = (
                f"timeout after {timeout_s:g} s wall ({row.get('reason') or row['status']})"
            )
            row["status"] = "timeout"
        return row
    if timed_out:
        return {"status": "timeout", "reason": f"timeout after {timeout_s:g} s wall, no summary"}
    if rc == 130 or stopped(sweep_id):
        return {"status": "interrupted", "reason": "the sweep was stopped"}
    return {"status": "error", "reason": _reason_from_log(log, rc)}


def make_plan(
    sweep_id: str,
    mission: MissionData,
    sets: list[str],
    *,
    timeout_s: float,
    isolation: str = "fork",
) -> dict:
    """``groundstation plan MISSION --set <sets> --quiet`` in a temporary directory of this
    worker: {"plan_json": the plan's text, "log": the command's output} or {"error": reason}."""
    if stopped(sweep_id):
        return {"error": "the sweep was stopped"}
    with tempfile.TemporaryDirectory(prefix="gs-sweep-plan-") as tmp:
        work = Path(tmp)
        out, log = work / "plan.json", work / "plan.log"
        argv = ["plan", str(mission.write(work)), *_set_args(sets), "--out", str(out), "--quiet"]
        rc, _, timed_out = _run_command(
            sweep_id, f"{sweep_id}/{work.name}", argv, log, timeout_s, isolation
        )
        if rc == 0 and out.is_file():
            return {"plan_json": out.read_text(), "log": log.read_text(errors="replace")}
        if timed_out:
            return {"error": f"timeout after {timeout_s:g} s wall"}
        return {"error": _reason_from_log(log, rc)}
