"""GUIDED velocity steps into, across and with the wind, on ArduCopter SITL and on sim-vehicle.

A development tool beside the package (like tools/arducopter_steps.py, whose SITL launcher and
MAVLink probe it uses): it flies the same step sequence against the real ArduCopter SITL
(../shared/ardupilot-sitl, `run-arducopter -s K -w -I N`) and against `sim-vehicle` with the
ArduCopter flavour's parameters (groundstation.vehicle_child.vehicle_params of
missions/arducopter.toml), and prints one table: per wind and step the top ground speed and the
rise time on each, and their ratio.

    python tools/wind_steps.py --target both --instance 3 --out /tmp/wind_steps
    python tools/wind_steps.py --target sim --out /tmp/wind_sim        # sim-vehicle only
    python tools/wind_steps.py --table /tmp/wind_steps                 # the table from CSVs

The sequence, after a take-off to --alt-m (above SITL's SIM_WIND_T_ALT = 60 m, where its wind
has full strength): for each wind (SIM_WIND_SPD, SIM_WIND_DIR, set by PARAM_SET at run time,
SIM_WIND_TURB 0), a hold, then per direction relative to the wind (into: towards where it comes
from; across: 90 deg to the right; with: downwind) and per commanded speed a step of --step-s
(SET_POSITION_TARGET_LOCAL_NED, frame 1, type_mask 3527, re-sent every 0.1 s of sim time) and a
stop. Velocity is LOCAL_POSITION_NED's on both. Top ground speed: the mean ground speed along the
command over the last 3 s of the step; rise: the time from the step to 90 % of it.
Writes OUT-sitl.csv / OUT-sim.csv (10 Hz rows) and prints the table (markdown).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
from arducopter_steps import STREAMS_HZ, Probe, Sitl  # noqa: E402

GUIDED = 4
RELATIVE_DEG = {"into": 0.0, "across": 90.0, "with": 180.0}
COLUMNS = (
    "t_s",
    "wind_mps",
    "wind_from_deg",
    "rel",
    "cmd_mps",
    "phase",
    "u_n",
    "u_e",
    "v_n",
    "v_e",
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
)
TOP_WINDOW_S = 3.0


def step_plan(winds, speeds, step_s, hold_s):
    """[(wind speed, wind from deg, rel, commanded speed, phase, duration s, u_n, u_e)]."""
    plan = []
    for spd, frm in winds:
        plan.append((spd, frm, "", 0.0, "windhold", hold_s + 4.0, 0.0, 0.0))
        rels = ("into",) if spd == 0 else tuple(RELATIVE_DEG)
        for rel in rels:
            course = math.radians(frm + RELATIVE_DEG[rel])
            for s in speeds:
                u = (s * math.cos(course), s * math.sin(course))
                plan.append((spd, frm, rel, s, "step", step_s, *u))
                plan.append((spd, frm, rel, s, "stop", hold_s, 0.0, 0.0))
    return plan


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SimVehicle:
    """sim-vehicle with the ArduCopter flavour of missions/arducopter.toml, sped up."""

    def __init__(self, speedup: float, extra: list[str]):
        from groundstation.mission import load_mission
        from groundstation.vehicle_child import vehicle_params

        m = load_mission(HERE.parent / "missions" / "arducopter.toml")
        self.port = free_udp_port()
        cmd = [sys.executable, "-m", "sim_vehicle", "--out", f"127.0.0.1:{self.port}"]
        cmd += ["--clock", "speedup", "--speedup", f"{speedup:g}", "--seed", "1"]
        cmd += ["--streams", "requested", "--boot", "arducopter"]
        for p in [*vehicle_params(m), *extra]:
            cmd += ["--param", p]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.address = f"udpin:127.0.0.1:{self.port}"

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.wait(10)


def set_param(pr: Probe, name: str, value: float) -> None:
    """PARAM_SET until the vehicle echoes the value."""
    for _ in range(10):
        pr.params.pop(name, None)
        pr.m.mav.param_set_send(1, 1, name.encode(), float(value), 9)
        try:
            pr.run_until(lambda: name in pr.params, 2.0, 10.0)
        except TimeoutError:
            continue
        if abs(pr.params[name] - value) < 1e-3:
            return
    raise RuntimeError(f"PARAM_SET {name}={value}: not confirmed")


def fly(address: str, a, plan) -> list[list]:
    pr = Probe(address)
    w0 = time.monotonic()  # sim-vehicle asked for nothing sends only HEARTBEAT: no sim time yet
    pr.run_until(lambda: "HEARTBEAT" in pr.seen and time.monotonic() - w0 > 3.0, 30.0, 120.0)
    for mid, hz in STREAMS_HZ.items():
        pr.command(511, mid, 1e6 / hz, wait_s=2.0)
    pr.command(511, 32, 1e5, wait_s=2.0)  # LOCAL_POSITION_NED at 10 Hz on both

    pr.wait_ekf_and_home(150.0, 400.0)
    for name, value in (("SIM_WIND_TURB", 0.0), ("SIM_WIND_SPD", 0.0), ("SIM_WIND_DIR", 0.0)):
        set_param(pr, name, value)
    for name, value in a.set:
        set_param(pr, name, value)
    for _ in range(10):
        pr.command(176, 1, GUIDED)
        try:
            pr.run_until(lambda: pr.mode == GUIDED, 3.0, 20.0)
            break
        except TimeoutError:
            continue
    for _ in range(30):
        if pr.command(400, 1) == 0:
            break
        pr.run_until(lambda t=pr.t_s: pr.t_s > t + 1.0, 5.0, 20.0)
    pr.command(22, 0, 0, 0, 0, 0, 0, a.alt_m)

    def rel_alt() -> float:
        g = pr.last.get("GLOBAL_POSITION_INT")
        return g.relative_alt / 1e3 if g is not None else 0.0

    pr.run_until(lambda: rel_alt() > a.alt_m - 0.5, 200.0, 400.0)
    rows: list[list] = []
    st = {"row": None, "next_send": 0.0, "u": (0.0, 0.0)}

    def on_msg(msg) -> None:
        if msg.get_type() != "LOCAL_POSITION_NED":
            return
        if pr.t_s >= st["next_send"]:
            pr.velocity(*st["u"])
            st["next_send"] = pr.t_s + 0.1
        att = pr.last.get("ATTITUDE")
        rpy = (att.roll, att.pitch, att.yaw) if att is not None else (math.nan,) * 3
        rows.append([round(msg.time_boot_ms / 1e3, 3), *st["row"], *st["u"], msg.vx, msg.vy, *rpy])

    wind = None
    for spd, frm, rel, s, phase, dur, un, ue in plan:
        if (spd, frm) != wind:
            set_param(pr, "SIM_WIND_DIR", frm)
            set_param(pr, "SIM_WIND_SPD", spd)
            wind = (spd, frm)
        st.update(row=[spd, frm, rel, s, phase], u=(un, ue), next_send=0.0)
        t_end = pr.t_s + dur
        pr.run_until(lambda t=t_end: pr.t_s >= t, dur + 10, 600.0, every=on_msg)
    pr.command(21)
    return rows


def summarise(rows) -> dict[tuple, tuple[float, float]]:
    """{(wind, from, rel, cmd): (top ground speed m/s along the command, rise s)} per step."""
    out: dict[tuple, tuple[float, float]] = {}
    groups: dict[tuple, list] = {}
    order = []
    for r in rows:
        t, spd, frm, rel, s, phase, un, ue, vn, ve = r[:10]
        if phase != "step":
            continue
        key = (float(spd), float(frm), rel, float(s))
        if key not in groups:
            groups[key] = []
            order.append(key)
        groups[key].append((float(t), float(un), float(ue), float(vn), float(ve)))
    for key in order:
        g = groups[key]
        t0, t1 = g[0][0], g[-1][0]
        along = []
        for t, un, ue, vn, ve in g:
            n = math.hypot(un, ue)
            along.append((t, (vn * un + ve * ue) / n))
        tail = [v for t, v in along if t >= t1 - TOP_WINDOW_S]
        top = sum(tail) / len(tail)
        rise = next((t - t0 for t, v in along if v >= 0.9 * top), math.nan)
        out[key] = (top, rise)
    return out


def read_rows(path: Path) -> list[list]:
    with open(path, newline="") as f:
        r = csv.reader(f)
        next(r)
        return [[*row[:3], row[3], row[4], row[5], *row[6:]] for row in r]


def table(sitl: dict, sim: dict) -> str:
    head = (
        "| wind m/s | from deg | step | cmd m/s | SITL top m/s | sim top m/s | sim/SITL "
        "| SITL rise s | sim rise s |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for key in sitl or sim:
        spd, frm, rel, s = key
        a = sitl.get(key, (math.nan, math.nan))
        b = sim.get(key, (math.nan, math.nan))
        ratio = b[0] / a[0] if a[0] and not math.isnan(a[0]) else math.nan
        lines.append(
            f"| {spd:g} | {frm:g} | {rel if spd else 'still'} | {s:g} | {a[0]:.2f} | {b[0]:.2f} "
            f"| {ratio:.3f} | {a[1]:.1f} | {b[1]:.1f} |"
        )
    return head + "\n".join(lines)


def write_rows(path: Path, rows) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)


def parse_pairs(text: str) -> list[tuple[float, float]]:
    out = []
    for item in text.split(","):
        spd, _, frm = item.partition(":")
        out.append((float(spd), float(frm or 0.0)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", choices=("sitl", "sim", "both"), default="both")
    ap.add_argument("--instance", type=int, default=3, help="SITL instance (ports 5760 + 10 N)")
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--winds", default="0:0,4:0,4:120,8:0,8:120", help="SPD:FROM_DEG,...")
    ap.add_argument("--speeds", default="5,10,20", help="commanded speeds, m/s")
    ap.add_argument("--step-s", type=float, default=16.0)
    ap.add_argument("--hold-s", type=float, default=8.0)
    ap.add_argument("--alt-m", type=float, default=70.0)
    ap.add_argument("--set", action="append", default=[], help="NAME=VALUE on both, by PARAM_SET")
    ap.add_argument("--sim-param", action="append", default=[], help="NAME=VALUE, sim-vehicle")
    ap.add_argument("--out", type=Path, default=Path("/tmp/wind_steps"), help="CSV path stem")
    ap.add_argument("--table", type=Path, default=None, help="only print the table of OUT stem")
    a = ap.parse_args(argv)
    try:
        a.set = [(n, float(v)) for n, _, v in (s.partition("=") for s in a.set)]
        winds = parse_pairs(a.winds)
        speeds = [float(x) for x in a.speeds.split(",")]
    except ValueError as e:
        print(f"bad argument: {e}", file=sys.stderr)
        return 2
    if a.table is not None:
        res = {}
        for t in ("sitl", "sim"):
            p = Path(f"{a.table}-{t}.csv")
            res[t] = summarise(read_rows(p)) if p.exists() else {}
        print(table(res["sitl"], res["sim"]))
        return 0
    plan = step_plan(winds, speeds, a.step_s, a.hold_s)
    results = {"sitl": {}, "sim": {}}
    targets = ("sitl", "sim") if a.target == "both" else (a.target,)
    for target in targets:
        w0 = time.monotonic()
        if target == "sitl":
            sitl = Sitl(a.instance, a.speedup, {}, Path(f"/tmp/wind_steps_I{a.instance}"))
            try:
                rows = fly(f"tcp:127.0.0.1:{sitl.port}", a, plan)
            finally:
                sitl.stop()
        else:
            sim = SimVehicle(a.speedup, a.sim_param)
            try:
                rows = fly(sim.address, a, plan)
            finally:
                sim.stop()
        write_rows(Path(f"{a.out}-{target}.csv"), rows)
        results[target] = summarise(rows)
        print(f"{target}: {len(rows)} rows in {time.monotonic() - w0:.0f} s wall", file=sys.stderr)
    print(table(results["sitl"], results["sim"]))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MAVLINK20", "1")
    raise SystemExit(main())
