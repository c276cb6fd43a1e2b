"""Fly missions/arducopter.toml against the real ArduCopter SITL, on a direct TCP link and through
MAVProxy, at SITL speed-up 10 (the vehicle's clock; the ground station paces itself on it).

The SITL binary comes from the environment variable ARDUPILOT_SITL, else
../shared/ardupilot-sitl/arducopter relative to the repository root; without it the tests skip
and say why. ArduPilot's SITL build: README "Flying ArduPilot SITL". Ports: instance
ARDUPILOT_SITL_INSTANCE (default 4: TCP 5800) and the next one for the MAVProxy tests (one after
the other).
"""

from __future__ import annotations

import os
import socket
import subprocess
from pathlib import Path

import pytest
from flying import MAVPROXY, ROOT, fly, mavproxy, stop

SITL = Path(
    os.environ.get("ARDUPILOT_SITL", ROOT.parent / "shared" / "ardupilot-sitl" / "arducopter")
)
INSTANCE = int(os.environ.get("ARDUPILOT_SITL_INSTANCE", "4"))
MISSION = ROOT / "missions" / "arducopter.toml"
CMAC = "-35.363261,149.165230,584,353"  # SITL's default home = the mission's scene.start_m

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not (SITL.is_file() and os.access(SITL, os.X_OK)),
        reason=f"no ArduCopter SITL at {SITL} (set ARDUPILOT_SITL; README: Flying ArduPilot SITL)",
    ),
]


def _defaults() -> list[str]:
    parm = SITL.parent / "copter.parm"  # ArduPilot's Tools/autotest/default_params/copter.parm
    return ["--defaults", str(parm)] if parm.is_file() else []


@pytest.fixture
def sitl(tmp_path):
    """A fresh ArduCopter SITL (wiped parameters) at 10x; yields its SERIAL0 TCP port."""

    def start(instance: int) -> int:
        port = 5760 + 10 * instance
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                pytest.skip(f"tcp:127.0.0.1:{port} is in use (another SITL instance {instance})")
        work = tmp_path / f"sitl{instance}"
        work.mkdir()
        log = open(work / "sitl.log", "w")  # noqa: SIM115 - closed with the process
        proc = subprocess.Popen(
            [
                str(SITL),
                "--model",
                "+",
                "--speedup",
                "10",
                *_defaults(),
                f"-I{instance}",
                "--home",
                CMAC,
                "-w",
            ],
            cwd=work,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        procs.append((proc, log))
        return port

    procs: list = []
    yield start
    for proc, log in procs:
        stop(proc)
        log.close()


def _check(r, s):
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["status"] == "completed" and s["landed"] and s["disarmed"], s["reason"]
    # the pre-flight waited for the real vehicle: no 3D fix before about 12 s of its time; EKF on
    # GPS 15-135 s after the first heartbeat here (later when MAVProxy connects first), within
    # the 180 s ready timeout
    # ready within the pre-flight's bound (the streams step already waits for the first of
    # each stream, so part of SITL's cold start is spent before this step)
    assert 0 < s["ready_s"] < 180, s["ready_s"]
    assert s["streams"]["GLOBAL_POSITION_INT"].startswith("interval")
    assert "param WPNAV_ACCEL: 250 -> 500" in s["events"]
    assert "param WPNAV_ACCEL: restored 250" in s["events"]
    assert s["vehicle_limits"]["WPNAV_ACCEL"] == 500.0


def test_arducopter_sitl_flies_the_mission_over_tcp(sitl, tmp_path):
    port = sitl(INSTANCE)
    r, _, s = fly(
        tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{port}", mission=MISSION, timeout=240
    )
    _check(r, s)
    # The tracking figures hold when the loop keeps its ticks: SITL runs at 10x on its own clock,
    # and a ground station short of a core skips ticks by design (563 of 600 kept on a quiet
    # machine, RMSE 1.52 m; 6.18 m in a loaded CI run of the suite). Below 85 % kept the
    # figures are not judged, and the test says so as an xfail.
    from groundstation.mission import load_mission

    m = load_mission(MISSION)
    full = round(m.mission.duration_s / m.control.dt_s)
    if s["mission_ticks"] < 0.85 * full:
        pytest.xfail(
            f"the loop kept {s['mission_ticks']} of {full} mission ticks (a loaded machine): "
            f"RMSE {s['tracking_rmse_m']:.2f} m not judged"
        )
    # Measured over TCP at 10x on this 2-core machine under load (load
    # average 7-9): with estimation.method "raw", RMSE 1.60 / 1.80 / 1.63 m, flown 0.990 / 0.988 /
    # 0.990 of planned (flight 14-15 s wall, the whole command 26-28 s); with "ekf" (the
    # mission's now; load 9-11) RMSE 2.15 / 1.90 / 1.92 m, flown 0.986 / 0.988 / 0.986, and "raw"
    # in the same hour 2.17 / 2.16 / 3.18 m, 0.986 / 0.987 / 0.981.
    assert s["tracking_rmse_m"] <= 3.0, s["tracking_rmse_m"]
    assert s["avg_secrecy_flown_bps_hz"] >= 0.97 * s["avg_secrecy_planned_bps_hz"]
    # our EKF on ArduPilot's telemetry: 0.091 / 0.102 / 0.088 m against SIMSTATE, position NEES
    # 1.0-1.5, never degraded (before: NEES 27.8, 16 holds); bounds: worst x 3, 2x the 2 dof
    assert s["ekf_rmse_m"] <= 0.3 and s["ekf_nees_mean"] <= 4.0, (
        s["ekf_rmse_m"],
        s["ekf_nees_mean"],
    )
    assert not [e for e in s["events"] if "degraded" in e], s["events"]


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install '.[interop]')")
# MAVProxy's --streamrate -1, the README's: MAVProxy asks for nothing (set_stream_rates in
# MAVProxy/mavproxy.py) and the ground station's SET_MESSAGE_INTERVALs are all SITL is asked.
# With --streamrate=10 (every group, again every 15 s of wall time) MAVProxy falls behind SITL's
# output at 10x on this machine (docs/links.md, "Through MAVProxy"): measured, not a test (each
# run takes 200 s of the suite's longest chain).
@pytest.mark.xfail(
    strict=False,
    reason="passes at load average 6-11 (4 of 4 runs of this test: RMSE 9.7 / 4.5 / 3.0 / "
    "2.6 m, 95-98 % of planned), not reliably under more (2 cores): by hand at load "
    "10-16, RMSE 22.8 m with the loop starved (144 of 600 mission ticks; SITL over "
    "direct UDP at that load: 2.1 / 7.0 / 17.3 m, 406 / 88 / 64 ticks) and two "
    "refused at the parameter step (SITL's PARAM_VALUE reached MAVProxy 16-34 s after "
    "the PARAM_REQUEST_READ in one of them: docs/links.md, 'Through MAVProxy')",
)
def test_arducopter_sitl_flies_the_mission_through_mavproxy(sitl, tmp_path):
    port = sitl(INSTANCE + 1)
    udp = 14660 + INSTANCE
    with mavproxy(
        tmp_path / "mavproxy",
        f"tcp:127.0.0.1:{port}",
        f"udp:127.0.0.1:{udp}",
        "--streamrate=-1",
    ):
        r, _, s = fly(
            tmp_path / "logs", "--connect", f"udpin:127.0.0.1:{udp}", mission=MISSION, timeout=240
        )
    _check(r, s)
    # measured with --streamrate=-1 at load 6-11: RMSE 9.7 / 4.5 / 3.0 / 2.6 m, 95-98 % of planned
    # (the 9.7: the loop short of CPU). Bounds: the worst + 8 % and 0.92.
    assert s["tracking_rmse_m"] <= 10.5, s["tracking_rmse_m"]
    assert s["avg_secrecy_flown_bps_hz"] >= 0.92 * s["avg_secrecy_planned_bps_hz"]


