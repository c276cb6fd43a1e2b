"""PX4's OFFBOARD velocity response, identified from step tests against the real PX4 SITL.

Starts ``run-px4 -s SPEEDUP -w -I N`` (../shared/px4-sitl, or $PX4_SITL), takes off to 20 m in
Hold, streams zero-velocity setpoints, enters OFFBOARD, then flies steps of the north velocity
setpoint (0 -> U for HOLD_S, then back to 0) and records GLOBAL_POSITION_INT's velocity (EKF2's,
50 Hz, stamped time_boot_ms; SIH's truth on its display link carries no time: time_usec 0). For each step it fits a first-order lag with dead time,
v(t) = v0 + (v_end - v0) (1 - exp(-(t - delay) / tau)), to the truth's north velocity by least
squares over a grid (dense in delay, closed form in nothing: scipy-free), and prints the table
docs/vehicle.md shows:

    .venv/bin/python tools/px4_steps.py [--instance 1] [--speedup 10] [--steps 2,5,8]

Vehicle times (PX4's boot clock, simulated) throughout.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def px4_dir() -> Path:
    env = os.environ.get("PX4_SITL")
    return Path(env) if env else ROOT.parent.parent / "shared" / "px4-sitl"


class Px4:
    def __init__(self, instance: int, speedup: float):
        self.n = instance
        out = subprocess.run(
            [str(px4_dir() / "run-px4"), "-s", str(speedup), "-w", "-I", str(instance)],
            capture_output=True,
            text=True,
            check=True,
        )
        self.pid = int(out.stdout.split()[-1])
        self.m = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{14540 + instance}", source_system=255, source_component=190
        )
        self.m.wait_heartbeat(timeout=20)
        self.samples: list[tuple[float, float, float, float]] = []  # t_s, vn, ve, vd (truth)
        self.alt_m = None
        self.mode = None
        self._hb = 0.0
        self.t_boot_s = 0.0  # the vehicle's clock (API link)
        # the streams this script does not use (at 10x thousands per wall second)
        for msg_id in (30, 31, 32, 36, 74, 83, 85, 105, 132, 141, 230, 231, 241, 245, 331):
            self.cmd(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1)

    def close(self) -> None:
        os.kill(self.pid, 15)

    def pump(self, wall_s: float, v_sp=None) -> None:
        end = time.monotonic() + wall_s
        while True:
            now = time.monotonic()
            if now - self._hb > 0.5:
                self.m.mav.heartbeat_send(6, 8, 0, 0, 4)
                self._hb = now
            if v_sp is not None:
                self.setpoint(v_sp)
            for _ in range(500):  # bounded: the setpoints go out between
                msg = self.m.recv_match(blocking=False)
                if msg is None:
                    break
                t = msg.get_type()
                if getattr(msg, "time_boot_ms", None) is not None:
                    self.t_boot_s = max(self.t_boot_s, msg.time_boot_ms * 1e-3)
                if t == "GLOBAL_POSITION_INT":
                    self.alt_m = msg.relative_alt * 1e-3
                    self.samples.append(
                        (msg.time_boot_ms * 1e-3, msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2)
                    )
                elif t in ("COMMAND_ACK", "STATUSTEXT") and os.environ.get("PX4_STEPS_DEBUG"):
                    print(msg, file=sys.stderr)
                elif t == "HEARTBEAT" and msg.autopilot == 12:
                    self.mode = mavutil.interpret_px4_mode(msg.base_mode, msg.custom_mode)
            if now >= end:
                return
            time.sleep(0.005)

    def setpoint(self, v) -> None:
        self.m.mav.set_position_target_local_ned_send(
            0,
            self.m.target_system,
            1,
            1,
            3527,
            0,
            0,
            0,
            float(v[0]),
            float(v[1]),
            float(v[2]),
            0,
            0,
            0,
            0,
            0,
        )

    def cmd(self, command, *p) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        self.m.mav.command_long_send(self.m.target_system, 1, command, 0, *p)

    def t_s(self) -> float:
        return self.samples[-1][0] if self.samples else 0.0


def fit_step(t, v, t_step, v0, v1):
    """Least-squares (delay, tau) of a first-order lag with dead time, on a grid."""
    best = (math.inf, 0.0, 0.0)
    tt = t - t_step
    for delay in np.arange(0.0, 0.6, 0.01):
        for tau in np.arange(0.05, 5.0, 0.01):
            x = np.clip(tt - delay, 0.0, None)
            model = v0 + (v1 - v0) * (1.0 - np.exp(-x / tau))
            e = float(np.sum((model - v) ** 2))
            if e < best[0]:
                best = (e, delay, tau)
    rms = math.sqrt(best[0] / len(t))
    return best[1], best[2], rms


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--instance", type=int, default=1)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--steps", default="2,5,8", help="step sizes in m/s, north")
    ap.add_argument("--hold-s", type=float, default=8.0, help="vehicle seconds per step")
    a = ap.parse_args()
    if not (px4_dir() / "run-px4").exists():
        print(f"no PX4 SITL at {px4_dir()} (set PX4_SITL)", file=sys.stderr)
        return 2
    v = Px4(a.instance, a.speedup)
    try:
        s = a.speedup
        v.pump(1.0)
        v.m.mav.command_long_send(  # GLOBAL_POSITION_INT at 50 Hz (PX4's default; asked)
            v.m.target_system,
            1,
            mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            33,
            20000,
            0,
            0,
            0,
            0,
            0,
        )
        home_alt = None
        while home_alt is None:
            m = v.m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=2)
            home_alt = m.alt * 1e-3 - m.relative_alt * 1e-3
        # armed and not taking off, PX4 disarms after COM_DISARM_PRFLT (10 s: 1 s wall at 10x)
        v.cmd(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        v.pump(0.05)
        print(f"armed? home alt {home_alt:.1f} m, mode {v.mode}", file=sys.stderr)
        v.cmd(
            mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
            0,
            0,
            0,
            math.nan,
            math.nan,
            math.nan,
            home_alt + 20.0,
        )
        while (v.alt_m or 0) < 19.0 or v.mode != "LOITER":
            v.pump(0.05)
            if os.environ.get("PX4_STEPS_DEBUG"):
                print(v.alt_m, v.mode, v.t_s(), len(v.samples), file=sys.stderr)
        print(f"at {v.alt_m:.1f} m in {v.mode}", file=sys.stderr)
        v.pump(1.0 / s * 10, v_sp=(0, 0, 0))  # 1 s of setpoints
        v.cmd(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        while v.mode != "OFFBOARD":
            v.pump(0.02, v_sp=(0, 0, 0))
        v.pump(3.0 / s, v_sp=(0, 0, 0))
        rows = []
        for u in [float(x) for x in a.steps.split(",")]:
            for v0, v1 in ((0.0, u), (u, 0.0)):
                t_step = v.t_s()
                end = t_step + a.hold_s
                while v.t_s() < end:
                    v.pump(0.01, v_sp=(v1, 0, 0))
                if v.mode != "OFFBOARD":
                    print(
                        f"left OFFBOARD ({v.mode}) during the step {v0:g} -> {v1:g}",
                        file=sys.stderr,
                    )
                    return 1
                d = np.array([r for r in v.samples if t_step <= r[0] <= end])
                if os.environ.get("PX4_STEPS_DEBUG"):
                    print(len(d), d[:3, :2].tolist(), d[-3:, :2].tolist(), file=sys.stderr)
                t, vn = d[:, 0], d[:, 1]
                v_end = float(np.mean(vn[t > end - 1.0]))
                delay, tau, rms = fit_step(t, vn, t_step, vn[0], v_end)
                # acceleration over 0.5 s windows (the README's measure)
                tw = np.arange(t[0], t[-1] - 0.5, 0.1)
                vw = np.interp(tw, t, vn)
                acc = (np.interp(tw + 0.5, t, vn) - vw) / 0.5
                rows.append((v0, v1, v_end, delay, tau, rms, float(np.max(np.abs(acc)))))
        print(
            "| step (m/s) | final (m/s) | dead time (s) | time constant (s) | fit RMS (m/s) "
            "| peak accel (m/s^2) |"
        )
        print("|---|---|---|---|---|---|")
        for v0, v1, v_end, delay, tau, rms, acc in rows:
            print(
                f"| {v0:g} -> {v1:g} | {v_end:.2f} | {delay:.2f} | {tau:.2f} | {rms:.3f} "
                f"| {acc:.1f} |"
            )
        v.cmd(mavutil.mavlink.MAV_CMD_NAV_LAND)
        v.pump(0.5)
    finally:
        v.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
