"""One scripted PX4 ground-station sequence, run against the real PX4 SITL or sim-vehicle's PX4
flavour, and the side-by-side table of the two (docs/vehicle.md, "PX4 flavour against real PX4").

A development tool: it starts an external binary (../shared/px4-sitl/run-px4, or $PX4_SITL) or
`sim-vehicle --flavour px4` on the same ports (instance N: the vehicle listens on 14580+N and
sends to 14540+N), and drives it with pymavlink as a ground station on the API link does:

    python tools/px4_sequence.py --target px4 --instance 4 --json /tmp/real.json
    python tools/px4_sequence.py --target sim --instance 5 --json /tmp/sim.json
    python tools/px4_sequence.py --table /tmp/real.json /tmp/sim.json

The sequence (times are the vehicle's own, from time_boot_ms, so speed-up does not matter):
identity and system_status until ready; the streams that arrive unasked over 5 s on the ground;
the fastest streams lowered (SET_MESSAGE_INTERVAL, so that this client keeps up with what it
reads; the sim refuses the ids it does not send); parameters read; OFFBOARD disarmed without setpoints, arming in it, Hold, arming, NAV_TAKEOFF
(AMSL home + 20 m) with the modes that follow, OFFBOARD in the air without setpoints, setpoints
at 10 Hz then OFFBOARD, velocity steps north (5 m/s for 10 s, 30 m/s for 8 s, 0 for 6 s), the
setpoints stopped (setpoint-loss failsafe: mode and system_status), LAND until disarmed, the mode
after disarming and arming in it. Every COMMAND_ACK result is recorded.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEFAULT_PX4 = REPO.parent.parent / "shared" / "px4-sitl"
VEL_MASK = 3527
HOLD = (4, 3)  # AUTO.LOITER: main 4, sub 3
OFFBOARD = (6, 0)
READ_PARAMS = (
    "MPC_XY_VEL_MAX",
    "MPC_ACC_HOR",
    "MPC_JERK_AUTO",
    "MPC_TILTMAX_AIR",
    "MPC_Z_V_AUTO_UP",
    "MPC_Z_V_AUTO_DN",
    "MPC_TKO_SPEED",
    "MPC_LAND_SPEED",
    "MPC_LAND_ALT1",
    "MPC_LAND_ALT2",
    "MIS_TAKEOFF_ALT",
    "COM_OF_LOSS_T",
    "COM_OBL_RC_ACT",
    "COM_DISARM_PRFLT",
    "COM_DISARM_LAND",
    "MPC_XY_VEL_P_ACC",
    "MPC_XY_VEL_I_ACC",
    "MPC_XY_P",
)


LOWER_STREAMS_US = {  # message id -> interval after the rates are measured
    30: 100_000,  # ATTITUDE
    31: 100_000,  # ATTITUDE_QUATERNION
    33: 100_000,  # GLOBAL_POSITION_INT
    105: 1_000_000,  # HIGHRES_IMU
    331: 1_000_000,  # ODOMETRY
    36: 1_000_000,  # SERVO_OUTPUT_RAW
    132: 1_000_000,  # DISTANCE_SENSOR
    83: 1_000_000,  # ATTITUDE_TARGET
}


def mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    mains = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STAB"}
    subs = {2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
    name = mains.get(main, str(main))
    return f"{name}.{subs.get(sub, sub)}" if main == 4 else name


class Target:
    """The vehicle under test, started here and killed by its PID."""

    def __init__(
        self, kind: str, instance: int, speedup: float, px4_dir: Path, params: dict[str, float]
    ) -> None:
        self.kind, self.pid, self.proc = kind, None, None
        listen, send = 14580 + instance, 14540 + instance
        if kind == "px4":
            extra = []
            if params:
                pfile = tempfile.NamedTemporaryFile("w", suffix=".params", delete=False)
                pfile.write("".join(f"{k} {v:g}\n" for k, v in params.items()))
                pfile.close()
                extra = ["-p", pfile.name]
            out = subprocess.run(
                [str(px4_dir / "run-px4"), "-s", f"{speedup:g}", "-w", "-I", str(instance), *extra],
                capture_output=True,
                text=True,
                timeout=30,
                check=True,
            )
            self.pid = int(out.stdout.split()[-1])
        else:
            self.log = tempfile.NamedTemporaryFile(prefix="px4sim-", suffix=".log", delete=False)
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "sim_vehicle", "--flavour", "px4", "--clock", "speedup",
                 "--speedup", f"{speedup:g}", "--bind", f"127.0.0.1:{listen}",
                 "--out", f"127.0.0.1:{send}", "--sysid", str(instance + 1),
                 *(f"--param={k}={v:g}" for k, v in params.items())],
                stdout=self.log,
                stderr=subprocess.STDOUT,
                cwd=REPO,
            )  # fmt: skip
            self.pid = self.proc.pid
        self.listen, self.send = listen, send

    def stop(self) -> None:
        if self.pid is None:
            return
        try:
            os.kill(self.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        if self.proc is not None:
            self.proc.wait(timeout=10)
        self.pid = None


class Session:
    def __init__(self, target: Target, sysid: int) -> None:
        self.m = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{target.send}", source_system=250, source_component=190
        )
        # the API link sends ~400 messages per vehicle second: a deep buffer, so that none is
        # lost while this process is busy
        self.m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        self.target_port = target.listen
        self.sysid = sysid
        self.t_s = 0.0  # vehicle time (time_boot_ms)
        self.mode = None
        self.base_mode = None
        self.status = None
        self.armed = False
        self.modes: list[tuple[float, str]] = []
        self.statuses: list[tuple[float, int]] = []
        self.texts: list[tuple[float, str]] = []
        self.acks: list[dict] = []
        self.counts: Counter = Counter()
        self.landed_state = None
        self.vel: list[tuple[float, float, float, float]] = []  # t, vn cmd, vn, ve
        self.alt_m = 0.0
        self.home_amsl_m = None
        self.v_cmd = 0.0
        self.identity = None
        self.params: dict[str, float] = {}
        self._last_ack = None
        self._tx_ready = False

    def _tx(self):
        if not self._tx_ready:  # PX4 answers whoever sent to its API port: send there once
            self.m.port.sendto(b"", ("127.0.0.1", self.target_port))
            self.m.last_address = ("127.0.0.1", self.target_port)
            self._tx_ready = True
        return self.m.mav

    def pump(self, wall_s: float = 0.0) -> None:
        end = time.monotonic() + wall_s
        while True:
            msg = self.m.recv_match(blocking=wall_s > 0, timeout=max(0.0, end - time.monotonic()))
            if msg is None:
                if time.monotonic() >= end:
                    return
                continue
            self._on(msg)
            if wall_s == 0.0 and time.monotonic() >= end:
                pass

    def _on(self, msg) -> None:
        t = msg.get_type()
        if t == "BAD_DATA" or msg.get_srcSystem() != self.sysid:
            return
        self.counts[t] += 1
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and t in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
            self.t_s = max(self.t_s, tb / 1000.0)
        if t == "HEARTBEAT" and msg.get_srcComponent() == 1:
            if self.identity is None:
                self.identity = {"type": msg.type, "autopilot": msg.autopilot}
            name = mode_name(msg.custom_mode)
            if name != self.mode:
                self.modes.append((round(self.t_s, 2), name))
                self.mode = name
            if msg.system_status != self.status:
                self.statuses.append((round(self.t_s, 2), msg.system_status))
                self.status = msg.system_status
            self.base_mode = msg.base_mode
            self.armed = bool(msg.base_mode & 128)
        elif t == "STATUSTEXT":
            self.texts.append((round(self.t_s, 2), msg.text))
        elif t == "COMMAND_ACK":
            self._last_ack = msg
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif t == "LOCAL_POSITION_NED":
            self.vel.append((self.t_s, self.v_cmd, msg.vx, msg.vy))
            self.alt_m = -msg.z
        elif t == "HOME_POSITION":
            self.home_amsl_m = msg.altitude / 1000.0
        elif t == "PARAM_VALUE":
            self.params[msg.param_id] = round(float(msg.param_value), 4)

    def wait_time(self, dt_s: float, every=None) -> None:
        """Run for dt_s of vehicle time; every(t) called as often as messages arrive."""
        t_end = self.t_s + dt_s
        wall_end = time.monotonic() + dt_s * 3 + 10
        while self.t_s < t_end and time.monotonic() < wall_end:
            self.pump(0.01)
            if every is not None:
                every()

    def wait_for(self, pred, max_vehicle_s: float, every=None) -> float | None:
        t0 = self.t_s
        wall_end = time.monotonic() + max_vehicle_s + 30
        while self.t_s - t0 < max_vehicle_s and time.monotonic() < wall_end:
            self.pump(0.01)
            if every is not None:
                every()
            if pred():
                return round(self.t_s - t0, 2)
        return None

    def command(self, label: str, cmd: int, *p: float, every=None) -> int | None:
        params = list(p) + [0.0] * (7 - len(p))
        self._last_ack = None
        self._tx().command_long_send(self.sysid, 1, cmd, 0, *params)
        wall_end = time.monotonic() + 3.0
        while time.monotonic() < wall_end:
            self.pump(0.01)
            if every is not None:
                every()
            a = self._last_ack
            if a is not None and a.command == cmd:
                self.acks.append({"step": label, "t_s": round(self.t_s, 2), "result": a.result})
                return a.result
        self.acks.append({"step": label, "t_s": round(self.t_s, 2), "result": None})
        return None

    def set_mode(self, label: str, main_sub: tuple[int, int], every=None) -> int | None:
        return self.command(label, 176, 1, float(main_sub[0]), float(main_sub[1]), every=every)

    def setpoint(self) -> None:
        self._tx().set_position_target_local_ned_send(
            int(self.t_s * 1000), self.sysid, 1, 1, VEL_MASK, 0, 0, 0, self.v_cmd, 0, 0, 0, 0, 0,
            0, 0,
        )  # fmt: skip

    def streaming(self, period_s: float = 0.1):
        last = {"t": -1.0}

        def every() -> None:
            if self.t_s - last["t"] >= period_s:
                last["t"] = self.t_s
                self.setpoint()

        return every


def run(kind: str, instance: int, speedup: float, px4_dir: Path, params: dict) -> dict:
    target = Target(kind, instance, speedup, px4_dir, params)
    out: dict = {"target": kind, "speedup": speedup, "set_params": params}
    try:
        s = Session(target, sysid=instance + 1)
        s._tx()
        s._tx().heartbeat_send(6, 8, 0, 0, 4)
        s.wait_for(lambda: s.status == 3, 60.0)
        out["ready_s"] = s.t_s
        s.counts.clear()
        t0 = s.t_s
        s.wait_time(5.0)
        span = s.t_s - t0
        out["rates_hz"] = {k: round(v / span, 1) for k, v in sorted(s.counts.items())}
        # lower the fastest streams (both vehicles alike) so that this Python client never
        # lags behind what it receives: its clock is the vehicle's time it has read
        for mid, us in LOWER_STREAMS_US.items():
            s.command(f"SET_MESSAGE_INTERVAL {mid}", 511, float(mid), float(us))
        s.acks = []
        for name in READ_PARAMS:
            s._tx().param_request_read_send(s.sysid, 1, name.encode(), -1)
            s.pump(0.05)
        s.wait_time(0.5)
        out["params"] = dict(s.params)
        out["identity"] = s.identity
        out["boot_mode"] = s.modes[0][1] if s.modes else None
        s.set_mode("OFFBOARD disarmed, no setpoints", OFFBOARD)
        s.wait_time(1.5)
        s.command("arm in OFFBOARD, no setpoints", 400, 1)
        s.set_mode("Hold", HOLD)
        s.wait_time(1.5)
        s.command("arm in Hold", 400, 1)
        s.wait_time(1.0)
        home = s.home_amsl_m if s.home_amsl_m is not None else 0.0
        t_cmd = s.t_s
        s.command("NAV_TAKEOFF p7 = home AMSL + 20", 22, 0, 0, 0, math.nan, math.nan, math.nan,
                  home + 20.0)  # fmt: skip
        dt = s.wait_for(lambda: s.alt_m >= 19.5, 60.0)
        out["takeoff_19_5m_s"] = dt
        s.wait_for(lambda: s.mode == "AUTO.LOITER", 20.0)
        out["takeoff_to_loiter_s"] = round(s.t_s - t_cmd, 2)
        s.wait_time(2.0)
        s.set_mode("OFFBOARD in the air, no setpoints", OFFBOARD)
        every = s.streaming()
        s.v_cmd = 0.0
        s.wait_time(1.0, every)
        s.set_mode("OFFBOARD after 1 s of setpoints", OFFBOARD, every)
        s.wait_for(lambda: s.mode == "OFFBOARD", 5.0, every)
        v0 = len(s.vel)
        for v, dur in ((5.0, 10.0), (30.0, 8.0), (0.0, 6.0)):
            s.v_cmd = v
            s.wait_time(dur, every)
        out["steps"] = [(round(t, 3), c, round(vn, 3), round(ve, 3)) for t, c, vn, ve in s.vel[v0:]]
        t_stop = s.t_s
        s.wait_for(lambda: s.mode != "OFFBOARD", 60.0)
        out["setpoint_loss"] = {
            "mode": s.mode,
            "after_s": round(s.t_s - t_stop, 2),
            "system_status": s.status,
        }
        s.wait_time(3.0)
        out["setpoint_loss"]["system_status_3s_later"] = s.status
        out["setpoint_loss"]["mode_3s_later"] = s.mode
        t_land = s.t_s
        s.command("NAV_LAND", 21)
        dt = s.wait_for(lambda: not s.armed, 120.0)
        out["land_to_disarm_s"] = dt
        out["land_from_alt_m"] = None
        s.wait_time(1.5)
        out["mode_after_disarm"] = s.mode
        s.command("arm in the mode after disarm", 400, 1)
        s.wait_time(1.0)
        if s.armed:
            s.command("disarm", 400, 0)
        out["land_t_s"] = t_land
        out["acks"] = s.acks
        out["modes"] = s.modes
        out["statuses"] = s.statuses
        out["texts"] = s.texts
        return out
    finally:
        target.stop()


def _rate(r: dict, name: str) -> str:
    v = r.get("rates_hz", {}).get(name)
    return "-" if v is None else f"{v:g}"


def _step_metrics(steps: list) -> dict:
    """From the 5 -> 30 -> 0 m/s steps: v after 10 s at 5 m/s, top speed, peak acceleration over
    0.5 s windows while commanded 30, peak deceleration at the 0 step."""
    out = {}
    by_cmd: dict[float, list] = {}
    for t, c, vn, _ in steps:
        by_cmd.setdefault(c, []).append((t, vn))
    five = by_cmd.get(5.0, [])
    thirty = by_cmd.get(30.0, [])
    zero = by_cmd.get(0.0, [])
    if five:
        out["v_after_10s_at_5"] = five[-1][1]
    if thirty:
        out["top_speed"] = max(v for _, v in thirty)
        out["peak_accel"] = _peak_rate(thirty, +1)
    if zero:
        out["peak_brake"] = _peak_rate(zero, -1)
    return out


def _peak_rate(series: list, sign: int) -> float:
    best = 0.0
    j = 0
    for t, v in series:
        while j < len(series) and series[j][0] < t + 0.5:
            j += 1
        if j < len(series) and series[j][0] - t < 0.7:
            best = max(best, sign * (series[j][1] - v) / (series[j][0] - t))
    return round(best, 2)


def table(real: dict, sim: dict) -> str:
    rows = [("", "real PX4 SITL", "sim-vehicle --flavour px4")]

    def row(label, f):
        rows.append((label, str(f(real)), str(f(sim))))

    row("HEARTBEAT type / autopilot", lambda r: f"{r['identity']['type']} / "
        f"{r['identity']['autopilot']}")  # fmt: skip
    row("boot mode", lambda r: r["boot_mode"])
    row("system_status sequence", lambda r: " ".join(str(s) for _, s in r["statuses"]))
    labels = [a["step"] for a in real["acks"]]
    for lab in labels:
        row(f"ACK: {lab}", lambda r, lab=lab: next(
            (a["result"] for a in r["acks"] if a["step"] == lab), "-"))  # fmt: skip
    row("modes entered", lambda r: " > ".join(m for _, m in r["modes"]))
    row("take-off: 19.5 m after (s)", lambda r: r["takeoff_19_5m_s"])
    row("take-off: AUTO.LOITER after (s)", lambda r: r["takeoff_to_loiter_s"])
    for k, lab in (
        ("v_after_10s_at_5", "OFFBOARD 5 m/s north: v after 10 s (m/s)"),
        ("top_speed", "OFFBOARD 30 m/s north: top speed (m/s)"),
        ("peak_accel", "  peak acceleration, 0.5 s window (m/s^2)"),
        ("peak_brake", "0 m/s: peak braking, 0.5 s window (m/s^2)"),
    ):
        row(lab, lambda r, k=k: _step_metrics(r["steps"]).get(k, "-"))
    row("setpoints stopped: mode, after (s)", lambda r: f"{r['setpoint_loss']['mode']}, "
        f"{r['setpoint_loss']['after_s']}")  # fmt: skip
    row("  system_status 3 s later", lambda r: r["setpoint_loss"]["system_status_3s_later"])
    row("LAND: disarmed after (s)", lambda r: r["land_to_disarm_s"])
    row("mode after disarm", lambda r: r["mode_after_disarm"])
    for p in ("COM_OF_LOSS_T", "MIS_TAKEOFF_ALT", "MPC_XY_VEL_MAX", "MPC_TILTMAX_AIR"):
        row(f"param {p}", lambda r, p=p: r["params"].get(p, "-"))
    names = sorted(set(real["rates_hz"]) | set(sim["rates_hz"]))
    for n in names:
        row(f"stream {n} (Hz, vehicle time)", lambda r, n=n: _rate(r, n))
    lines = ["| " + " | ".join(rows[0]) + " |", "|---|---|---|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--target", choices=("px4", "sim"))
    ap.add_argument("--instance", type=int, default=4)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--table", nargs=2, type=Path, metavar=("REAL", "SIM"))
    a = ap.parse_args(argv)
    if a.table:
        real, sim = (json.loads(p.read_text()) for p in a.table)
        print(table(real, sim))
        return 0
    if a.target is None or a.json is None:
        ap.error("--target and --json, or --table REAL SIM")
    px4_dir = Path(os.environ.get("PX4_SITL", DEFAULT_PX4))
    params = {k: float(v) for k, _, v in (p.partition("=") for p in a.param)}
    out = run(a.target, a.instance, a.speedup, px4_dir, params)
    tmp = a.json.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=1))
    tmp.replace(a.json)
    print(json.dumps({k: v for k, v in out.items() if k not in ("steps", "texts")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
