"""Replanning in flight (flight/replanning.py): the reference splice, and one real lockstep flight
with ``planner.replan = on`` against a sim-vehicle with a 5 s GPS outage during the approach
(the vehicle holds, falls behind its plan, and the replanner must take over)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from groundstation.control.reference import resample_plan
from groundstation.flight import Pacing
from groundstation.flight.replanning import splice_reference
from groundstation.frames import LocalFrame
from groundstation.mission import load_mission
from groundstation.planning import problem_from_mission
from groundstation.planning.evaluate import violations
from groundstation.planning.replan import remainder_problem
from groundstation.vehicle_child import VehicleProcess
from tests.flying import PAPER, ROOT, only_run
from tools.replan_sweep import free_udp_port

TAKEOFF_S = 26.9  # boot to mission start in lockstep (measured)

TOL = 1e-6


@pytest.mark.parametrize("interpolation", ["linear", "pchip"])
def test_splice_keeps_the_past_and_resamples_the_remainder(interpolation):
    h, dt = 0.5, 0.1
    t = h * np.arange(20)
    q = np.column_stack([10.0 * t, np.zeros_like(t)])  # 10 m/s north
    ref = resample_plan(t, q, dt, interpolation=interpolation)
    new = np.column_stack([10.0 * t[8:] - 5.0, 2.0 * np.ones(12)])  # 5 m behind, 2 m east
    out = splice_reference(
        ref,
        tick=40,
        slot_s=h,
        from_slot=8,
        position_m=new,
        initial_velocity_ne_mps=np.array([10.0, 0.0]),
        interpolation=interpolation,
    )
    assert out.n_samples == ref.n_samples
    assert np.array_equal(out.p_m[:40], ref.p_m[:40])
    assert np.allclose(out.p_m[40], new[0], atol=1e-9)  # the splice sample IS the state
    assert np.allclose(out.p_m[40::5][: len(new)], new, atol=1e-9)  # and every slot point
    assert np.allclose(out.v_mps[39], [10.0, 0.0], atol=1e-6)  # carried in at v_0


def test_fly_with_replanning_through_a_gps_outage(tmp_path):
    # an outage while flying to the hover point (mission start at 26.9 s of sim time, measured)
    # with a plan at 8 m/s^2 arriving at rest, where replans won 0.01-0.04 bps/Hz (docs/planning.md)
    seed, t_out = 3, 6.0
    sets = [
        f"wind.seed={seed}",
        "planner.replan=on",
        "estimation.degraded_hold_s=10",
        "planner.accel_max_mps2=8",
        "planner.end_at_rest=true",
    ]
    m = load_mission(PAPER, sets)
    o = m.origin
    frame = LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    port = free_udp_port()
    vehicle = VehicleProcess(
        m, frame, port=port, pacing=Pacing.LOCKSTEP, speedup=1.0, log_path=tmp_path / "vehicle.log"
    )
    vehicle.cmd += ["--param", f"SIM_GPS1_OUT_T={TAKEOFF_S + t_out}", "--param", "SIM_GPS1_OUT_S=5"]
    logs = tmp_path / "logs"
    cmd = [
        sys.executable,
        "-m",
        "groundstation",
        "fly",
        str(PAPER),
        "--connect",
        f"udpin:127.0.0.1:{port}",
        "--clock",
        "lockstep",
        "--log-dir",
        str(logs),
        "--quiet",
    ]
    for s in sets:
        cmd += ["--set", s]
    with vehicle:
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=400)
    run = only_run(logs, r.stdout + r.stderr)
    s = json.loads((run / "summary.json").read_text())
    assert r.returncode == 0 and s["status"] == "completed", (s["reason"], r.stderr[-2000:])
    assert any("holding" in e for e in s["events"])  # the outage did make it hold
    assert s["replans_applied"] >= 1, s["events"]
    flown = json.loads((run / "flown_plan.json").read_text())
    q, p = np.array(flown["position_m"]), np.array(flown["power_w"])
    problem = problem_from_mission(m)
    # the whole mission: end point, power >= 0, causality, budget over all slots
    v = violations(problem, q, p)
    for key in ("end_m", "budget_w", "nonneg_w", "peak_w", "causality_bps_hz", "start_m"):
        assert v[key] <= TOL, (key, v[key])
    # every applied remainder meets its own problem (from its state, with its bound) exactly
    applied = [x for x in flown["replans"] if x["accepted"]]
    assert len(applied) == s["replans_applied"]
    from dataclasses import replace

    for i, x in enumerate(applied):
        k = x["from_slot"]
        end = applied[i + 1]["from_slot"] if i + 1 < len(applied) else len(q)
        rem = remainder_problem(
            problem,
            k,
            np.array(x["start_m"]),
            np.array(x["initial_velocity_ne_mps"]),
            float(np.sum(p[:k])),
        )
        rem = replace(rem, accel_max_mps2=x["accel_max_mps2"])
        # what was flown of it: slots k..end-1 (a later replan took over from there)
        assert np.array_equal(q[k], np.array(x["start_m"]))
        if end == len(q):
            assert max(violations(rem, q[k:], p[k:]).values()) <= TOL
    # the recording carries the plan actually flown: replay's flown secrecy uses its power
    from groundstation.telemetry.replay import load

    slots = load(run / "recording.rrd").static["plan/slots"]
    assert np.array_equal(np.asarray(slots["power_w"], float), p)
    assert np.array_equal(np.column_stack([slots["north_m"], slots["east_m"]]), q)
    assert s["avg_secrecy_flown_bps_hz"] > 0
