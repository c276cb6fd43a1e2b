"""The vehicle's MAVLink I/O with pymavlink, per operation (print median and p99):

    .venv/bin/python tools/bench_vehicle_io.py               # 1-3 below, in process
    .venv/bin/python tools/bench_vehicle_io.py --flights 10  # and 4

1. parse: one lockstep step's datagram as the ground station sends it (SET_POSITION_TARGET_LOCAL_NED
   + COMMAND_LONG SIM_STEP) with pymavlink's ``parse_buffer``.
2. telemetry: one message of each stream the vehicle sends (HEARTBEAT to WIND, built by
   the vehicle's own ``build``), each packed with ``msg.pack(mav)``.
3. step: a whole lockstep step in ``VehicleServer._handle_datagram`` (parse, 10 physics ticks,
   telemetry, one datagram out over loopback UDP).
4. flights: ``groundstation fly missions/paper.toml --plan PLAN --quiet`` N times (the plan made
   once), the vehicle process's CPU from the last line of its log (``cpu: user .. s, system ..
   s``, start-up included) and the flight's wall time and speed-up from summary.json.

(A script, not part of sim_vehicle: it uses pymavlink and the vehicle's internals.)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_vehicle.clock import ClockMode
from sim_vehicle.config import VehicleConfig
from sim_vehicle.mavlink_server import DEFAULT_INTERVALS_US, MAV_CMD_SIM_STEP, VehicleServer

GUIDED = 4


def _report(name: str, samples_s: list[float]) -> float:
    a = np.asarray(samples_s) * 1e6
    med = float(np.median(a))
    print(f"{name}: n={len(a)} median {med:.1f} us, p99 {np.percentile(a, 99):.1f} us")
    return med


def _time(fn, n: int) -> list[float]:
    clock = time.perf_counter
    out = []
    for _ in range(n):
        t0 = clock()
        fn()
        out.append(clock() - t0)
    return out


class _Gcs:
    """The ground station's datagrams: pymavlink's ``*_send`` (it numbers the frames) writing
    into this object, one datagram per ``take``."""

    def __init__(self) -> None:
        self._frames: list[bytes] = []
        self.mav = mavlink.MAVLink(self, srcSystem=255, srcComponent=190)
        self.k = 0

    def write(self, buf) -> None:
        self._frames.append(bytes(buf))

    def take(self) -> bytes:
        data = b"".join(self._frames)
        self._frames.clear()
        return data

    def step(self) -> bytes:
        """A setpoint and its SIM_STEP in one datagram, as fly sends them in lockstep."""
        self.k += 1
        self.mav.set_position_target_local_ned_send(
            100 * self.k, 1, 1, 1, 0b0000_1111_1100_0111, 0, 0, 0, 4.0, -2.0, 0, 0, 0, 0, 0, 0
        )
        self.mav.command_long_send(1, 1, MAV_CMD_SIM_STEP, 0, 0.1, self.k, 0, 0, 0, 0, 0)
        return self.take()


def _flying(sink: socket.socket) -> tuple[VehicleServer, _Gcs]:
    cfg = VehicleConfig(outs=(sink.getsockname(),), clock=ClockMode.LOCKSTEP, seed=1)
    server = VehicleServer(cfg)
    g = _Gcs()
    addr = sink.getsockname()
    for command, p1, p2, p7 in ((176, 1, GUIDED, 0), (400, 1, 0, 0), (22, 0, 0, 30.0)):
        g.mav.command_long_send(1, 1, command, 0, p1, p2, 0, 0, 0, 0, p7)  # mode, arm, take-off
        server._handle_datagram(g.take(), addr)  # noqa: SLF001 - the step's work, no select
    for _ in range(100):
        server._handle_datagram(g.step(), addr)  # noqa: SLF001
    _drain(sink)
    return server, g


def _drain(sink: socket.socket) -> None:
    sink.setblocking(False)
    try:
        while True:
            sink.recv(65535)
    except BlockingIOError:
        pass


def bench_parse(n: int = 6000) -> None:
    data = _Gcs().step()
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=0)
    mav.robust_parsing = True
    assert [m.get_type() for m in mav.parse_buffer(data)] == [
        "SET_POSITION_TARGET_LOCAL_NED",
        "COMMAND_LONG",
    ]
    _report(
        "parse a step's datagram (2 frames), parse_buffer", _time(lambda: mav.parse_buffer(data), n)
    )


def bench_telemetry(n: int = 3000) -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    server, _ = _flying(sink)
    mav = next(iter(server.links.values())).mav
    build = server.build
    ids = [m for m in DEFAULT_INTERVALS_US if build(m) is not None]

    def step() -> None:
        for m in ids:
            build(m).pack(mav)

    _report(f"build + pack one of each stream ({len(ids)} messages)", _time(step, n))
    server.close()
    sink.close()


def bench_step(n: int = 1500) -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    addr = sink.getsockname()
    server, g = _flying(sink)
    samples: list[float] = []
    for _ in range(n // 25):  # blocks of 25 steps, the sink drained between blocks
        samples += _time(lambda: server._handle_datagram(g.step(), addr), 25)  # noqa: SLF001
        _drain(sink)
    _report("lockstep step (_handle_datagram: parse, 10 ticks, telemetry, send)", samples)
    server.close()
    sink.close()


ROOT = Path(__file__).resolve().parent.parent
_CPU = re.compile(r"cpu: user ([0-9.]+) s, system ([0-9.]+) s")


def bench_flights(n: int) -> None:
    gs = [sys.executable, "-m", "groundstation"]
    with tempfile.TemporaryDirectory() as tmp:
        plan = Path(tmp) / "plan.json"
        subprocess.run(
            [*gs, "plan", "missions/paper.toml", "--out", str(plan)],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        cpu, wall, speed = [], [], []
        for k in range(n):
            out = (
                subprocess.run(
                    [
                        *gs,
                        "fly",
                        "missions/paper.toml",
                        "--plan",
                        str(plan),
                        "--quiet",
                        "--log-dir",
                        str(Path(tmp) / f"f{k}"),
                    ],
                    cwd=ROOT,
                    check=True,
                    capture_output=True,
                    text=True,
                )
                .stdout.strip()
                .splitlines()[-1]
            )
            summary = json.loads(Path(out).read_text())
            m = _CPU.findall((Path(out).parent / "vehicle.log").read_text())[-1]
            cpu.append(float(m[0]) + float(m[1]))
            wall.append(summary["wall_s"])
            speed.append(summary["speedup"])
        print(f"flights: n={n}, load average {os.getloadavg()[0]:.2f} at the end")
        for name, xs, unit in (
            ("vehicle process CPU", cpu, "s"),
            ("flight wall", wall, "s"),
            ("speed-up", speed, "x"),
        ):
            a = np.asarray(xs)
            print(
                f"  {name}: median {np.median(a):.3f} {unit}, p99 {np.percentile(a, 99):.3f} "
                f"{unit}, min {a.min():.3f}, max {a.max():.3f}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=0, help="also fly N paper missions (4.)")
    args = ap.parse_args()
    bench_parse()
    bench_telemetry()
    bench_step()
    if args.flights:
        bench_flights(args.flights)


if __name__ == "__main__":
    main()
