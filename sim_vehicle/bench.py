"""Benchmarks (print median and p99): `python -m sim_vehicle.bench`.

1. Simulation.tick() in-process (100 Hz physics step with autopilot, Dryden wind and GPS).
2. Lockstep over real UDP: SIM_STEP(0.1 s) round trip against a `python -m sim_vehicle` child,
   including every stream message it emits, and the resulting sim-time speed-up.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import numpy as np

from sim_vehicle.modes import Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint
from sim_vehicle.simulation import Simulation


def _report(name: str, samples_s: list[float]) -> None:
    a = np.asarray(samples_s) * 1e6
    print(f"{name}: n={len(a)} median {np.median(a):.1f} us, p99 {np.percentile(a, 99):.1f} us")


def bench_tick(n: int = 5000) -> None:
    params = ParamStore({"SIM_WIND_TURB": 1.0, "SIM_WIND_SPD": 5.0, "SIM_GUST_RATE": 0.1})
    sim = Simulation(params, seed=0)
    ap = sim.autopilot
    ap.set_mode(int(Mode.GUIDED), 0.0, sim.state)
    ap.arm(True, False, 0.0, sim.state)
    ap.takeoff(20.0, 0.0, sim.state)
    for _ in range(500):
        sim.tick()
    sp = decode_setpoint(
        SetpointRequest(frame=1, type_mask=3527, vx_mps=5.0), p_ned_m=sim.state.p_ned_m, yaw_rad=0
    )
    samples = []
    for k in range(n):
        if k % 10 == 0:
            ap.setpoint(sp, sim.t_s, sim.state)
        t0 = time.perf_counter()
        sim.tick()
        samples.append(time.perf_counter() - t0)
    _report("Simulation.tick (10 ms of sim time)", samples)


def bench_lockstep(steps: int = 300) -> None:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5.0)
    port = rx.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_vehicle", "--clock", "lockstep", "--out", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
    )
    try:
        mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        parser = mavlink.MAVLink(None)
        _, addr = rx.recvfrom(65535)  # first idle heartbeat tells us where the vehicle is
        samples, n_msgs = [], 0
        t_start = time.perf_counter()
        for _ in range(steps):
            t0 = time.perf_counter()
            rx.sendto(
                mav.command_long_encode(1, 1, 31010, 0, 0.1, 0, 0, 0, 0, 0, 0).pack(mav), addr
            )
            done = False
            while not done:
                for m in parser.parse_buffer(rx.recv(65535)) or []:
                    n_msgs += 1
                    done = done or (m.get_type() == "COMMAND_ACK" and m.command == 31010)
            samples.append(time.perf_counter() - t0)
        wall = time.perf_counter() - t_start
        _report("lockstep SIM_STEP(0.1 s) round trip over UDP", samples)
        print(f"lockstep: {steps * 0.1 / wall:.0f}x real time, {n_msgs / steps:.1f} msgs/step")
    finally:
        proc.terminate()
        proc.wait(5)
        rx.close()


if __name__ == "__main__":
    bench_tick()
    bench_lockstep()
