"""Robust files: corrupt and foreign files fail in one line; a SIGKILLed flight stays readable."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from groundstation.cli import main
from groundstation.telemetry import replay, rerun_sink

from .conftest import PAPER, ROOT, groundstation


@pytest.mark.parametrize("kind", ["random", "json", "empty", "foreign", "missing"])
def test_bad_files_give_one_clear_line_and_exit_2(tmp_path, kind, capsys):
    path = tmp_path / "x.rrd"
    if kind == "random":
        path.write_bytes(np.random.default_rng(0).bytes(4096))
    elif kind == "json":
        path.write_text(json.dumps({"tracking_rmse_m": 1.0}))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "foreign":
        import rerun as rr

        rec = rr.RecordingStream("someone_else", make_default=False)
        rec.save(str(path))
        rec.log("x", rr.Scalars(1.0))
        rec.flush()
        rec.disconnect()
    code = main(["replay", str(path)])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: recording"), err
    if kind == "foreign":
        assert "someone_else" in lines[0]


SPEEDUP = 5.0


def _has_wall(series) -> bool:
    return series.wall_s is not None and bool(np.isfinite(series.wall_s).any())


def _children(pid: int) -> list[int]:
    try:
        return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_sigkill_mid_mission_leaves_a_readable_recording(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "groundstation",
        "fly",
        str(PAPER),
        "--log-dir",
        str(tmp_path),
        "--clock",
        "speedup",
        "--speedup",
        str(SPEEDUP),
        "--set",
        "mission.altitude_m=20",
        "--quiet",
    ]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    vehicle: list[int] = []
    try:
        deadline = time.monotonic() + 60
        rrd = None
        while time.monotonic() < deadline and proc.poll() is None:
            vehicle = vehicle or _children(proc.pid)
            runs = [p for p in tmp_path.iterdir() if p.is_dir()]
            if runs and (runs[0] / "recording.rrd").exists():
                rrd = runs[0] / "recording.rrd"
                try:
                    if "tick/k" in replay.load(rrd).series:
                        break  # the mission is under way
                except replay.RecordingError:
                    pass
            time.sleep(0.5)
        assert rrd is not None and proc.poll() is None, "the flight did not reach its mission"
        time.sleep(2.0)
        t_kill = time.time()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        for pid in vehicle:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    rec = replay.load(rrd)
    ticks = rec["tick/k"]
    # What the kill lost, in the sink's own terms: the sink flushes every FLUSH_EVERY_WALL_S of
    # wall time (or FLUSH_EVERY_S of simulated time), so the rows not on disk are those of the
    # last flush interval plus the writer's latency. In wall time: the kill vs the wall stamp of
    # the last row written (any entity). Bound: the interval + 0.8 s of margin for the writer
    # thread and the scheduling of a loaded 2-core machine (measured, load average 8: 0.13 s).
    last_wall = max(float(np.nanmax(x.wall_s)) for x in rec.series.values() if _has_wall(x))
    lost_wall_s = t_kill - last_wall
    bound_wall_s = rerun_sink.FLUSH_EVERY_WALL_S + 0.8
    assert 0.0 <= lost_wall_s <= bound_wall_s, lost_wall_s
    # In simulated time, with the speed-up the vehicle actually ran at over the last ticks (not
    # the nominal one, which a loaded machine does not reach): the same bound times that rate,
    # and never more than the simulated-time period (at this speed-up the wall period binds).
    w, t = ticks.wall_s[-20:], ticks.t_s[-20:]
    rate = (t[-1] - t[0]) / (w[-1] - w[0])
    assert 0.0 < rate <= SPEEDUP * 1.2, rate
    lost_sim_s = lost_wall_s * rate
    assert lost_sim_s <= min(bound_wall_s * rate, rerun_sink.FLUSH_EVERY_S), (lost_wall_s, rate)
    print(
        f"lost {lost_wall_s:.3f} s of wall time, {lost_wall_s * rate:.2f} s simulated at {rate:.2f}x"
    )
    assert rec.last_sim_time_s() >= ticks.t_s[-1]
    figures = replay.flight_metrics(rec)  # still computes the figures of what was flown
    assert figures["status"] == "incomplete" and figures["recording_complete"] is False
    assert figures["setpoints_sent"] == len(ticks.t_s) > 10
    assert np.isfinite(figures["tracking_rmse_m"])
    r = groundstation("replay", str(rrd))
    assert r.returncode == 0, r.stderr
