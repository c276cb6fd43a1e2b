"""Step tests of ArduCopter's GUIDED horizontal velocity response on the real ArduPilot SITL.

A development tool, not part of the installed package: it drives an external binary
(../shared/ardupilot-sitl/arducopter, or $ARDUPILOT_SITL) through `run-arducopter`, so it lives in
tools/ beside the package rather than in groundstation/bench (which holds benchmarks printing
median and p99). The fit itself is pure and lives in groundstation/control/arducopter.py.

    python tools/arducopter_steps.py --instance 1 --speedup 10 --out tests/data/arducopter_stock
    python tools/arducopter_steps.py --instance 2 --param WPNAV_ACCEL=500 --param ANGLE_MAX=4500 \
        --out tests/data/arducopter_accel500

What it does, as a real ground station must (docs/vehicle.md, "sim_vehicle against ArduCopter"):
1. starts SITL (`run-arducopter -s K -w -I N -p params`), connects to tcp:127.0.0.1:5760+10N;
2. listens without asking for anything until "ArduPilot Ready" + 3 s and records which messages
   arrived unasked and the mode the vehicle switched itself to;
3. requests streams with SET_MESSAGE_INTERVAL (ArduPilot sends none until asked), reads the
   parameters that shape GUIDED (PARAM_REQUEST_READ), sends NAV_TAKEOFF while not in GUIDED and
   records the ACK, waits until the EKF uses GPS (STATUSTEXT "is using GPS", home set);
4. GUIDED (confirmed in the heartbeat), arm, take off to --alt-m, then velocity steps north
   (SET_POSITION_TARGET_LOCAL_NED, frame 1, type_mask 3527, re-sent every 0.1 s of *sim* time:
   the loop is paced by LOCAL_POSITION_NED's time_boot_ms, not the wall clock) of 2, 5, 10 and
   30 m/s with reversals, one east step, then a GUID_TIMEOUT test (setpoints stop) and LAND until
   the vehicle disarms by itself.
Writes OUT.csv (10 Hz: sim time s, commanded and EKF velocity north/east m/s, true pitch/roll
rad from SIMSTATE, relative altitude m, phase) and OUT.json (parameters, what arrived unasked,
boot mode, ACKs, times to ready, take-off and landing times). Kills the SITL it started.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

HERE = Path(__file__).resolve().parent
DEFAULT_SITL_DIR = HERE.parent.parent.parent / "shared" / "ardupilot-sitl"
STREAMS_HZ = {  # message id -> sim-time rate (Hz)
    32: 20.0,  # LOCAL_POSITION_NED
    33: 10.0,  # GLOBAL_POSITION_INT
    164: 20.0,  # SIMSTATE (truth)
    30: 10.0,  # ATTITUDE
    1: 2.0,  # SYS_STATUS
    24: 5.0,  # GPS_RAW_INT
    193: 2.0,  # EKF_STATUS_REPORT
    245: 2.0,  # EXTENDED_SYS_STATE
}
READ_PARAMS = (
    "WPNAV_ACCEL",
    "WPNAV_SPEED",
    "WPNAV_SPEED_UP",
    "WPNAV_SPEED_DN",
    "PSC_JERK_XY",
    "ANGLE_MAX",
    "GUID_TIMEOUT",
    "LAND_SPEED",
    "LAND_SPEED_HIGH",
    "DISARM_DELAY",
    "PSC_VELXY_P",
    "PSC_VELXY_I",
    "PSC_VELXY_D",
    "PSC_POSXY_P",
    "LOIT_SPEED",
)
GUIDED, STABILIZE = 4, 0
VEL_MASK = 3527


class Sitl:
    """One ArduCopter SITL started by run-arducopter; `stop()` kills exactly that PID."""

    def __init__(self, instance: int, speedup: float, params: dict[str, float], workdir: Path):
        workdir.mkdir(parents=True, exist_ok=True)
        cmd = [
            str(sitl_dir() / "run-arducopter"),
            "-s",
            str(speedup),
            "-w",
            "-I",
            str(instance),
            "-d",
            str(workdir),
        ]
        if params:
            pfile = workdir / "extra.parm"
            pfile.write_text("".join(f"{k} {v:g}\n" for k, v in params.items()))
            cmd += ["-p", str(pfile)]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.split()
        self.pid = int(out[-1])
        self.port = 5760 + 10 * instance

    def stop(self) -> None:
        try:
            os.kill(self.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass


def sitl_dir() -> Path:
    env = os.environ.get("ARDUPILOT_SITL")
    return Path(env).resolve().parent if env else DEFAULT_SITL_DIR


class Probe:
    """The MAVLink side: a pymavlink connection, sim time from the vehicle's own messages."""

    def __init__(self, port: int | str):
        """port: SITL's TCP port on loopback, or any pymavlink address (``udpin:HOST:PORT``)."""
        address = port if isinstance(port, str) else f"tcp:127.0.0.1:{port}"
        self.m = mavutil.mavlink_connection(
            address, source_system=255, source_component=190, autoreconnect=False
        )
        self.t_s = 0.0  # latest sim time seen (time_boot_ms)
        self.mode: int | None = None
        self.armed = False
        self.texts: list[tuple[float, str]] = []
        self.seen: dict[str, float] = {}  # message type -> first sim time
        self.last: dict[str, object] = {}
        self.acks: list[tuple[float, int, int]] = []
        self.params: dict[str, float] = {}
        self.wall_hb = time.monotonic()
        self.sim_hb = 0.0
        self.modes: list[tuple[float, int]] = []  # (sim time, custom_mode) at each change

    def pump(self, timeout_s: float = 0.05):
        """Read one message (or None); keep the bookkeeping; heartbeat to the vehicle each 1 s."""
        now = time.monotonic()
        if self.t_s - self.sim_hb >= 1.0 or now - self.wall_hb > 1.0:
            self.m.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
            self.wall_hb, self.sim_hb = now, self.t_s
        msg = self.m.recv_match(blocking=True, timeout=timeout_s)
        if msg is None:
            return None
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return None
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None:
            self.t_s = max(self.t_s, tb / 1e3)
        elif kind == "TIMESYNC" and msg.tc1 == 0:  # the vehicle's request: ts1 = its time, ns
            self.t_s = max(self.t_s, msg.ts1 / 1e9)
        self.seen.setdefault(kind, self.t_s)
        self.last[kind] = msg
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type != 6:
            if int(msg.custom_mode) != self.mode:
                self.modes.append((self.t_s, int(msg.custom_mode)))
            self.mode = int(msg.custom_mode)
            self.armed = bool(msg.base_mode & 128)
        elif kind == "STATUSTEXT":
            self.texts.append((self.t_s, msg.text))
        elif kind == "COMMAND_ACK":
            self.acks.append((self.t_s, int(msg.command), int(msg.result)))
        elif kind == "PARAM_VALUE":
            self.params[msg.param_id] = float(msg.param_value)
        return msg

    def run_until(self, cond, timeout_sim_s: float, wall_cap_s: float = 300.0, every=None):
        t0, w0 = self.t_s, time.monotonic()
        while not cond():
            msg = self.pump()
            if every is not None and msg is not None:
                every(msg)
            if self.t_s - t0 > timeout_sim_s or time.monotonic() - w0 > wall_cap_s:
                raise TimeoutError(f"timed out after {self.t_s - t0:.1f} s sim")

    def command(self, cmd: int, *p: float, wait_s: float = 3.0) -> int | None:
        params = list(p) + [0.0] * (7 - len(p))
        n = len(self.acks)
        self.m.mav.command_long_send(1, 1, cmd, 0, *params)
        try:
            self.run_until(lambda: any(a[1] == cmd for a in self.acks[n:]), wait_s, 20.0)
        except TimeoutError:
            return None
        return next(a[2] for a in self.acks[n:] if a[1] == cmd)

    def wait_ekf_and_home(self, timeout_sim_s: float, wall_cap_s: float) -> None:
        """Until "EKF3 IMU0 is using GPS" and a HOME_POSITION, asking for home every 2 s."""
        asked = [-1e9]

        def ask_home(_msg) -> None:
            if self.t_s - asked[0] > 2.0:
                self.m.mav.command_long_send(1, 1, 410, 0, 0, 0, 0, 0, 0, 0, 0)
                asked[0] = self.t_s

        def ready() -> bool:
            return self.text_seen("is using GPS") is not None and "HOME_POSITION" in self.seen

        self.run_until(ready, timeout_sim_s, wall_cap_s, every=ask_home)

    def text_seen(self, needle: str) -> float | None:
        return next((t for t, s in self.texts if needle in s), None)

    def velocity(self, v_n: float, v_e: float) -> None:
        self.m.mav.set_position_target_local_ned_send(
            int(self.t_s * 1e3), 1, 1, 1, VEL_MASK, 0, 0, 0, v_n, v_e, 0, 0, 0, 0, 0, 0
        )


