"""MAVSDK-Python, the PX4 way (arm, take-off, offboard velocity, land), against `sim-vehicle
--flavour px4` and against the real PX4 SITL: one session, two vehicles.

MAVSDK decodes PX4's main/sub custom modes only from an autopilot-12 heartbeat, so its
flight_mode stream (TAKEOFF, HOLD, OFFBOARD, LAND) checks the flavour's identity and mode
numbers as MAVSDK reads the real one. The SITL comes from $PX4_SITL (a px4-sitl folder holding
run-px4), else ../shared/px4-sitl beside the repository; without it the test skips and says why
(README "Flying PX4 SITL"). It runs on a free instance number (0..9; ports 14540+N, 14580+N,
18570+N, 19410+N, 19450+N free and no /tmp/px4_lock-N) and is killed by its PID.
"""

from __future__ import annotations

import asyncio
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.interop,
    pytest.mark.skipif(importlib.util.find_spec("mavsdk") is None, reason="mavsdk<4 not installed"),
]

ROOT = Path(__file__).resolve().parents[2]
PX4_DIR = Path(os.environ.get("PX4_SITL", ROOT.parent / "shared" / "px4-sitl"))
RUN_PX4 = PX4_DIR / "run-px4"
SPEEDUP = 5  # MAVSDK's timeouts are wall-clock; PX4 and sim-vehicle both run 5x


def _mavsdk():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import mavsdk
    if not hasattr(mavsdk, "System"):
        pytest.skip("mavsdk 4.x (native binding) has no System/mavsdk_server")
    return mavsdk


def _udp_free(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def _free_instance() -> int:
    """A PX4 instance number whose ports are all free (never 14550: shared by every instance).
    0..9 only: from 10 on every instance's API link sends to 14549 (px4-rc.mavlink)."""
    for n in range(9, -1, -1):
        ports = (14540 + n, 14580 + n, 18570 + n, 19410 + n, 19450 + n, 14280 + n, 14030 + n)
        if all(_udp_free(p) for p in ports) and not Path(f"/tmp/px4_lock-{n}").exists():
            return n
    pytest.skip("no free PX4 instance number in 0..9")


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


async def _session(mavsdk, port: int, seen: dict) -> dict:
    """Arm, take off to 10 m, OFFBOARD velocity 4 m/s north then east, land, until disarmed."""
    from mavsdk.offboard import VelocityNedYaw

    drone = mavsdk.System(port=_free_port())
    try:
        await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
        async for s in drone.core.connection_state():
            if s.is_connected:
                break

        seen["step"] = "connected"

        async def modes() -> None:
            async for m in drone.telemetry.flight_mode():
                if not seen["modes"] or seen["modes"][-1] != m.name:
                    seen["modes"].append(m.name)

        watcher = asyncio.ensure_future(modes())
        async for h in drone.telemetry.health():
            if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                break
        seen["step"] = "healthy"
        await drone.action.set_takeoff_altitude(10.0)  # MIS_TAKEOFF_ALT
        await drone.action.arm()
        seen["step"] = "armed"
        await drone.action.takeoff()
        async for p in drone.telemetry.position():
            if p.relative_altitude_m > 9.0:
                break
        seen["step"] = "airborne"
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0, 0, 0, 0))
        await drone.offboard.start()
        seen["step"] = "offboard"
        for vn, ve in ((4.0, 0.0), (0.0, 4.0)):
            await drone.offboard.set_velocity_ned(VelocityNedYaw(vn, ve, 0, 0))
            await asyncio.sleep(8.0 / SPEEDUP)  # 8 s of vehicle time
            async for pv in drone.telemetry.position_velocity_ned():
                seen["legs"].append((pv.velocity.north_m_s, pv.velocity.east_m_s))
                break
        await drone.offboard.stop()
        await drone.action.land()
        seen["step"] = "landing"
        async for in_air in drone.telemetry.in_air():
            if not in_air:
                break
        seen["step"] = "landed"
        async for armed in drone.telemetry.armed():
            if not armed:
                break
        await asyncio.sleep(0.5)
        watcher.cancel()
        return seen
    finally:
        server = getattr(drone, "_server_process", None)  # reap the bundled mavsdk_server
        if isinstance(server, subprocess.Popen):
            server.kill()
            server.wait(5)


def _fly(mavsdk, port: int, timeout_s: float) -> None:
    seen: dict = {"modes": [], "legs": [], "step": "connecting"}
    try:
        asyncio.run(asyncio.wait_for(_session(mavsdk, port, seen), timeout_s))
    except TimeoutError:
        pytest.fail(f"MAVSDK session: no progress after {seen['step']!r} ({timeout_s:g} s): {seen}")
    _check(seen)


def _check(seen: dict) -> None:
    # each leg flies where it was commanded: PX4's slow integrator gives ~3-3.6 m/s after 8 s
    # (measured on both), so more than half the command along it and little across it
    for (vn, ve), (cn, ce) in zip(seen["legs"], ((4.0, 0.0), (0.0, 4.0)), strict=True):
        along, across = (vn * cn + ve * ce) / 4.0, abs(vn * ce - ve * cn) / 4.0
        assert along > 2.0 and across < 0.5 * along, seen["legs"]
    modes = seen["modes"]
    for name in ("TAKEOFF", "OFFBOARD", "LAND"):
        assert name in modes, modes
    assert modes.index("TAKEOFF") < modes.index("OFFBOARD") < modes.index("LAND"), modes


def test_mavsdk_flies_sim_vehicle_px4_flavour():
    mavsdk = _mavsdk()
    port = _free_port()
    veh = subprocess.Popen(
        [sys.executable, "-m", "sim_vehicle", "--flavour", "px4", "--clock", "speedup",
         "--speedup", str(SPEEDUP), "--out", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        _fly(mavsdk, port, 90.0)
    finally:
        veh.terminate()
        assert veh.wait(10) == 0


@pytest.mark.slow  # a real SITL, as tests/commands/test_fly_arducopter.py
@pytest.mark.skipif(
    not (RUN_PX4.is_file() and os.access(RUN_PX4, os.X_OK)),
    reason=f"no PX4 SITL at {PX4_DIR} (set PX4_SITL; README: Flying PX4 SITL)",
)
def test_mavsdk_flies_the_real_px4_sitl(tmp_path):
    mavsdk = _mavsdk()
    n = _free_instance()
    out = subprocess.run(
        [str(RUN_PX4), "-s", str(SPEEDUP), "-w", "-I", str(n), "-d", str(tmp_path / "px4")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if out.returncode != 0:
        pytest.skip(f"run-px4 -I {n} did not start: {(out.stderr or out.stdout).strip()[-200:]}")
    pid = int(out.stdout.split()[-1])
    try:
        _fly(mavsdk, 14540 + n, 120.0)
    finally:
        os.kill(pid, signal.SIGTERM)
        for _ in range(100):  # it shuts down cleanly on SIGTERM
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            asyncio.run(asyncio.sleep(0.1))
        else:
            os.kill(pid, signal.SIGKILL)
