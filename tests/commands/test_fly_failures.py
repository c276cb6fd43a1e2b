"""Spine robustness over real processes: Ctrl-C lands the vehicle first; a vehicle that dies is noticed.

Each test starts `groundstation fly` (lockstep, with its sim-vehicle child), waits until the mission
is being flown, then interrupts one side, and checks what users rely on: the exit code, the status
in summary.json, the vehicle's state, the child reaped and the recording readable.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from flying import ROOT, alive, fly_command, only_run, summary

from groundstation.telemetry.replay import load


def start_flight(tmp_path: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        fly_command(tmp_path, *extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=ROOT,
    )


def wait_for_line(proc: subprocess.Popen, fragment: str, timeout_s: float = 120) -> list[str]:
    seen, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if fragment in line:
            return seen
    raise AssertionError(f"never saw {fragment!r}: {''.join(seen)}")


def children_of(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def test_ctrl_c_mid_mission_lands_disarms_and_closes_the_recording(tmp_path):
    proc = start_flight(tmp_path)
    wait_for_line(proc, "flying the mission")
    proc.send_signal(signal.SIGINT)  # at once: however fast or loaded the machine, mid-mission
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out
    run_dir = only_run(tmp_path)
    s = summary(run_dir)
    assert s["status"] == "interrupted"
    assert s["landed"] and s["disarmed"], s
    assert s["vehicle_exit_code"] == 0  # the child was reaped
    assert s["setpoints_sent"] < 600  # it really was mid-mission
    rec = load(run_dir / "recording.rrd")
    assert len(rec["world/truth/position"].t_s) > 100


def test_vehicle_killed_mid_mission_is_noticed(tmp_path):
    proc = start_flight(tmp_path)
    wait_for_line(proc, "flying the mission")
    children = children_of(proc.pid)
    assert children, "no sim-vehicle child found"
    for pid in children:
        os.kill(pid, signal.SIGKILL)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 1, out
    s = summary(only_run(tmp_path))
    assert s["status"] == "vehicle_lost", s
    assert "SIM_STEP" in s["reason"] or "heartbeat" in s["reason"]
    assert s["vehicle_exit_code"] == -signal.SIGKILL
    load(only_run(tmp_path) / "recording.rrd")  # still readable


def test_ground_station_killed_the_vehicle_fails_safe_lands_and_exits(tmp_path):
    """SIGKILL the ground station mid-mission: the lockstep vehicle falls back to real time, its
    GCS failsafe lands it, it auto-disarms, and it exits instead of lingering as an orphan."""
    proc = start_flight(tmp_path, "--set", "mission.altitude_m=15")
    wait_for_line(proc, "flying the mission")
    children = children_of(proc.pid)
    assert len(children) == 1
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 90
    while alive(children[0]) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not alive(children[0]), "the orphaned vehicle is still running"
    log = (only_run(tmp_path) / "vehicle.log").read_text()
    assert "realtime" in log.lower(), log  # the lockstep fallback was announced
    assert "land" in log.lower() and "disarm" in log.lower(), log


def processes_tagged(tag: str) -> list[int]:
    """Live processes whose environment holds ``FLY_TEST_TAG=tag``: a fly started with it and
    the vehicle it started (which inherits its environment and runs in a session of its own, so
    this finds it after fly is gone)."""
    marker = f"FLY_TEST_TAG={tag}\0".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:
            continue
        if marker in environ and alive(int(entry.name)):
            found.append(int(entry.name))
    return found


@pytest.mark.parametrize("delay_s", [0.0, 0.1, 0.2, 0.35, 0.5, 0.8, "take-off"])
def test_ctrl_c_at_any_moment_of_start_up_leaves_no_vehicle_behind(tmp_path, delay_s):
    """fly starts its child vehicle before it plans: a Ctrl-C during the start, the planning or
    the pre-flight ends fly with the child reaped (a sweep's stop sent one that CI caught left
    running, waiting for its first SIM_STEP). The delays span the interpreter's start, the
    child's Popen and the planning on this machine (`fly` starts planning 0.13-0.32 s in); the
    last case waits for the take-off line (a fixed 1.5 s used to land there, but the whole flight
    now takes ~1 s after a ~1 s plan, so it could fall after the flight)."""
    tag = f"{os.getpid()}-{delay_s}"
    proc = subprocess.Popen(
        fly_command(tmp_path, "--no-plan-cache"),  # the delays fall in a planning
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=ROOT,
        env={**os.environ, "FLY_TEST_TAG": tag},
    )
    if delay_s == "take-off":
        wait_for_line(proc, "taking off")
    else:
        time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    # 130, or killed by SIGINT before Python's handler is in place; or, on a loaded machine, cut
    # short while Python itself starts (a fatal error of the interpreter's start: no code of ours
    # has run yet, so there is no vehicle)
    in_interpreter_start = proc.returncode == 1 and "Fatal Python error: init_" in out
    assert proc.returncode in (130, -signal.SIGINT) or in_interpreter_start, out
    assert processes_tagged(tag) == [], f"a vehicle outlived fly: {out}"
    for run_dir in tmp_path.iterdir():  # none, or a flight that started: interrupted, landed
        s = summary(run_dir)
        assert s["status"] == "interrupted" and s["vehicle_exit_code"] == 0, s
