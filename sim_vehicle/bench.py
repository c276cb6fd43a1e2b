"""Benchmarks (print median and p99): `python -m sim_vehicle.bench [tick] [flight] [lockstep]`.

1. tick: Simulation.tick() in-process (100 Hz physics step with autopilot, Dryden wind, gusts and
   GPS), GUIDED velocity at 20 m.
2. flight: every tick of the vehicle's part of `groundstation fly missions/paper.toml`, in-process:
   its parameters, boot, GUIDED, arm, take-off to 100 m, a 60 s velocity mission at 10 Hz, LAND
   to disarm, the state read at 10 Hz as the MAVLink server does: 14 230 ticks, per tick median
   and p99 and the CPU of the whole flight's ticks (process time), over several flights.
3. lockstep: SIM_STEP(0.1 s) round trip over real UDP against a `python -m sim_vehicle` child,
   including every stream message it emits, and the resulting sim-time speed-up.
4. parts: the two largest parts of a tick, per call, on the inputs of one paper flight (recorded
   from its ticks, then replayed): the wind model's sample (a fresh `CombinedWind` built as the
   simulation builds it, which must give the flight's winds again) and `dynamics.advance`.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time

import numpy as np

from sim_vehicle.dynamics import advance
from sim_vehicle.modes import Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint
from sim_vehicle.simulation import TICK_S, Simulation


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


PAPER_PARAMS = {  # what `groundstation fly missions/paper.toml` starts its vehicle with
    "SIM_WIND_SPD": 3.0,
    "SIM_WIND_DIR": 270.0,
    "SIM_WIND_TURB": 0.5,
    "SIM_GPS1_NOISE": 1.0,
    "SIM_GPS1_HZ": 5,
    "SIM_GPS1_LAG_MS": 100,
    "SIM_DRAG_COEF": 0.3,
    "SIM_VEL_MAX": 40.0,
    "WPNAV_ACCEL": 800,
    "PSC_VELXY_P": 2.0,
}
FLIGHT_TICKS = 14_230  # 142.3 s, the paper flight's vehicle time


def paper_setpoint(k: int, p_down_m: float) -> SetpointRequest | None:
    """The paper-like flight's GUIDED velocity setpoint at tick ``k`` (every 10th tick of its 60 s
    mission: up to 30 m/s, holding 100 m from the down position ``p_down_m``), else None."""
    if not (2700 <= k < 8700 and k % 10 == 0):
        return None
    tau = (k - 2700) / 6000.0
    return SetpointRequest(
        frame=1,
        type_mask=3527,
        vx_mps=30.0 * math.sin(math.pi * tau),
        vy_mps=-12.0 * math.cos(2 * math.pi * tau),
        vz_mps=-0.2 * (100.0 + p_down_m),
    )


def _paper_flight(sim: Simulation | None = None) -> list[float]:
    """One paper-like flight (of ``sim``, default a fresh one); returns each tick's wall time (s)."""
    sim = Simulation(ParamStore(PAPER_PARAMS), seed=1) if sim is None else sim
    ap = sim.autopilot
    samples = []
    clock = time.perf_counter
    for k in range(FLIGHT_TICKS):
        if k % 10 == 0:  # the server's 10 Hz: heartbeat, streams (they read the state)
            st = sim.state
            ap.gcs_heartbeat(sim.t_s)
            if k == 300:
                ap.set_mode(int(Mode.GUIDED), sim.t_s, st)
            elif k == 400:
                ap.arm(True, False, sim.t_s, st)
            elif k == 500:
                ap.takeoff(100.0, sim.t_s, st)
            elif (req := paper_setpoint(k, float(st.p_ned_m[2]))) is not None:
                ap.setpoint(
                    decode_setpoint(req, p_ned_m=st.p_ned_m, yaw_rad=st.yaw_rad), sim.t_s, st
                )
            elif k == 9000:
                ap.land(sim.t_s, st)
        t0 = clock()
        sim.tick()
        samples.append(clock() - t0)
    if ap.armed or not sim.state.landed:
        raise RuntimeError("bench flight: the vehicle did not land and disarm")
    return samples


def bench_flight(flights: int = 7) -> None:
    samples, cpu = [], []
    for _ in range(flights):
        c0 = time.process_time()
        samples += _paper_flight()
        cpu.append(time.process_time() - c0)
    _report(f"paper flight, Simulation.tick ({flights} flights of {FLIGHT_TICKS} ticks)", samples)
    c = np.asarray(cpu)
    print(
        f"paper flight: CPU per flight (ticks, the script and the timer) median "
        f"{np.median(c):.3f} s, p99 {np.percentile(c, 99):.3f} s"
    )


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


class _RecordingSimulation(Simulation):
    """A Simulation that keeps the inputs of every tick's wind sample and dynamics step."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.inputs: list[tuple] = []

    def tick(self) -> None:
        t_s, before = self.t_s, self.state
        super().tick()
        self.inputs.append((t_s, before, self.wind_ned_mps))


def bench_parts() -> None:
    params = ParamStore(PAPER_PARAMS)
    sim = _RecordingSimulation(params, seed=1)
    _paper_flight(sim)
    wind = Simulation(params, seed=1).wind  # fresh: the same seed, the same draws
    clock = time.perf_counter
    wind_s, winds = [], []
    for t_s, state, _ in sim.inputs:
        t0 = clock()
        w = wind.sample(t_s, state.p_ned_m, state.v_ned_mps)
        wind_s.append(clock() - t0)
        winds.append(w)
    if winds != [w for _, _, w in sim.inputs]:
        raise RuntimeError("bench parts: the replayed wind differs from the flight's")
    dyn, cmd = sim.dyn_params, (10.0, -5.0, -0.5)  # a command that keeps the vehicle flying
    advance_s = []
    for _, state, w in sim.inputs:
        t0 = clock()
        advance(state, cmd, w, dyn, TICK_S, None, None, True)
        advance_s.append(clock() - t0)
    n = len(sim.inputs)
    _report(f"paper flight, wind sample (steady, Dryden, gusts; {n} ticks)", wind_s)
    _report(f"paper flight, dynamics.advance ({n} ticks)", advance_s)


BENCHES = {
    "tick": bench_tick,
    "flight": bench_flight,
    "lockstep": bench_lockstep,
    "parts": bench_parts,
}

if __name__ == "__main__":
    for name in sys.argv[1:] or list(BENCHES):
        if name not in BENCHES:
            print(f"bench {name!r}: expected one of {', '.join(BENCHES)}", file=sys.stderr)
            sys.exit(2)
        BENCHES[name]()