def step_plan(
    sizes: list[float], hold_s: float, step_s: float
) -> list[tuple[str, float, float, float]]:
    """(phase, duration s, v_n, v_e) after take-off: per size a step, a reversal and a stop."""
    plan = [("settle", hold_s, 0.0, 0.0)]
    for s in sizes:
        plan += [
            (f"step{s:g}", step_s, s, 0.0),
            (f"rev{s:g}", step_s, -s, 0.0),
            (f"stop{s:g}", hold_s, 0.0, 0.0),
        ]
    plan += [("east5", step_s * 0.6, 0.0, 5.0), ("stopeast", hold_s, 0.0, 0.0)]
    return plan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instance", type=int, default=1)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--param", action="append", default=[], help="NAME=VALUE (SITL defaults)")
    ap.add_argument("--sizes", default="2,5,10,30")
    ap.add_argument("--step-s", type=float, default=12.0)
    ap.add_argument("--hold-s", type=float, default=6.0)
    ap.add_argument("--alt-m", type=float, default=40.0)
    ap.add_argument("--out", type=Path, required=True, help="path stem for OUT.csv and OUT.json")
    ap.add_argument("--workdir", type=Path, default=None)
    a = ap.parse_args(argv)
    params = {}
    for item in a.param:
        name, _, value = item.partition("=")
        try:
            params[name] = float(value)
        except ValueError:
            print(f"--param {item!r}: expected NAME=NUMBER", file=sys.stderr)
            return 2
    workdir = a.workdir or Path(f"/tmp/arducopter_steps_I{a.instance}")
    sitl = Sitl(a.instance, a.speedup, params, workdir)
    try:
        return fly(a, params, sitl)
    finally:
        sitl.stop()


