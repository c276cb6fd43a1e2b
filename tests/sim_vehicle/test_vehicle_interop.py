"""Real third-party clients fly `sim-vehicle` started as a user would (subprocess, --out PORT).

MAVProxy headless (commands on stdin) and MAVSDK-Python 3.x with its bundled mavsdk_server.
Both run against a speed-up clock (their timeouts are wall-clock) and a raw pymavlink observer
on a second --out port checks what the vehicle really did.
"""

from __future__ import annotations

import asyncio
import importlib.util
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest
from sim_vehicle_harness import Observer, free_udp_port

pytestmark = pytest.mark.interop


def _vehicle(*ports: int, speedup: str = "3") -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sim_vehicle", "--clock", "speedup", "--speedup", speedup]
    for p in ports:
        cmd += ["--out", f"127.0.0.1:{p}"]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.terminate()
        try:
            return proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def _mavproxy() -> str | None:
    exe = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
    return exe if os.path.exists(exe) else None


@pytest.mark.skipif(_mavproxy() is None, reason="MAVProxy (mavproxy.py) is not installed")
def test_mavproxy_headless_flies_the_vehicle(tmp_path):
    port, port_obs = free_udp_port(), free_udp_port()
    obs = Observer(port_obs)
    veh = _vehicle(port, port_obs)
    mp = subprocess.Popen(
        [sys.executable, _mavproxy(), f"--master=udpin:127.0.0.1:{port}", "--nodtr"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in mp.stdout], daemon=True).start()
    out: list[str] = []

    def expect(text: str, timeout_s: float = 15.0) -> None:
        """Wait until MAVProxy has printed `text` (anywhere in its output so far)."""
        if any(text in line for line in out):
            return
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                line = lines.get(timeout=0.2)
            except queue.Empty:
                continue
            out.append(line)
            if text in line:
                return
        raise AssertionError(f"MAVProxy never printed {text!r}:\n{''.join(out)}")

    def send(cmd: str) -> None:
        mp.stdin.write(cmd + "\n")
        mp.stdin.flush()

    try:
        expect("online system 1")
        send("mode guided")
        expect("Mode GUIDED")
        send("arm throttle")
        expect("ARMED")
        send("takeoff 10")
        expect("Takeoff complete")
        expect(" parameters", 30.0)  # MAVFTP times out, then PARAM_REQUEST_LIST
        send("param set GUID_TIMEOUT 2")
        for attempt in range(10):  # the set is confirmed when our PARAM_VALUE echo arrives
            time.sleep(0.3)
            send("param show GUID_TIMEOUT")
            try:
                expect("GUID_TIMEOUT     2.0", 1.0)
                break
            except AssertionError:
                if attempt == 9:
                    raise
        t0 = time.monotonic()
        send("velocity 2 0 0")
        time.sleep(0.6)  # ~1.8 s of sim time, inside GUID_TIMEOUT
        vn = [m.vn for m in obs.since(t0, "SIM_STATE")]
        assert vn and max(vn) > 1.2, vn  # 2 m/s commanded, P loop against drag: 1.74 steady
        send("mode land")
        expect("Mode LAND")
        hb = obs.wait(  # 10 m at LAND_SPEED 0.5 m/s: 20 s of sim time, ~7 s of wall time
            "HEARTBEAT", 15.0, cond=lambda m: m.custom_mode == 9 and not m.base_mode & 128
        )
        assert hb is not None, "did not land and disarm"
        send("exit")
    finally:
        mp.kill()
        mp.wait()
        assert _stop(veh) == 0
        obs.close()


@pytest.mark.skipif(importlib.util.find_spec("mavsdk") is None, reason="mavsdk<4 not installed")
def test_mavsdk_offboard_square():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import mavsdk
        from mavsdk.offboard import VelocityNedYaw
    if not hasattr(mavsdk, "System"):
        pytest.skip("mavsdk 4.x (native binding) has no System/mavsdk_server")
    port, port_obs = free_udp_port(), free_udp_port()
    obs = Observer(port_obs)
    veh = _vehicle(port, port_obs)
    legs: list[tuple[float, float]] = []
    drones: list = []

    async def fly() -> None:
        drone = mavsdk.System(port=free_udp_port())
        drones.append(drone)
        await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
        async for s in drone.core.connection_state():
            if s.is_connected:
                break
        async for h in drone.telemetry.health():
            if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                break
        await drone.action.set_takeoff_altitude(5.0)
        await drone.action.arm()
        await drone.action.takeoff()
        async for p in drone.telemetry.position():
            if p.relative_altitude_m > 4.5:
                break
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0, 0, 0, 0))
        await drone.offboard.start()
        for vn, ve in ((3, 0), (0, 3), (-3, 0), (0, -3)):
            await drone.offboard.set_velocity_ned(VelocityNedYaw(vn, ve, 0, 0))
            await asyncio.sleep(2.0)
            async for pv in drone.telemetry.position_velocity_ned():
                legs.append((pv.velocity.north_m_s, pv.velocity.east_m_s))
                break
        await drone.offboard.stop()
        await drone.action.land()
        async for in_air in drone.telemetry.in_air():
            if not in_air:
                break
        async for armed in drone.telemetry.armed():
            if not armed:
                break

    try:
        asyncio.run(asyncio.wait_for(fly(), 60.0))
        # Each leg: the velocity points where it was commanded (noisy GPS, P loop, drag).
        for (vn, ve), (cn, ce) in zip(legs, ((3, 0), (0, 3), (-3, 0), (0, -3)), strict=True):
            assert vn * cn + ve * ce > 0.7 * 9.0 * 2.0 / 2.3, legs
        t_end = time.monotonic()
        hb = obs.wait("HEARTBEAT", 3.0, since_s=t_end)
        assert hb is not None and not hb.base_mode & 128
        assert 4 in {m.custom_mode for m in obs.since(0.0, "HEARTBEAT")}  # offboard = GUIDED
    finally:
        for drone in drones:  # reap the bundled mavsdk_server (MAVSDK only kills it)
            server = getattr(drone, "_server_process", None)
            if isinstance(server, subprocess.Popen):
                server.kill()
                server.wait(5)
        assert _stop(veh) == 0
        obs.close()
