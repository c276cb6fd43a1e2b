"""Benchmark of the recording's own cost: ``groundstation bench sink [--ticks N] [--json]``.

Feeds the sink synthetic control ticks and telemetry at the paper mission's rates (10 Hz ticks
with an EKF covariance and an MPC predicted path; SIM_STATE and GLOBAL_POSITION_INT at 10 Hz,
GPS at 5 Hz, HEARTBEAT and WIND at 1 Hz) as a lockstep flight does, into a temporary .rrd, and
prints the median and p99 wall time per tick (records included), the flushes' median and p99,
and the amortised cost per tick, to compare with the loop's period (``loop_period_median_ms`` in
summary.json).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HELP = "the recording sink: median and p99 wall time per tick and per flush (synthetic flight)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ticks", type=int, default=3000, help="synthetic control ticks")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic data")


def run(args: argparse.Namespace) -> list[dict]:
    """One row: the per-tick and per-flush figures (ms) of :func:`measure`."""
    return [measure(args.ticks, args.seed)]


def measure(n_ticks: int = 3000, seed: int = 0) -> dict:
    import numpy as np

    from groundstation.flight import ControlOutput, StateEstimate, TickRecord
    from groundstation.link import codec
    from groundstation.mission import load_mission
    from groundstation.telemetry.rerun_sink import RerunSink

    rng = np.random.default_rng(seed)
    m = load_mission(ROOT / "missions" / "paper.toml")
    with tempfile.TemporaryDirectory() as d:
        sink = RerunSink(Path(d) / "bench.rrd", recording_name="bench")
        n_slots = 120
        sink.log_scene(
            nodes_m={"bs": m.scene.bs_m, "bob": m.scene.bob_m, "eve": m.scene.eve_m},
            altitude_m=100.0,
            plan_time_s=np.arange(n_slots) * 0.5,
            plan_position_m=rng.normal(size=(n_slots, 2)) * 100 + 200,
            plan_power_w=np.full(n_slots, 10.0),
            mission_toml="",
            mission=m,
            n_ticks=n_ticks,
            dt_s=0.1,
        )
        ones = np.ones(3)
        position = codec.GlobalPosition(
            t_s=0, lat_deg=0, lon_deg=0, alt_msl_m=0, rel_alt_m=100, v_ned_mps=ones, heading_deg=0
        )
        fix = codec.GpsFix(
            t_s=0,
            fix_type=3,
            lat_deg=0,
            lon_deg=0,
            alt_msl_m=0,
            eph_m=1,
            epv_m=1,
            ground_speed_mps=1,
            course_deg=0,
            satellites=10,
        )
        heartbeat = codec.Heartbeat(
            t_s=0,
            armed=True,
            custom_mode=4,
            base_mode=0,
            system_status=4,
            autopilot=3,
            vehicle_type=2,
        )
        per_tick, flushes = [], []
        t0 = 10.0
        for k in range(n_ticks):
            t = t0 + 0.1 * k
            f0 = sink.flush_count
            w0 = time.perf_counter()
            p = np.array([200.0 + k * 0.1, 100.0, -100.0])
            truth = codec.TrueState(t_s=t, lat_deg=0, lon_deg=0, alt_msl_m=0, v_ned_mps=ones)
            sink.on_record(t, truth, p)
            sink.on_record(t, replace(position, t_s=t), p)
            if k % 2 == 0:
                sink.on_record(t, replace(fix, t_s=t), p)
            if k % 10 == 0:
                sink.on_record(t, replace(heartbeat, t_s=t), None)
                sink.on_record(t, codec.TrueWind(t_s=t, wind_ned_mps=ones), None)
            est = StateEstimate(
                t_s=t,
                p_ne_m=p[:2] + rng.normal(size=2),
                v_ne_mps=np.ones(2),
                drift_ne_mps=np.zeros(2),
                down_m=-100.0,
                covariance=np.eye(10),
            )
            out = ControlOutput(
                v_cmd_ne_mps=np.ones(2), predicted_m=rng.normal(size=(20, 2)), solve_s=1e-3
            )
            sink.on_tick(
                TickRecord(
                    k=k,
                    t_s=t,
                    t_mission_s=t - t0,
                    in_mission=True,
                    ref=np.r_[p[:2], 1.0, 1.0],
                    estimate=est,
                    control=out,
                    v_cmd_ned_mps=np.ones(3),
                    altitude_m=100.0,
                    truth_ned_m=p,
                    truth_v_ned_mps=np.ones(3),
                    wind_ned_mps=np.ones(3),
                    link_received=k * 10,
                    link_sent=k,
                    link_lost=0,
                    wall_s=time.monotonic(),
                )
            )
            dt = time.perf_counter() - w0
            per_tick.append(dt)
            if sink.flush_count != f0:
                flushes.append(dt)
        sink.close()
    a, f = np.array(per_tick) * 1e3, np.array(flushes) * 1e3
    return {
        "ticks": n_ticks,
        "tick_median_ms": float(np.median(a)),
        "tick_p99_ms": float(np.quantile(a, 0.99)),
        "flushes": len(f),
        "flush_median_ms": float(np.median(f)) if len(f) else float("nan"),
        "flush_p99_ms": float(np.quantile(f, 0.99)) if len(f) else float("nan"),
        "amortised_ms_per_tick": float(np.mean(a)),
        "sink_cost_s": sink.cost_s,
    }
