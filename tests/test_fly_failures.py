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

from flying import ROOT, fly_command, only_run, summary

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


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in state  # an orphan's zombie waits for init to reap it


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
    while _alive(children[0]) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not _alive(children[0]), "the orphaned vehicle is still running"
    log = (only_run(tmp_path) / "vehicle.log").read_text()
    assert "realtime" in log.lower(), log  # the lockstep fallback was announced
    assert "land" in log.lower() and "disarm" in log.lower(), log