def fly(a, params: dict[str, float], sitl: Sitl) -> int:
    wall0 = time.monotonic()
    pr = Probe(sitl.port)
    info: dict = {"speedup": a.speedup, "extra_params": params, "sitl": str(sitl_dir())}
    # 2. listen (heartbeats only, nothing requested) for the first 8 s of sim time
    pr.run_until(lambda: pr.t_s > 8.0, 30.0, 60.0)
    info["unasked_messages"] = sorted(k for k in pr.seen if k != "BAD_DATA")
    info["ardupilot_ready_s"] = pr.text_seen("ArduPilot Ready")
    info["mode_changes_unasked"] = list(pr.modes)
    # 3. streams, parameters, a take-off while not in GUIDED
    for mid, hz in STREAMS_HZ.items():
        pr.command(511, mid, 1e6 / hz, wait_s=2.0)
    for name in READ_PARAMS:
        pr.m.mav.param_request_read_send(1, 1, name.encode(), -1)
    pr.run_until(lambda: all(n in pr.params for n in READ_PARAMS), 10.0, 30.0)
    info["params"] = {n: pr.params[n] for n in READ_PARAMS}
    info["takeoff_ack_not_guided"] = pr.command(22, 0, 0, 0, 0, 0, 0, 10.0)
    info["mode_before_guided"] = pr.mode

    pr.wait_ekf_and_home(120.0, 240.0)
    info["ekf_using_gps_s"] = pr.text_seen("is using GPS")
    info["gps_3d_fix_s"] = next(
        (t for t, s in pr.texts if "GPS 1: detected" in s or "GPS 1: specified" in s), None
    )
    # 4. GUIDED, arm, take off
    for _ in range(5):
        info["set_guided_ack"] = pr.command(176, 1, GUIDED)
        try:
            pr.run_until(lambda: pr.mode == GUIDED, 3.0, 10.0)  # confirmed in the heartbeat
            break
        except TimeoutError:
            continue
    t_guided = pr.t_s
    for _ in range(20):
        r = pr.command(400, 1)
        if r == 0:
            break
        pr.run_until(lambda t=pr.t_s: pr.t_s > t + 1.0, 5.0, 10.0)
    info["arm_ack"] = r
    info["armed_s"] = pr.t_s
    info["time_to_ready_s"] = pr.t_s  # sim time from connection to armed in GUIDED
    info["takeoff_ack"] = pr.command(22, 0, 0, 0, 0, 0, 0, a.alt_m)
    t_to = pr.t_s

    def rel_alt() -> float:
        g = pr.last.get("GLOBAL_POSITION_INT")
        return g.relative_alt / 1e3 if g is not None else 0.0

    pr.run_until(lambda: rel_alt() > a.alt_m - 0.5, 120.0, 120.0)
    info["takeoff_s"] = pr.t_s - t_to
    info["guided_to_airborne_s"] = pr.t_s - t_guided

    rows: list[list] = []
    state = {"cmd": (0.0, 0.0), "phase": "", "next_send": 0.0, "next_log": 0.0}

    def on_msg(msg) -> None:
        if msg.get_type() != "LOCAL_POSITION_NED":
            return
        if pr.t_s >= state["next_send"] and state["phase"] != "timeout":
            pr.velocity(*state["cmd"])
            state["next_send"] = pr.t_s + 0.1
        if pr.t_s >= state["next_log"] - 1e-6:
            ss = pr.last.get("SIMSTATE")
            rows.append(
                [
                    round(msg.time_boot_ms / 1e3, 3),
                    state["cmd"][0],
                    state["cmd"][1],
                    round(msg.vx, 4),
                    round(msg.vy, 4),
                    round(ss.pitch, 5) if ss else "",
                    round(ss.roll, 5) if ss else "",
                    round(-msg.z, 2),
                    state["phase"],
                ]
            )
            state["next_log"] = round(msg.time_boot_ms / 1e3 + 0.1, 3)

    for phase, dur, vn, ve in step_plan([float(x) for x in a.sizes.split(",")], a.hold_s, a.step_s):
        state.update(cmd=(vn, ve), phase=phase)
        t_end = pr.t_s + dur
        pr.run_until(lambda t=t_end: pr.t_s >= t, dur + 5, 120.0, every=on_msg)
    # GUID_TIMEOUT: 10 m/s, then no more setpoints
    state.update(cmd=(10.0, 0.0), phase="pretimeout")
    t_end = pr.t_s + 10.0
    pr.run_until(lambda: pr.t_s >= t_end, 15, 60.0, every=on_msg)
    t_last = pr.t_s
    state.update(phase="timeout")
    t_end = pr.t_s + 12.0
    pr.run_until(lambda: pr.t_s >= t_end, 15, 60.0, every=on_msg)
    info["timeout_last_setpoint_s"] = t_last
    # LAND until disarmed
    info["land_ack"] = pr.command(21)
    t_land = pr.t_s
    alts: list[tuple[float, float]] = []

    def log_alt(msg) -> None:
        if msg.get_type() == "GLOBAL_POSITION_INT":
            alts.append((pr.t_s, msg.relative_alt / 1e3))

    pr.run_until(lambda: not pr.armed, 300.0, 200.0, every=log_alt)
    info["land_to_disarm_s"] = pr.t_s - t_land
    below = [(t, h) for t, h in alts if 2.0 < h < 8.0]
    if len(below) > 2:
        info["land_speed_below_10m_mps"] = (below[0][1] - below[-1][1]) / (
            below[-1][0] - below[0][0]
        )
    above = [(t, h) for t, h in alts if 15.0 < h < a.alt_m - 3.0]
    if len(above) > 2:
        info["land_speed_above_10m_mps"] = (above[0][1] - above[-1][1]) / (
            above[-1][0] - above[0][0]
        )
    touchdown = next((t for t, h in alts if h < 0.3), None)
    info["touchdown_to_disarm_s"] = pr.t_s - touchdown if touchdown else None
    info["mode_changes"] = list(pr.modes)
    info["statustext"] = [(round(t, 2), s) for t, s in pr.texts]
    info["acks"] = pr.acks
    info["wall_s"] = time.monotonic() - wall0
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with open(a.out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "t_s",
                "u_n_mps",
                "u_e_mps",
                "v_n_mps",
                "v_e_mps",
                "pitch_rad",
                "roll_rad",
                "alt_m",
                "phase",
            ]
        )
        w.writerows(rows)
    a.out.with_suffix(".json").write_text(json.dumps(info, indent=1, default=str) + "\n")
    print(
        json.dumps({k: v for k, v in info.items() if k not in ("statustext", "acks")}, default=str)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