def _setup_signing(port: int, key: bytes) -> None:
    """Give the SITL our key with SETUP_SIGNING over its (trusted, loopback) TCP link, as
    MAVProxy's `signing setup` does; ArduPilot stores it and signs on every channel from then."""
    import time

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(
        f"tcp:127.0.0.1:{port}", source_system=255, source_component=190, retries=30
    )
    try:
        assert m.wait_heartbeat(timeout=60) is not None, "no heartbeat from SITL"
        stamp = int((time.time() - 1420070400) * 100_000)  # 10 us units since 2015-01-01
        m.mav.setup_signing_send(m.target_system, m.target_component, key, stamp)
        time.sleep(1.0)  # ArduPilot handles it on its next pass over the channel
    finally:
        m.close()


def test_arducopter_sitl_flies_signed_and_refuses_an_unsigned_ground_station(sitl, tmp_path):
    # issue 13: a signed mission on the real autopilot. Measured here (SITL 10x, load ~2): completed,
    # 5590 signed frames accepted, 0 rejected, RMSE 1.53 m, flown 99.07 % of planned; unsigned: one
    # line 0.1 s into the flight; a wrong key: one line after 2.0 s
    port = sitl(INSTANCE + 2)
    key = bytes(range(7, 39))
    key_file = tmp_path / "key"
    key_file.write_text(key.hex() + "\n")
    key_file.chmod(0o600)
    _setup_signing(port, key)
    r, _, s = fly(
        tmp_path / "signed",
        "--connect",
        f"tcp:127.0.0.1:{port}",
        "--signing-key-file",
        str(key_file),
        mission=MISSION,
        timeout=240,
    )
    assert r.returncode == 0 and s["status"] == "completed", (s["reason"], r.stderr[-2000:])
    assert s["signed"] and s["signing_accepted"] > 1000
    rejected = {k: v for k, v in s.items() if k.startswith("signing_rejected_")}
    assert rejected and not any(rejected.values()), rejected
    assert s["tracking_rmse_m"] <= 3.0
    assert s["avg_secrecy_flown_bps_hz"] >= 0.97 * s["avg_secrecy_planned_bps_hz"]
    r, _, s = fly(
        tmp_path / "unsigned", "--connect", f"tcp:127.0.0.1:{port}", mission=MISSION, timeout=120
    )
    assert r.returncode == 1 and s["status"] == "vehicle_lost", s
    assert "the vehicle signs its messages" in s["reason"] and "--signing-key-file" in s["reason"]
    assert s["wall_s"] < 5.0, s["wall_s"]
