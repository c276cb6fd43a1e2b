"""Failsafes, measured (issue 13 item 5), each over real processes and real UDP:

- a 10 s link blackout mid-mission, REAL TIME (a standalone sim-vehicle, `fly --connect`): the
  vehicle's GCS failsafe LANDs it FS_GCS_TIMEOUT (5 s, ArduCopter's default) after the last
  ground-station heartbeat; the ground station reports the vehicle lost and, when the link comes
  back, what its failsafe did;
- a 2 s blackout (below both the ground station's 3 s heartbeat timeout and FS_GCS_TIMEOUT),
  lockstep: the ground station holds, resumes and completes;
- a 10 s GPS outage, lockstep: hold, then LAND after estimation.degraded_hold_s (5 s), or, with
  degraded_hold_s = 15 s, hold and resume;
- the ground station killed: the vehicle lands by itself (tests/test_fly_failures.py,
  test_ground_station_killed_the_vehicle_fails_safe_lands_and_exits).
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from flying import ROOT, fly, fly_command, only_run, summary

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sim_vehicle"))
from sim_vehicle_harness import free_udp_port  # noqa: E402

STAMP = re.compile(r"^\[\s*([0-9.]+) s\] (.*)$")


def _log_lines(text: str) -> list[tuple[float, str]]:
    return [(float(m[1]), m[2]) for m in map(STAMP.match, text.splitlines()) if m]


def test_blackout_of_10_s_in_real_time_the_vehicle_lands_by_its_gcs_failsafe(tmp_path):
    out_t, out_s = 30.0, 10.0
    port = free_udp_port()
    log_path = tmp_path / "vehicle.log"
    with open(log_path, "w") as log:
        vehicle = subprocess.Popen(
            [
                sys.executable,
                "-u",
                "-m",
                "sim_vehicle",
                "--out",
                f"127.0.0.1:{port}",
                "--clock",
                "realtime",
                "--param",
                f"SIM_LINK_OUT_T={out_t:g}",
                "--param",
                f"SIM_LINK_OUT_S={out_s:g}",
                "--param",
                "LAND_SPEED=200",
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=ROOT,
        )
    try:
        gs_dir = tmp_path / "gs"
        gs = subprocess.run(
            fly_command(
                gs_dir, "--connect", f"udpin:127.0.0.1:{port}", "--set", "mission.altitude_m=15"
            ),
            capture_output=True,
            text=True,
            timeout=180,
            cwd=ROOT,
        )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "disarm" not in log_path.read_text().lower():
            time.sleep(0.5)
    finally:
        vehicle.send_signal(signal.SIGINT)
        vehicle.wait(10)
    lines = _log_lines(log_path.read_text())
    s = summary(only_run(gs_dir, gs.stdout + gs.stderr))
    # the ground station: lost the vehicle mid-mission, and says what its failsafe did
    assert gs.returncode == 1, gs.stdout + gs.stderr
    assert s["status"] == "vehicle_lost", s
    assert s["mission_start_sim_s"] is not None and s["mission_start_sim_s"] < out_t, s
    assert "no heartbeat (nor any message) from the vehicle" in s["reason"], s["reason"]
    assert "the link came back" in s["reason"] and "LAND" in s["reason"], s["reason"]
    assert "failsafe" in s["reason"], s["reason"]
    # the vehicle: GCS failsafe LAND FS_GCS_TIMEOUT (5 s) after the last heartbeat that got
    # through, which came 0-1 s before the blackout (1 Hz; later on a loaded machine): 4-5 s
    # into it (measured 4.22 and 4.92 s); the bounds allow 0.5 s of heartbeat lateness
    fs = [t for t, text in lines if text == "GCS Failsafe: LAND"]
    assert len(fs) == 1, lines
    assert out_t + 3.5 <= fs[0] <= out_t + 5.2, fs
    disarm = [t for t, text in lines if "disarm" in text.lower() and t > fs[0]]
    assert disarm, lines
    impaired = [text for _, text in lines if "link impairment" in text][-1]
    assert "blackout 0," not in impaired, impaired  # datagrams were blacked out (both ways)


def test_short_blackout_the_ground_station_holds_resumes_and_completes(tmp_path):
    """Lockstep (a real-time run of the same is in docs/links.md): 2 s of no link at all mid-
    mission. The loop holds without fixes and resumes; the vehicle never failsafes."""
    r, run_dir, s = fly(
        tmp_path, "--set", "link.outage_start_s=45", "--set", "link.outage_s=2", timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    assert s["mission_start_sim_s"] < 45 < s["mission_start_sim_s"] + 60
    vlog = (run_dir / "vehicle.log").read_text()
    assert "GCS Failsafe" not in vlog
    impaired = [ln for ln in vlog.splitlines() if "link impairment" in ln][-1]
    sent = re.search(r"sent offered \d+, delivered \d+, lost \d+, blackout (\d+)", impaired)
    # 2 s of what the lockstep child sends (only the requested streams: about 20 messages/s;
    # measured 40 blacked out); a floor of three quarters of that
    assert sent is not None and int(sent.group(1)) >= 30, impaired
    assert any("holding" in e for e in s["events"]), s["events"]  # it held meanwhile
    # measured: flown 2.7575 bps/Hz, clean 2.7574; RMSE 0.86 m: within 2 %
    assert s["avg_secrecy_flown_bps_hz"] >= 0.98 * 2.7574, s


def test_gps_outage_of_10_s_holds_then_lands_after_degraded_hold_s(tmp_path):
    r, _, s = fly(
        tmp_path, "--set", "sensors.gps_outage_start_s=45", "--set", "sensors.gps_outage_s=10"
    )
    assert r.returncode == 1, r.stdout + r.stderr
    assert s["status"] == "estimator_degraded", s
    assert s["landed"] and s["disarmed"], s  # the ground station landed it
    assert any("holding" in e for e in s["events"]), s["events"]
    # degraded 1 s after the last fix (45 s), then held degraded_hold_s = 5 s: abort near 51 s
    assert 50.5 <= s["mission_start_sim_s"] + s["mission_ticks"] * 0.1 <= 52.0, s


def test_gps_outage_of_10_s_with_a_longer_hold_resumes_and_completes(tmp_path):
    r, _, s = fly(
        tmp_path,
        "--set",
        "sensors.gps_outage_start_s=45",
        "--set",
        "sensors.gps_outage_s=10",
        "--set",
        "estimation.degraded_hold_s=15",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s
    assert any("holding" in e for e in s["events"]), s["events"]
