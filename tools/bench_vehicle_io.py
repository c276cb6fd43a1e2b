"""The vehicle's MAVLink I/O, pymavlink against mavlink_wire (print median and p99):

    .venv/bin/python tools/bench_vehicle_io.py               # 1-3 below, in process
    .venv/bin/python tools/bench_vehicle_io.py --flights 10  # and 4

1. parse: one lockstep step's datagram as the ground station sends it (SET_POSITION_TARGET_LOCAL_NED
   + COMMAND_LONG SIM_STEP): pymavlink's ``parse_buffer`` against ``FrameParser.parse``.
2. telemetry: one step's telemetry as a flight streams it (the 9 messages due at a 0.1 s tick,
   the vehicle's own ``build``), packed by pymavlink (its message class and ``pack``, what the
   ``*_encode`` + ``pack`` did) against ``FramePacker``.
3. step: a whole lockstep step in ``VehicleServer._handle_datagram`` (parse, 10 physics ticks,
   telemetry, one datagram out over loopback UDP) with ``fast_wire=False`` (pymavlink for every
   frame) against the default; the physics is the same in both.

4. flights: ``groundstation fly missions/paper.toml --plan PLAN --quiet`` N times (the plan made
   once), the vehicle process's CPU from the last line of its log (``cpu: user .. s, system ..
   s``, start-up included) and the flight's wall time and speed-up from summary.json.

The two sides of rows 1-3 alternate in blocks, so a change in the machine's load hits both.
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

from mavlink_wire import FramePacker, FrameParser
from sim_vehicle import streams as S
from sim_vehicle.clock import ClockMode
from sim_vehicle.config import VehicleConfig
from sim_vehicle.mavlink_server import MAV_CMD_SIM_STEP, VehicleServer

GUIDED = 4
STEP_IDS = (S.SYS_STATUS, S.GLOBAL_POSITION_INT, S.LOCAL_POSITION_NED, S.ATTITUDE, S.SIM_STATE,
            S.POSITION_TARGET_LOCAL_NED, S.GPS_RAW_INT, S.HEARTBEAT, S.WIND)  # fmt: skip


def _report(name: str, samples_s: list[float]) -> float:
    a = np.asarray(samples_s) * 1e6
    med = float(np.median(a))
    print(f"{name}: n={len(a)} median {med:.1f} us, p99 {np.percentile(a, 99):.1f} us")
    return med


def _alternate(fns: dict, n: int, block: int = 50) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {k: [] for k in fns}
    clock = time.perf_counter
    for _ in range(n // block):
        for name, fn in fns.items():
            s = out[name]
            for _ in range(block):
                t0 = clock()
                fn()
                s.append(clock() - t0)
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


def _flying(fast_wire: bool, sink: socket.socket) -> tuple[VehicleServer, _Gcs]:
    cfg = VehicleConfig(outs=(sink.getsockname(),), clock=ClockMode.LOCKSTEP, seed=1)
    server = VehicleServer(cfg, fast_wire=fast_wire)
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
    g = _Gcs()
    data = g.step()
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=0)
    mav.robust_parsing = True
    frames = FrameParser(mavlink.mavlink_map)
    assert [m.get_type() for m in frames.parse(data)] == [
        m.get_type() for m in mav.parse_buffer(data)
    ]
    r = _alternate({"pymavlink": lambda: mav.parse_buffer(data), "mavlink_wire": lambda: frames.parse(data)}, n)  # fmt: skip
    a = _report("parse a step's datagram (2 frames), pymavlink parse_buffer", r["pymavlink"])
    b = _report("parse a step's datagram (2 frames), mavlink_wire FrameParser", r["mavlink_wire"])
    print(f"  -> {a / b:.1f}x")


def bench_telemetry(n: int = 3000) -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    server, _ = _flying(True, sink)
    link = next(iter(server.links.values()))
    mav = link.mav
    packer = FramePacker(mavlink.mavlink_map)
    classes = mavlink.mavlink_map
    build = server.build
    ids = [m for m in STEP_IDS if build(m) is not None]

    def pymavlink_step() -> None:
        for m in ids:
            out = build(m)
            classes[out.msg_id](*out.fields).pack(mav)

    def wire_step() -> None:
        for m in ids:
            out = build(m)
            packer.frame(out.msg_id, mav.seq, mav.srcSystem, mav.srcComponent, *out.fields)

    for m in ids:  # the same bytes (the tests check this for every message)
        out = build(m)
        assert classes[m](*out.fields).pack(mav) == packer.frame(m, mav.seq, 1, 1, *out.fields)
    r = _alternate({"pymavlink": pymavlink_step, "mavlink_wire": wire_step}, n)
    label = f"build + pack a step's telemetry ({len(ids)} messages)"
    a = _report(f"{label}, pymavlink", r["pymavlink"])
    b = _report(f"{label}, mavlink_wire", r["mavlink_wire"])
    print(f"  -> {a / b:.1f}x, {(a - b) / len(ids):.1f} us per message")
    server.close()
    sink.close()


def bench_step(n: int = 1500) -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    addr = sink.getsockname()
    ref, g_ref = _flying(False, sink)
    fast, g_fast = _flying(True, sink)
    fns = {
        "pymavlink": lambda: ref._handle_datagram(g_ref.step(), addr),  # noqa: SLF001
        "mavlink_wire": lambda: fast._handle_datagram(g_fast.step(), addr),  # noqa: SLF001
    }
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(n // 25):  # blocks of 25 steps each, the sink drained between blocks
        for name, fn in fns.items():
            r = _alternate({name: fn}, 25, block=25)
            out[name] += r[name]
            _drain(sink)
    a = _report("lockstep step (_handle_datagram: parse, 10 ticks, telemetry, send), pymavlink", out["pymavlink"])  # fmt: skip
    b = _report("lockstep step (_handle_datagram: parse, 10 ticks, telemetry, send), mavlink_wire", out["mavlink_wire"])  # fmt: skip
    print(f"  -> {a - b:.1f} us less per step ({100 * (a - b) / a:.0f} %)")
    assert ref.link_report() == fast.link_report()
    ref.close()
    fast.close()
    sink.close()


ROOT = Path(__file__).resolve().parent.parent
_CPU = re.compile(r"cpu: user ([0-9.]+) s, system ([0-9.]+) s")


def bench_flights(n: int) -> None:
    gs = [sys.executable, "-m", "groundstation"]
    with tempfile.TemporaryDirectory() as tmp:
        plan = Path(tmp) / "plan.json"
        subprocess.run([*gs, "plan", "missions/paper.toml", "--out", str(plan)], cwd=ROOT,
                       check=True, capture_output=True)  # fmt: skip
        cpu, wall, speed = [], [], []
        for k in range(n):
            out = subprocess.run(
                [*gs, "fly", "missions/paper.toml", "--plan", str(plan), "--quiet",
                 "--log-dir", str(Path(tmp) / f"f{k}")],
                cwd=ROOT, check=True, capture_output=True, text=True,
            ).stdout.strip().splitlines()[-1]  # fmt: skip
            summary = json.loads(Path(out).read_text())
            m = _CPU.findall((Path(out).parent / "vehicle.log").read_text())[-1]
            cpu.append(float(m[0]) + float(m[1]))
            wall.append(summary["wall_s"])
            speed.append(summary["speedup"])
        print(f"flights: n={n}, load average {os.getloadavg()[0]:.2f} at the end")
        for name, xs, unit in (("vehicle process CPU", cpu, "s"), ("flight wall", wall, "s"),
                               ("speed-up", speed, "x")):  # fmt: skip
            a = np.asarray(xs)
            print(f"  {name}: median {np.median(a):.3f} {unit}, p99 {np.percentile(a, 99):.3f} "
                  f"{unit}, min {a.min():.3f}, max {a.max():.3f}")  # fmt: skip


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
