"""A sweep flight's sim-vehicle, forked from the flight itself instead of a new interpreter.

``fly`` starts its child vehicle as ``python -m sim_vehicle ARGS`` (``vehicle_child``): a new
interpreter that imports numpy, pymavlink and the simulator, about 0.25 s of CPU per flight
here, while the ground station sets itself up beside it, i.e. on a second core. A sweep's flight
is itself a fork of its worker's warm flyserver, which has imported the simulator too
(``flyserver._warm``), so the flight can fork its vehicle instead: ``ForkedVehicle`` runs
``sim_vehicle.cli.main(ARGS)`` in a forked child with what ``subprocess.Popen`` would have given
it (its own session, stdin from /dev/null, stdout and stderr to the vehicle log, SIGINT and
SIGTERM as a fresh interpreter has them) and the part of ``Popen``'s object ``VehicleProcess``
uses. The same function with the same arguments: the flight is the same
(tests/sweep/test_vehiclefork.py compares a sweep flight's summary with ``groundstation fly``'s).

``install()`` (in each flight the flyserver forks) makes ``vehicle_child.SPAWN`` this class; a
command that is not ``sys.executable -m sim_vehicle`` goes to ``subprocess.Popen`` unchanged.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

NAME = "sim-vehicle"  # the forked vehicle's process name (its command line is its parent's)


class ForkedVehicle:
    """``subprocess.Popen(cmd, stdin=DEVNULL, stdout=FILE, stderr=STDOUT,
    start_new_session=True, env=...)`` for ``cmd = [sys.executable, "-m", "sim_vehicle", *ARGS]``,
    by ``os.fork``: pid, returncode, poll, wait, send_signal, terminate, kill."""

    def __init__(self, cmd, *, stdin=None, stdout=None, stderr=None, start_new_session=False,
                 env=None):  # fmt: skip
        self.args = list(cmd)
        self.returncode: int | None = None
        out_fd = stdout.fileno() if hasattr(stdout, "fileno") else None
        argv = self.args[3:]
        for stream in (sys.stdout, sys.stderr):  # nothing of ours is written twice
            with contextlib.suppress(Exception):
                stream.flush()
        ready_r, ready_w = os.pipe()  # as Popen: back once the child has its session and files
        pid = os.fork()
        if pid == 0:  # the vehicle; it never returns from here
            os.close(ready_r)
            _vehicle(argv, out_fd, start_new_session, env, ready_w)
        os.close(ready_w)
        try:
            while os.read(ready_r, 1):
                pass
        finally:
            os.close(ready_r)
        self.pid = pid

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:
                return self.returncode
            if pid == self.pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if timeout is None:
            while self.returncode is None:
                _, status = os.waitpid(self.pid, 0)
                self.returncode = os.waitstatus_to_exitcode(status)
            return self.returncode
        end = time.monotonic() + timeout
        delay = 0.0005  # as subprocess.Popen.wait polls with a timeout
        while self.poll() is None:
            left = end - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(min(delay, left))
            delay = min(delay * 2, 0.05)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def _vehicle(argv: list[str], out_fd: int | None, new_session: bool, env, ready_w: int) -> None:
    """The forked child: ``sim_vehicle.cli.main(argv)``, then exit without running the ground
    station's exit handlers (its recording is the ground station's to close)."""
    rc = 1
    try:
        # a fresh interpreter's SIGINT (the parent may hold it deferred, or have its own)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if new_session:
            os.setsid()
        with contextlib.suppress(OSError):  # ps and top show it as the vehicle (Linux)
            Path("/proc/self/comm").write_text(NAME)
        if out_fd is not None:
            os.dup2(out_fd, 1)
            os.dup2(out_fd, 2)
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.close(devnull)
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        # print() and argparse write to fds 1 and 2, as in a new interpreter
        unbuffered = bool(os.environ.get("PYTHONUNBUFFERED"))
        sys.stdout = sys.__stdout__ = _text(1, unbuffered)
        sys.stderr = sys.__stderr__ = _text(2, True)
        os.close(ready_w)
        from sim_vehicle.cli import main

        rc = int(main(argv) or 0)
    except SystemExit as e:  # argparse
        rc = e.code if isinstance(e.code, int) else 1
    except KeyboardInterrupt:  # before the vehicle's own handler: as an interpreter dies of it
        _flush()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    except BaseException:  # noqa: BLE001 - into the vehicle log, as an interpreter prints it
        traceback.print_exc()
    finally:
        _flush()
        os._exit(rc)


def _text(fd: int, write_through: bool):
    return io.TextIOWrapper(io.FileIO(fd, "w", closefd=False), line_buffering=True,
                            write_through=write_through, errors="backslashreplace")  # fmt: skip


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()


def spawn(cmd, **kwargs):
    """``vehicle_child.SPAWN`` in a sweep's flight: a forked vehicle for ``python -m
    sim_vehicle``, ``subprocess.Popen`` for anything else."""
    if (
        list(cmd[:3]) == [sys.executable, "-m", "sim_vehicle"]
        and set(kwargs) <= {"stdin", "stdout", "stderr", "start_new_session", "env"}
        and kwargs.get("stdin") == subprocess.DEVNULL
        and hasattr(kwargs.get("stdout"), "fileno")
        and kwargs.get("stderr") == subprocess.STDOUT
    ):
        return ForkedVehicle(cmd, **kwargs)
    return subprocess.Popen(cmd, **kwargs)


def warm() -> None:
    """Import the vehicle program (what ``python -m sim_vehicle`` imports once its flags are
    parsed) into the warm flyserver, before it forks. This module is the one place in
    ``groundstation`` that imports ``sim_vehicle`` (tests/test_imports.py): it runs the vehicle
    program in a process of its own, as a new interpreter would; the two still share nothing
    but the MAVLink wire."""
    import sim_vehicle.cli  # noqa: F401
    import sim_vehicle.config  # noqa: F401
    import sim_vehicle.mavlink_server  # noqa: F401
    import sim_vehicle.simulation  # noqa: F401


def install() -> None:
    from groundstation import vehicle_child

    vehicle_child.SPAWN = spawn
