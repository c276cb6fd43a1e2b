"""One sweep run on a worker: ``groundstation fly MISSION --set ... --quiet`` in its run directory,
with a wall-time limit, a stop that lands the vehicle, and one result row.

Two ways to start the command (``isolation``): ``"fork"`` (default) asks this worker's warm
:mod:`~groundstation.sweep.flyserver` to fork a child that runs ``cli.main(argv)``; ``"subprocess"``
starts a new interpreter per run. Both run the same function (``groundstation.cli.main``) with
the same arguments in a process of its own (its own session: a terminal's Ctrl-C reaches only the
sweep, which stops the runs one by one).

The run directory ``OUT/runs/<run_id>/`` holds ``run.json`` (the run's identity: mission,
overrides, seed, plan), ``fly.log`` (the command's output), ``result.json`` (the row, written
last) and fly's own ``<mission>-<UTC stamp>/`` (summary.json, recording.rrd, vehicle.log).
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from .table import row_from_summary

STOP_GRACE_S = 30.0  # after SIGINT (fly lands in lockstep within about 1 s), then SIGKILL
NOT_FINAL = ("interrupted", "cancelled")

_lock = threading.Lock()
_running: dict[str, tuple[str, int]] = {}  # run key -> (sweep id, pid)
_stopped: set[str] = set()  # sweep ids asked to stop on this worker
_SERVER: _Server | None = None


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
class _Server:
    """This worker's warm flyserver (started on first use, restarted if it died)."""

    def __init__(self):
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "groundstation.sweep.flyserver"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            env=env,
            text=True,
            bufsize=1,
        )
        self._buf = ""
        ready = self.read(timeout_s=120.0)
        if ready is None or "ready" not in ready:
            self.close()
            raise RuntimeError("the sweep's flyserver did not start")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def read(self, timeout_s: float) -> dict | None:
        """One answer line, or None after timeout_s (or at EOF)."""
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while "\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            r, _, _ = select.select([fd], [], [], left)
            if not r:
                return None
            chunk = os.read(fd, 65536).decode()
            if not chunk:
                return None
            self._buf += chunk
        line, self._buf = self._buf.split("\n", 1)
        return json.loads(line)

    def start(self, argv: list[str], log: Path) -> int:
        self.proc.stdin.write(json.dumps({"argv": argv, "log": str(log)}) + "\n")
        self.proc.stdin.flush()
        ans = self.read(timeout_s=30.0)
        if ans is None or "pid" not in ans:
            raise RuntimeError("the sweep's flyserver did not start the run")
        return int(ans["pid"])

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.proc.stdin.close()
        with contextlib.suppress(Exception):
            self.proc.wait(timeout=5)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _server() -> _Server:
    global _SERVER
    if _SERVER is None or not _SERVER.alive():
        _SERVER = _Server()
    return _SERVER


def shutdown() -> None:
    """Stop this worker's flyserver and wait for it (the sweep's end: nothing left running)."""
    global _SERVER
    if _SERVER is not None:
        _SERVER.close()
        _SERVER = None


def warm() -> float:
    """Start this worker's flyserver now (the bench times warm workers); returns its start (s)."""
    t0 = time.monotonic()
    _server()
    return time.monotonic() - t0


class _Forked:
    def __init__(self, argv: list[str], log: Path):
        self.server = _server()
        self.pid = self.server.start(argv, log)
        self.rc: int | None = None

    def wait(self, timeout_s: float) -> int | None:
        if self.rc is None:
            ans = self.server.read(timeout_s)
            if ans is not None:
                self.rc = int(ans["rc"])
            elif not self.server.alive():
                self.rc = -9
        return self.rc


class _Subprocess:
    def __init__(self, argv: list[str], log: Path):
        with open(log, "w") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "groundstation.sweep.flyserver", "--once", *argv],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        self.pid = self.proc.pid

    def wait(self, timeout_s: float) -> int | None:
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None


STARTERS = {"fork": _Forked, "subprocess": _Subprocess}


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
    cmd = STARTERS[isolation](list(argv), log)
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
    log = rd / "fly.log"
    wall0 = time.time()
    rc, wall, timed_out = _run_command(sweep_id, f"{sweep_id}/{rd.name}", argv, log, timeout_s,
                                       isolation)  # fmt: skip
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
    rc, _, timed_out = _run_command(sweep_id, f"{sweep_id}/{out.name}",
                                    [*argv, "--out", str(out), "--quiet"], log, timeout_s,
                                    isolation)  # fmt: skip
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
