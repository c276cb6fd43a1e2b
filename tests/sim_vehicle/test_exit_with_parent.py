"""``--exit-with-parent --parent-pid PID``: a vehicle whose starter is gone, even before the
vehicle itself has started, exits once it is disarmed on the ground (real processes), whether
the starter ran ``python -m sim_vehicle`` or forked the vehicle program."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest
from flying import alive

STARTER = textwrap.dedent(
    """
    import os, subprocess, sys
    cmd = [sys.executable, "-m", "sim_vehicle", "--out", "127.0.0.1:9", "--clock", "lockstep",
           "--exit-with-parent", *sys.argv[1:]]
    cmd = [c.replace("{starter}", str(os.getpid())) for c in cmd]
    v = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    print(v.pid, flush=True)
    os._exit(0)  # at once: long before the vehicle has imported anything
    """
)


# the same starter forking the vehicle program (``fly --vehicle-start fork``, a sweep's flights)
FORKING_STARTER = textwrap.dedent(
    """
    import os, sys
    from groundstation.vehicle_child import VEHICLE_PROGRAM, ForkedVehicle
    cmd = [*VEHICLE_PROGRAM, "--out", "127.0.0.1:9", "--clock", "lockstep", "--exit-with-parent",
           *sys.argv[1:]]
    cmd = [c.replace("{starter}", str(os.getpid())) for c in cmd]
    with open(os.devnull, "w") as log:
        v = ForkedVehicle(cmd, log)
    print(v.pid, flush=True)
    os._exit(0)  # at once: before the vehicle has set itself up
    """
)


def _start_orphan(*flags: str, starter: str = STARTER) -> int:
    r = subprocess.run(
        [sys.executable, "-c", starter, *flags],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    return int(r.stdout)


def _wait_gone(pid: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not alive(pid)


@pytest.mark.parametrize("starter", [STARTER, FORKING_STARTER], ids=["popen", "forked"])
def test_a_vehicle_whose_starter_died_before_it_started_exits(starter):
    pid = _start_orphan("--parent-pid", "{starter}", starter=starter)
    try:
        # the vehicle's start-up (~0.2-0.5 s) plus its 0.05 s poll; it never got a SIM_STEP
        assert _wait_gone(pid, 15.0), "the orphaned vehicle is still running"
    finally:
        subprocess.run(["kill", "-9", str(pid)], capture_output=True)


def test_a_vehicle_whose_starter_lives_keeps_running():
    """The check's other side: the starter named and alive (this test process), so it runs."""
    import os

    cmd = [
        sys.executable,
        "-m",
        "sim_vehicle",
        "--out",
        "127.0.0.1:9",
        "--clock",
        "lockstep",
        "--exit-with-parent",
        "--parent-pid",
        str(os.getpid()),
    ]
    v = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "sim-vehicle: sysid" in v.stdout.readline()  # it has started
        time.sleep(1.0)
        assert v.poll() is None
    finally:
        v.terminate()
        v.wait(timeout=10)


@pytest.mark.parametrize("bad", ["0", "-3"])
def test_a_parent_pid_that_cannot_be_one_is_refused_in_one_line(bad):
    r = subprocess.run(
        [sys.executable, "-m", "sim_vehicle", "--exit-with-parent", f"--parent-pid={bad}"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert r.stderr.strip() == f"sim-vehicle: error: --parent-pid {bad}: expected a process id > 0"
