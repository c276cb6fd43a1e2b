"""One sweep run on a worker: ``groundstation fly MISSION --set ... --quiet`` in its run directory,
with a wall-time limit, a stop that lands the vehicle, and one result row.

Two ways to start the command (``isolation``), both ``multiprocessing`` contexts running the
same function (:func:`run_command`: ``groundstation.cli.main(argv)``) in a process of its own (its
own session: a terminal's Ctrl-C reaches only the sweep, which stops the runs one by one):
``"fork"`` (default) forks it from this worker's forkserver, which has imported what a flight
uses (``PRELOAD``, ground station and vehicle program) once, and the flight forks its vehicle in
turn (``fly --vehicle-start fork``): about 1.5-2 s of CPU less per flight than new interpreters;
``"subprocess"`` spawns a new interpreter per run, whose vehicle is ``python -m sim_vehicle``.

The run directory ``OUT/runs/<run_id>/`` holds ``run.json`` (the run's identity: mission,
overrides, seed, plan), ``fly.log`` (the command's output), ``result.json`` (the row, written
last) and fly's own ``<mission>-<UTC stamp>/`` (summary.json, recording.rrd, vehicle.log).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from pathlib import Path

from ..vehicle_child import VEHICLE_MODULES, as_new_process
from .table import row_from_summary

STOP_GRACE_S = 30.0  # after SIGINT (fly lands in lockstep within about 1 s), then SIGKILL
NOT_FINAL = ("interrupted", "cancelled")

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


def execute(
    sweep_id: str,
    run_dir: str,
    argv: list[str],
    *,
    identity: dict,
    columns: dict,
    timeout_s: float,
    isolation: str = "fork",
    plan: dict | None = None,
) -> dict:
    """Fly ``groundstation <argv>`` (``fly MISSION --set ... --log-dir run_dir --quiet``; with
    ``plan`` = a :func:`make_plan` answer also ``--plan``) and return its row, also written to
    ``run_dir/result.json`` unless the run was stopped before it finished."""
    rd = Path(run_dir)
    base = {"run_id": rd.name, **columns, "run_dir": str(rd)}
    if stopped(sweep_id):
        return {**base, "status": "cancelled", "reason": "the sweep was stopped"}
    rd.mkdir(parents=True, exist_ok=True)
    (rd / "run.json").write_text(json.dumps(identity, indent=2) + "\n")
    with contextlib.suppress(FileNotFoundError):
        (rd / "result.json").unlink()
    if plan is not None and "error" in plan:
        row = {**base, "status": "error", "reason": f"plan: {plan['error']}"}
        _write_result(rd, row)
        return row
    if plan is not None:
        argv = [*argv, "--plan", plan["plan"]]
    if isolation == "fork":  # the flight has the vehicle program imported: it forks its vehicle
        argv = [*argv, "--vehicle-start", "fork"]
    log = rd / "fly.log"
    wall0 = time.time()
    rc, wall, timed_out = _run_command(
        sweep_id, f"{sweep_id}/{rd.name}", argv, log, timeout_s, isolation
    )
    summary = _summary_path(log, rd, wall0)
    row = {**base, "exit_code": rc, "run_wall_s": round(wall, 3), "worker_pid": os.getpid()}
    if summary is not None:
        row.update(row_from_summary(json.loads(summary.read_text())))
        row["summary"] = str(summary)
        if timed_out:
            row["reason"] = (
                f"timeout after {timeout_s:g} s wall ({row.get('reason') or row['status']})"
            )
            row["status"] = "timeout"
    elif timed_out:
        row.update(status="timeout", reason=f"timeout after {timeout_s:g} s wall, no summary")
    elif rc == 130 or stopped(sweep_id):
        row.update(status="interrupted", reason="the sweep was stopped")
    else:
        row.update(status="error", reason=_reason_from_log(log, rc))
    if row["status"] not in NOT_FINAL:
        _write_result(rd, row)
    return row


def _write_result(rd: Path, row: dict) -> None:
    tmp = rd / "result.json.tmp"
    tmp.write_text(json.dumps(row, indent=2, default=str, allow_nan=True) + "\n")
    os.replace(tmp, rd / "result.json")


def make_plan(
    sweep_id: str,
    plan_path: str,
    argv: list[str],
    *,
    identity: dict,
    timeout_s: float,
    isolation: str = "fork",
) -> dict:
    """``groundstation plan MISSION --set ... --out plan_path --quiet``, once: a plan whose
    ``.id.json`` matches is reused. {"plan": path} or {"error": reason}."""
    out = Path(plan_path)
    ident = out.with_suffix(".id.json")
    with contextlib.suppress(OSError, ValueError):
        if out.is_file() and json.loads(ident.read_text()) == identity:
            return {"plan": str(out)}
    if stopped(sweep_id):
        return {"error": "the sweep was stopped"}
    out.parent.mkdir(parents=True, exist_ok=True)
    log = out.with_suffix(".log")
    rc, _, timed_out = _run_command(
        sweep_id,
        f"{sweep_id}/{out.name}",
        [*argv, "--out", str(out), "--quiet"],
        log,
        timeout_s,
        isolation,
    )
    if rc == 0 and out.is_file():
        ident.write_text(json.dumps(identity, indent=2) + "\n")
        return {"plan": str(out)}
    if timed_out:
        return {"error": f"timeout after {timeout_s:g} s wall"}
    return {"error": _reason_from_log(log, rc)}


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
