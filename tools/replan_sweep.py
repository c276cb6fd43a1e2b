"""Flown secrecy with and without replanning in flight, over seeds, with gusts and one 5 s GPS
outage (docs/planning.md, "Replanning in flight").

Per seed: one plan (``groundstation plan``, shared by both flights), then two lockstep flights of
the same mission, ``planner.replan = off`` and ``on``, against a ``sim-vehicle`` this script
starts itself (``fly --connect``) with the mission's parameters plus random gusts
(SIM_GUST_RATE/_AMP/_DUR) and one scheduled GPS outage (SIM_GPS1_OUT_T/_OUT_S) at a mission time
drawn per seed. Two flights at a time at most. The flown secrecy is that of the plan actually
flown: ``avg_secrecy_flown_bps_hz`` (the recording carries the spliced plan).

    .venv/bin/python tools/replan_sweep.py --seeds 20 --out-dir /tmp/replan_sweep --json out.json
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from groundstation.flight import Pacing
from groundstation.frames import LocalFrame
from groundstation.mission import load_mission
from groundstation.vehicle_child import VehicleProcess

ROOT = Path(__file__).resolve().parents[1]
GUSTS = ("SIM_GUST_RATE=0.1", "SIM_GUST_AMP=6", "SIM_GUST_DUR=3")
OUTAGE_S = 5.0
TAKEOFF_S = 23.0  # boot to mission start in lockstep (measured: mission_start_sim_s 22.6-23.0 s)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly_one(
    mission: Path,
    plan: Path,
    seed: int,
    replan: bool,
    out: Path,
    extra: list[str],
    outage_range: tuple[float, float] = (3.0, 50.0),
):
    sets = [f"wind.seed={seed}", f"planner.replan={'on' if replan else 'off'}", *extra]
    m = load_mission(mission, sets)
    t_out = float(np.random.default_rng(seed).uniform(*outage_range))  # mission time of the outage
    o = m.origin
    frame = LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    log_dir = out / f"seed{seed}-{'on' if replan else 'off'}"
    log_dir.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    vehicle = VehicleProcess(
        m, frame, port=port, pacing=Pacing.LOCKSTEP, speedup=1.0, log_path=log_dir / "vehicle.log"
    )
    for p in (*GUSTS, f"SIM_GPS1_OUT_T={TAKEOFF_S + t_out:.3f}", f"SIM_GPS1_OUT_S={OUTAGE_S}"):
        vehicle.cmd += ["--param", p]
    cmd = [
        sys.executable,
        "-m",
        "groundstation",
        "fly",
        str(mission),
        "--plan",
        str(plan),
        "--connect",
        f"udpin:127.0.0.1:{port}",
        "--clock",
        "lockstep",
        "--log-dir",
        str(log_dir),
        "--quiet",
    ]
    for s in sets:
        cmd += ["--set", s]
    with vehicle:
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    runs = [d for d in log_dir.iterdir() if d.is_dir()]
    if len(runs) != 1 or not (runs[0] / "summary.json").exists():
        raise RuntimeError(f"seed {seed} replan={replan}: no summary\n{r.stdout}\n{r.stderr}")
    s = json.loads((runs[0] / "summary.json").read_text())
    flown = s["avg_secrecy_flown_bps_hz"]
    return {
        "seed": seed,
        "replan": replan,
        "outage_mission_s": round(t_out, 2),
        "status": s["status"],
        "flown_bps_hz": flown,
        "planned_bps_hz": s["avg_secrecy_planned_bps_hz"],
        "tracking_rmse_m": s["tracking_rmse_m"],
        "mission_start_sim_s": s["mission_start_sim_s"],
        "replans_applied": s.get("replans_applied", 0),
        "replans_requested": s.get("replans_requested", 0),
        "wall_s": s["wall_s"],
        "run_dir": str(runs[0]),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "paper.toml")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--out-dir", type=Path, default=Path("/tmp/replan_sweep"))
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], help="extra mission overrides")
    ap.add_argument(
        "--outage-range",
        type=float,
        nargs=2,
        default=(3.0, 50.0),
        help="mission times (s) the outage start is drawn from, uniformly per seed",
    )
    args = ap.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    plan = args.out_dir / "plan.json"
    if not plan.exists():
        cmd = [sys.executable, "-m", "groundstation", "plan", str(args.mission), "--out", str(plan)]
        for s in args.set:
            cmd += ["--set", s]
        subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True)
    jobs = [
        (seed, rp)
        for seed in range(args.first_seed, args.first_seed + args.seeds)
        for rp in (False, True)
    ]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(
            pool.map(
                lambda j: fly_one(
                    args.mission, plan, j[0], j[1], args.out_dir, args.set, tuple(args.outage_range)
                ),
                jobs,
            )
        )
    by = {(r["seed"], r["replan"]): r for r in rows}
    print(
        "| seed | outage at (s) | flown off | flown on | on - off | RMSE off (m) | RMSE on (m) "
        "| replans applied/requested |"
    )
    print("|---|---|---|---|---|---|---|---|")
    diffs = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        a, b = by[(seed, False)], by[(seed, True)]
        d = b["flown_bps_hz"] - a["flown_bps_hz"]
        diffs.append(d)
        print(
            f"| {seed} | {a['outage_mission_s']:.1f} | {a['flown_bps_hz']:.4f} | "
            f"{b['flown_bps_hz']:.4f} | {d:+.4f} | {a['tracking_rmse_m']:.2f} | "
            f"{b['tracking_rmse_m']:.2f} | {b['replans_applied']}/{b['replans_requested']} |"
            + ("" if a["status"] == b["status"] == "completed" else f" {a['status']}/{b['status']}")
        )
    off = np.array(
        [
            by[(s, False)]["flown_bps_hz"]
            for s in range(args.first_seed, args.first_seed + args.seeds)
        ]
    )
    on = np.array(
        [
            by[(s, True)]["flown_bps_hz"]
            for s in range(args.first_seed, args.first_seed + args.seeds)
        ]
    )
    print(f"| mean | | {off.mean():.4f} | {on.mean():.4f} | {np.mean(diffs):+.4f} | | | |")
    print(
        f"worst seed difference {min(diffs):+.4f}, best {max(diffs):+.4f}; "
        f"on >= off in {sum(d >= -1e-9 for d in diffs)}/{len(diffs)} seeds"
    )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
