"""The loss x latency table of docs/links.md: fly missions/paper.toml through sim-vehicle's
impaired link (mission section [link] -> SIM_LINK_*) for every combination and clock, and
tabulate completed?, tracking RMSE, flown secrecy, EKF RMSE and setpoints lost.

    .venv/bin/python tools/link_table.py                       # lockstep and realtime, 2 at a time
    .venv/bin/python tools/link_table.py --clock lockstep --jobs 1
    .venv/bin/python tools/link_table.py --clock realtime --loss 20 --latency 100

Each flight writes its own run directory under --log-dir; the table is printed (markdown) and
written with the raw rows to --out (JSON). "setpoints lost" = the ground station's control
ticks (one setpoint each, sent in copies over a lossy link) minus the distinct setpoints the
vehicle received (its log's last "link:" line).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK_RE = re.compile(
    r"link: setpoints received (\d+); lockstep steps executed (\d+), repeats re-ACKed (\d+)"
)


def fly(clock: str, loss: float, latency: float, log_dir: Path, extra: list[str]) -> dict:
    run_root = log_dir / f"{clock}-loss{loss:g}-lat{latency:g}"
    run_root.mkdir(parents=True, exist_ok=True)
    cmd = [
        sys.executable,
        "-m",
        "groundstation",
        "fly",
        str(ROOT / "missions" / "paper.toml"),
        "--log-dir",
        str(run_root),
        "--clock",
        clock,
        "--quiet",
        "--set",
        f"link.loss_pct={loss:g}",
        "--set",
        f"link.latency_ms={latency:g}",
        *extra,
    ]
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    runs = sorted(p for p in run_root.iterdir() if p.is_dir())
    row = {
        "clock": clock,
        "loss_pct": loss,
        "latency_ms": latency,
        "exit": r.returncode,
        "command_wall_s": round(time.monotonic() - t0, 1),
    }
    if not runs or not (runs[-1] / "summary.json").exists():
        row["error"] = (r.stdout + r.stderr)[-500:]
        return row
    s = json.loads((runs[-1] / "summary.json").read_text())
    log = (runs[-1] / "vehicle.log").read_text(errors="replace")
    m = LINK_RE.findall(log)
    received = int(m[-1][0]) if m else None
    row.update(
        run_dir=str(runs[-1]),
        status=s["status"],
        reason=s.get("reason", ""),
        landed=s.get("landed"),
        disarmed=s.get("disarmed"),
        tracking_rmse_m=s.get("tracking_rmse_m"),
        flown_bps_hz=s.get("avg_secrecy_flown_bps_hz"),
        planned_bps_hz=s.get("avg_secrecy_planned_bps_hz"),
        ekf_rmse_m=s.get("ekf_rmse_m"),
        setpoints_sent=s.get("setpoints_sent"),
        setpoints_received=received,
        vehicle_steps=int(m[-1][1]) if m else None,
        vehicle_repeats=int(m[-1][2]) if m else None,
        lockstep=s.get("lockstep"),
        wall_s=s.get("wall_s"),
        holds=sum("holding" in e for e in s.get("events", [])),
    )
    return row


def _f(x, fmt: str) -> str:
    return "-" if x is None or x != x else format(x, fmt)


def table(rows: list[dict]) -> str:
    clean = {
        r["clock"]: r.get("flown_bps_hz") for r in rows if r["loss_pct"] == 0 == r["latency_ms"]
    }
    out = [
        "| clock | loss % | latency ms | completed? | tracking RMSE (m) | flown secrecy (bps/Hz) "
        "| of clean | EKF RMSE (m) | setpoints lost | holds | flight wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "status" not in r:
            out.append(
                f"| {r['clock']} | {r['loss_pct']:g} | {r['latency_ms']:g} | no summary "
                "| - | - | - | - | - | - | - |"
            )
            continue
        done = r["status"] == "completed" and r["landed"] and r["disarmed"]
        ok = "yes" if done else f"no ({r['status']})"
        ref = clean.get(r["clock"])
        rel = (
            "-"
            if not ref or r["flown_bps_hz"] is None
            else f"{100 * r['flown_bps_hz'] / ref:.2f} %"
        )
        sent, got = r["setpoints_sent"], r["setpoints_received"]
        lost = (
            "-"
            if got is None or not sent
            else f"{sent - got} of {sent} ({100 * (sent - got) / sent:.1f} %)"
        )
        out.append(
            f"| {r['clock']} | {r['loss_pct']:g} | {r['latency_ms']:g} | {ok} "
            f"| {_f(r['tracking_rmse_m'], '.2f')} | {_f(r['flown_bps_hz'], '.4f')} | {rel} "
            f"| {_f(r['ekf_rmse_m'], '.2f')} | {lost} | {r['holds']} | {_f(r['wall_s'], '.1f')} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--clock",
        nargs="+",
        default=["lockstep", "realtime"],
        choices=["lockstep", "realtime", "speedup"],
    )
    ap.add_argument("--loss", nargs="+", type=float, default=[0, 5, 20, 40])
    ap.add_argument("--latency", nargs="+", type=float, default=[0, 100, 300])
    ap.add_argument("--jobs", type=int, default=2, help="flights at once (default 2)")
    ap.add_argument("--log-dir", type=Path, default=ROOT / "logs" / "link_table")
    ap.add_argument("--out", type=Path, default=None, help="JSON of the rows (default: in log-dir)")
    ap.add_argument("--set", action="append", default=[], help="more mission overrides")
    ap.add_argument("--speedup", type=float, default=None, help="with --clock speedup")
    ap.add_argument("--table", type=Path, default=None, help="only print the table of this JSON")
    a = ap.parse_args(argv)
    if a.table is not None:
        print(table(json.loads(a.table.read_text())))
        return 0
    extra = [x for s in a.set for x in ("--set", s)]
    if a.speedup is not None:
        extra += ["--speedup", f"{a.speedup:g}"]
    combos = [(c, lo, la) for c in a.clock for lo in a.loss for la in a.latency]
    with ThreadPoolExecutor(max_workers=max(1, a.jobs)) as pool:
        rows = list(pool.map(lambda x: fly(*x, a.log_dir, extra), combos))
    out = a.out or a.log_dir / "link_table.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print(table(rows))
    print(f"rows: {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
