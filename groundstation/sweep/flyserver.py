"""A warm ``groundstation`` command runner: ``python -m groundstation.sweep.flyserver``.

Each sweep worker starts one (a plain child process, single-threaded), which imports what
``groundstation fly`` and ``plan`` use once, then reads one JSON request per line on stdin,
``{"argv": [...], "log": PATH}``, and runs each as ``groundstation <argv>`` (``cli.main``) in a
FORKED child: a fresh process per flight (its own session, SIGINT handled as on a terminal, the
command's own signal handlers in its main thread, stdout and stderr to ``log``) without paying the
interpreter's start and the imports again (about 1.5-2 s of CPU per flight on this machine).
The flight forks its child sim-vehicle the same way (:mod:`.vehiclefork`: about 0.25 s of CPU
less per flight than a new interpreter for it).
Answers, one JSON line each on stdout: ``{"pid": N}`` when the child starts, ``{"rc": N}`` when
it has exited. EOF on stdin (the worker is gone) ends the server.

``python -m groundstation.sweep.flyserver --once ARGV...`` runs one command the same way in this
process (the sweep's ``isolation = "subprocess"`` mode: a new interpreter per flight).
"""

from __future__ import annotations

import atexit
import json
import os
import signal
import sys
import traceback


def _child_signals() -> None:
    """What a terminal gives a command: SIGINT raises KeyboardInterrupt (the flight installs its
    own handler, lands and exits 130), SIGTERM the default. The sweep's local workers ignore
    SIGINT (a terminal's Ctrl-C is the sweep's to handle), and an ignored signal is inherited."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def run_command(argv: list[str]) -> int:
    from groundstation import cli

    _child_signals()
    try:
        return int(cli.main(argv) or 0)
    except SystemExit as e:  # argparse
        return e.code if isinstance(e.code, int) else 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr, flush=True)
        return 130
    except BaseException:  # noqa: BLE001 - reported in the run's log, the sweep records it
        traceback.print_exc()
        return 1


def _warm() -> None:
    """Import what a flight and a plan use, before any fork: every module a flight imports
    while it runs is imported once here instead of once per flight (tests/sweep/
    test_sweep_imports.py flies one from a warm server and checks it imports nothing more).

    pandas: pyarrow imports it the first time it converts a Python list (rerun's
    ViewCoordinates, when the recording opens): 0.26 s of CPU in every flight otherwise. The
    controller (OSQP) and the wiring: 0.05 s more."""
    import osqp  # noqa: F401
    import pandas  # noqa: F401
    import pyarrow.pandas_compat  # noqa: F401
    import pyarrow.vendored.version  # noqa: F401

    import groundstation.adapters  # noqa: F401
    import groundstation.cli  # noqa: F401
    import groundstation.commands.fly  # noqa: F401
    import groundstation.commands.plan  # noqa: F401
    import groundstation.control.arducopter  # noqa: F401
    import groundstation.control.mpc  # noqa: F401
    import groundstation.control.reference  # noqa: F401
    import groundstation.link.mavlink_link  # noqa: F401
    import groundstation.planning  # noqa: F401
    import groundstation.telemetry.replay  # noqa: F401
    import groundstation.telemetry.rerun_sink  # noqa: F401
    import groundstation.vehicle_child  # noqa: F401
    import groundstation.wiring  # noqa: F401

    from . import vehiclefork

    vehiclefork.warm()  # the vehicle program too, for the flights' forked vehicles


def serve() -> int:
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # anything an import prints goes to stderr, never into the answers
    _warm()
    answers.write(json.dumps({"ready": os.getpid()}) + "\n")
    for line in sys.stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the flight: a process of its own
            rc = 1
            try:
                answers.close()  # the worker sees EOF when the server goes, not when this does
                os.setsid()
                fd = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                os.close(fd)
                devnull = os.open(os.devnull, os.O_RDONLY)
                os.dup2(devnull, 0)
                os.close(devnull)
                from . import vehiclefork

                vehiclefork.install()  # the flight forks its vehicle too (vehiclefork.py)
                rc = run_command(req["argv"])
            finally:
                try:  # what an interpreter's exit runs (the command's atexit clean-ups)
                    atexit._run_exitfuncs()
                    sys.stdout.flush()
                    sys.stderr.flush()
                finally:
                    os._exit(rc)
        answers.write(json.dumps({"pid": pid}) + "\n")
        _, status = os.waitpid(pid, 0)
        answers.write(json.dumps({"rc": os.waitstatus_to_exitcode(status)}) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--once"]:
        return run_command(argv[1:])
    return serve()


if __name__ == "__main__":
    sys.exit(main())
