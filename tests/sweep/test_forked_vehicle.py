"""A sweep flight's sim-vehicle is forked from the flight (``fly --vehicle-start fork``:
``vehicle_child.ForkedVehicle``): a real vehicle process that behaves as the one
``subprocess.Popen`` starts, and a flight that is the same as ``groundstation fly``'s."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation.sweep import runner
from groundstation.vehicle_child import VEHICLE_PROGRAM, ForkedVehicle

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "paper.toml"
SETS = [
    "mission.duration_s=10",
    "scene.end_m=[400.0, 100.0]",
    "mission.altitude_m=20",
    "wind.seed=1",
]
# what depends on the wall clock: the loop's timing, TIMESYNC (sent in wall time), the
# HEARTBEATs the vehicle adds once per wall second while no SIM_STEP comes (sim_vehicle/clock.py
# idle: during its boot, before the ground station's first step, on a loaded machine also later),
# and the SIM_STEPs resent when an answer takes longer than the resend wait in wall time (a loaded
# machine): each adds a frame sent and a COMMAND_ACK, never a step of the simulation
WALL_KEYS = (
    "wall_s",
    "speedup",
    "telemetry_received",
    "loop_",
    "recording_",
    "TIMESYNC",
    "HEARTBEAT",
    "step_retries",
    "link.down.received",  # the wall-clock heartbeats among them
    "link.up.sent",
    "link_sent",
    "COMMAND_ACK",
)


def _plan(tmp_path: Path, args: list[str]) -> Path:
    """``groundstation plan`` of the short mission with ``args``; the plan file."""
    plan = tmp_path / "plan.json"
    cmd = [sys.executable, "-m", "groundstation", "plan", str(MISSION), *args, "--out", str(plan)]
    r = subprocess.run([*cmd, "--quiet"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return plan


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _children_cmdlines(pid: int) -> list[bytes]:
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        return [Path(f"/proc/{k}/cmdline").read_bytes() for k in kids]
    except OSError:
        return []


def _parent_of(pid: int) -> int:
    stat = Path(f"/proc/{pid}/stat").read_text()
    return int(stat.rpartition(")")[2].split()[1])


def _vehicle_cmd(port: int, *extra: str) -> list[str]:
    return [*VEHICLE_PROGRAM, "--out", f"127.0.0.1:{port}", "--clock", "realtime", *extra]


def test_a_forked_vehicle_is_a_real_vehicle_in_its_own_session(tmp_path):
    gs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gs.bind(("127.0.0.1", 0))
    gs.settimeout(10)
    log = tmp_path / "vehicle.log"
    with open(log, "w") as out:
        proc = ForkedVehicle(_vehicle_cmd(gs.getsockname()[1]), out)
    try:
        # forked, not a new interpreter: its command line is this process's; it is our child
        assert (
            Path(f"/proc/{proc.pid}/cmdline").read_bytes()
            == Path("/proc/self/cmdline").read_bytes()
        )
        assert _parent_of(proc.pid) == os.getpid()
        assert os.getsid(proc.pid) == proc.pid != os.getsid(0)
        data, _ = gs.recvfrom(4096)  # its heartbeat over real UDP (MAVLink 2 magic 0xFD)
        assert data[0] == 0xFD
        assert Path(f"/proc/{proc.pid}/comm").read_text().strip() == "sim-vehicle"  # for ps
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=0.2)
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)  # what VehicleProcess.reap sends: it stops cleanly
        assert proc.wait(timeout=10) == 0 == proc.returncode
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        gs.close()
    assert "sim-vehicle: sysid 1 on udp" in log.read_text()


def test_a_forked_vehicle_with_a_bad_argument_exits_2_with_one_line(tmp_path):
    log = tmp_path / "vehicle.log"
    with open(log, "w") as out:
        proc = ForkedVehicle(_vehicle_cmd(9, "--clock", "sideways"), out)
    assert proc.wait(timeout=30) == 2
    text = log.read_text()
    assert "--clock" in text and "Traceback" not in text


def test_only_the_vehicle_program_is_forked(tmp_path):
    with open(tmp_path / "log", "w") as out, pytest.raises(ValueError, match="vehicle program"):
        ForkedVehicle([sys.executable, "-c", "pass"], out)


def test_a_sweep_flight_with_its_forked_vehicle_is_the_same_as_fly(tmp_path):
    """The same flight as a sweep flies it (the flight forked from the worker's preloaded
    forkserver, its vehicle forked from the flight) and through ``groundstation fly`` (new
    interpreters for both): every figure of summary.json is equal but what depends on the wall
    clock."""
    args = [a for s in SETS for a in ("--set", s)]
    plan = _plan(tmp_path, args)
    fly = ["fly", str(MISSION), *args, "--quiet", "--plan", str(plan)]
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", *fly, "--log-dir", str(tmp_path / "fly")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    log = tmp_path / "sweep.log"
    flight = runner._Command(
        "fork", [*fly, "--log-dir", str(tmp_path / "sweep"), "--vehicle-start", "fork"], log
    )
    deadline = time.monotonic() + 300
    rc, vehicle_cmdlines = None, []
    while rc is None and time.monotonic() < deadline:
        vehicle_cmdlines += _children_cmdlines(flight.pid)
        rc = flight.wait(0.01)
    assert rc == 0, log.read_text()
    (a,) = (tmp_path / "fly").glob("*/summary.json")
    (b,) = (tmp_path / "sweep").glob("*/summary.json")
    fa, fb = _flat(json.loads(a.read_text())), _flat(json.loads(b.read_text()))
    assert fa["status"] == "completed" and fa["vehicle_exit_code"] == 0
    same = [k for k in fa if not any(w in k for w in WALL_KEYS)]
    assert len(same) > 100 and set(fa) == set(fb)
    assert {k: fb[k] for k in same} == {k: fa[k] for k in same}
    # the sweep's vehicle was forked: never a `python -m sim_vehicle` command line
    assert vehicle_cmdlines and not any(b"-m\x00sim_vehicle" in c for c in vehicle_cmdlines)


def _modules_a_command_imports(argv: list[str], log: str, out: str) -> None:
    """In a process of the sweep's forkserver: run the command as a sweep does, then write its
    exit code and the modules it imported beyond what the forkserver had preloaded."""
    before = set(sys.modules)
    try:
        runner.run_command(argv, log)
    except SystemExit as e:
        rc = e.code
    Path(out).write_text(json.dumps({"rc": rc, "new": sorted(set(sys.modules) - before)}))


def test_a_flight_from_the_warm_forkserver_imports_nothing_more(tmp_path):
    """Every module a sweep's flight imports is preloaded by the worker's forkserver before it
    forks (each import left to the flight is paid again by every flight: pandas alone was 0.26 s
    of CPU)."""
    sets = ["mission.duration_s=10", "scene.end_m=[400.0, 100.0]", "mission.altitude_m=20"]
    args = [a for s in sets for a in ("--set", s)]
    mission = str(ROOT / "missions" / "paper.toml")
    plan = _plan(tmp_path, args)
    argv = [
        "fly",
        mission,
        *args,
        "--log-dir",
        str(tmp_path / "logs"),
        "--quiet",
        "--plan",
        str(plan),
        "--vehicle-start",
        "fork",
    ]
    out, log = tmp_path / "imports.json", tmp_path / "fly.log"
    probe = runner._context("fork").Process(
        target=_modules_a_command_imports, args=(argv, str(log), str(out))
    )
    probe.start()
    probe.join(300)
    assert probe.exitcode == 0, log.read_text()
    assert json.loads(out.read_text()) == {"rc": 0, "new": []}, log.read_text()[-2000:]
