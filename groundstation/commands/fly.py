"""``groundstation fly MISSION``: plan, start (or connect to) the vehicle, fly, record, summarise."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ..adapters import (
    EkfEstimator,
    GpsPassthrough,
    MpcTracker,
    ProportionalTracker,
    ekf_config_for,
    mpc_config_for,
)
from ..control.reference import resample_plan
from ..flight import (
    FlightAborted,
    FlightConfig,
    FlightLog,
    FlightStatus,
    Pacing,
    Session,
    fly_mission,
    land_now,
)
from ..frames import LocalFrame
from ..mission import Mission, MissionError, load_mission
from .common import add_mission_arguments, deferred_interrupt, fail

NAME = "fly"
HELP = "fly a mission end to end over MAVLink (starts sim-vehicle unless --connect is given)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_mission_arguments(p)
    p.add_argument(
        "--log-dir",
        type=Path,
        default=Path("logs"),
        help="where the run directory <mission>-<UTC timestamp>/ is created (default: logs)",
    )
    p.add_argument(
        "--connect",
        metavar="ADDRESS",
        help="fly a vehicle that is already running, e.g. udpin:0.0.0.0:14550 or tcp:127.0.0.1:5760 "
        "(pymavlink address); default: start sim-vehicle as a child process",
    )
    p.add_argument(
        "--clock",
        choices=[c.value for c in Pacing],
        default=None,
        help="lockstep (deterministic, as fast as the machine allows; the default with the "
        "child vehicle), realtime (the default with --connect) or speedup",
    )
    p.add_argument(
        "--speedup",
        type=float,
        default=None,
        metavar="K",
        help="with --clock speedup: simulated seconds per wall second (default 10)",
    )
    p.add_argument(
        "--plan",
        type=Path,
        metavar="PLAN.json",
        help="fly a plan written by `groundstation plan` instead of planning now",
    )
    p.add_argument(
        "--viewer", action="store_true", help="also stream the recording to a Rerun viewer"
    )
    p.add_argument("--quiet", action="store_true", help="print only the summary path and errors")


@dataclass(frozen=True)
class Plan:
    time_s: np.ndarray
    position_m: np.ndarray
    power_w: np.ndarray
    avg_secrecy_bps_hz: float
    method: str


def _plan(mission: Mission, plan_path: Path | None) -> Plan:
    if plan_path is not None:
        try:
            d = json.loads(plan_path.read_text())
            plan = Plan(
                np.asarray(d["time_s"], float),
                np.asarray(d["position_m"], float),
                np.asarray(d["power_w"], float),
                float(d["avg_secrecy_bps_hz"]),
                str(d.get("method", "file")),
            )
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise MissionError(
                f"--plan {str(plan_path)!r}: not a readable PLAN.json ({e})"
            ) from None
        n = round(mission.mission.duration_s / mission.planner.slot_s)
        if (
            plan.position_m.shape != (n, 2)
            or plan.time_s.shape != (n,)
            or plan.power_w.shape != (n,)
        ):
            raise MissionError(
                f"--plan {str(plan_path)!r}: holds {len(plan.time_s)} slots, expected {n} "
                "for this mission (duration_s / slot_s)"
            )
        return plan
    from ..planning import plan as run_planner
    from ..planning import problem_from_mission

    with deferred_interrupt():
        res = run_planner(problem_from_mission(mission))
    return Plan(
        np.asarray(res.time_s),
        np.asarray(res.position_m),
        np.asarray(res.power_w),
        float(res.avg_secrecy_bps_hz),
        f"{res.method}/{res.start}",
    )


def _ref_state(reference, k: int) -> np.ndarray:
    """[p_n, p_e, v_n, v_e] of the reference at tick k (held at the end)."""
    i = min(k, reference.n_samples - 1)
    return np.concatenate([reference.p_m[i], reference.v_mps[i]])


def new_run_dir(log_dir: Path, name: str) -> Path:
    """``log_dir/<name>-<UTC timestamp>``, created exclusively: an existing run is never touched."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    log_dir.mkdir(parents=True, exist_ok=True)
    for i in range(1000):
        d = log_dir / (f"{name}-{stamp}" if i == 0 else f"{name}-{stamp}-{i}")
        try:
            d.mkdir()
            return d
        except FileExistsError:
            continue
    raise FileExistsError(f"{log_dir}: cannot create a fresh run directory for {name}")


def vehicle_params(m: Mission) -> list[str]:
    """Mission sections -> the simulated vehicle's parameters (ArduPilot SITL names)."""
    v, w, s = m.vehicle, m.wind, m.sensors
    return [
        f"SIM_WIND_SPD={w.speed_mps}",
        f"SIM_WIND_DIR={w.from_deg}",
        f"SIM_WIND_TURB={w.turbulence_mps}",
        f"SIM_GPS1_NOISE={s.gps_noise_m}",
        f"SIM_GPS1_HZ={s.gps_rate_hz}",
        f"SIM_GPS1_LAG_MS={round(s.gps_lag_s * 1e3)}",
        f"PSC_VELXY_P={v.velocity_gain_per_s}",
        f"SIM_DRAG_COEF={v.drag_per_s}",
        f"SIM_VEL_MAX={v.command_limit_mps}",
        f"WPNAV_ACCEL={v.accel_max_mps2 * 100:g}",
    ]


def spawn_vehicle(
    m: Mission, frame: LocalFrame, *, port: int, pacing: Pacing, speedup: float, log_path: Path
) -> subprocess.Popen:
    home = frame.to_geodetic(m.scene.start_m[0], m.scene.start_m[1], 0.0)
    cmd = [
        sys.executable,
        "-m",
        "sim_vehicle",
        "--out",
        f"127.0.0.1:{port}",
        "--home",
        f"{home[0]:.9f},{home[1]:.9f},{home[2]:.3f},0",
        "--clock",
        pacing.value,
        "--seed",
        str(m.wind.seed),
        "--exit-with-parent",
    ]
    if pacing is Pacing.SPEEDUP:
        cmd += ["--speedup", f"{speedup:g}"]
    for p in vehicle_params(m):
        cmd += ["--param", p]
    out = open(log_path, "w")  # noqa: SIM115 - handed to the child
    # Its own session: a Ctrl-C in the terminal reaches the ground station, which lands the vehicle.
    return subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=out,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _reap(proc: subprocess.Popen | None) -> int | None:
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    os.replace(tmp, path)


def run(args: argparse.Namespace) -> int:
    from ..link.mavlink_link import LinkError, MavlinkLink
    from ..telemetry.rerun_sink import RerunSink

    say = (lambda _msg: None) if args.quiet else (lambda msg: print(msg, flush=True))
    try:
        mission = load_mission(args.mission, args.set)
        pacing = Pacing(args.clock or ("realtime" if args.connect else "lockstep"))
        if args.speedup is not None and pacing is not Pacing.SPEEDUP:
            raise MissionError(f"--speedup {args.speedup}: only applies with --clock speedup")
        speedup = 1.0 if pacing is Pacing.REALTIME else (args.speedup or 10.0)
        if pacing is Pacing.SPEEDUP and not (0 < speedup <= 1000):
            raise MissionError(f"--speedup {speedup}: expected a factor in (0, 1000]")
        if pacing is Pacing.LOCKSTEP and args.connect:
            say(
                "note: lockstep needs a vehicle that honours SIM_STEP (sim-vehicle --clock lockstep)"
            )
        t_plan = time.monotonic()
        plan = _plan(mission, args.plan)
    except (MissionError, ValueError) as e:
        return fail(e)
    say(
        f"plan: {plan.method}, planned average secrecy {plan.avg_secrecy_bps_hz:.4f} bps/Hz "
        f"({time.monotonic() - t_plan:.2f} s)"
    )

    frame = LocalFrame(
        lat_deg=mission.origin.lat_deg, lon_deg=mission.origin.lon_deg, alt_m=mission.origin.alt_m
    )
    c = mission.control
    reference = resample_plan(plan.time_s, plan.position_m, c.dt_s, interpolation=c.interpolation)
    cfg = FlightConfig(
        pacing=pacing,
        speedup=speedup,
        dt_s=c.dt_s,
        altitude_m=mission.mission.altitude_m,
        climb_mps=mission.vehicle.climb_mps,
        vmax_mps=mission.vehicle.command_limit_mps,
        degraded_hold_s=mission.estimation.degraded_hold_s,
    )
    n_ticks = round(mission.mission.duration_s / c.dt_s)
    if mission.estimation.method == "ekf":
        estimator = EkfEstimator(frame, ekf_config_for(mission))
    else:
        estimator = GpsPassthrough()
    if c.controller == "mpc":
        controller = MpcTracker(
            reference,
            mpc_config_for(mission, deterministic=pacing is Pacing.LOCKSTEP),
            offset_free=c.offset_free,
        )
    else:
        controller = ProportionalTracker(reference, kp_per_s=c.kp_per_s)

    run_dir = new_run_dir(args.log_dir, mission.name)
    try:
        link = MavlinkLink(args.connect or "udpin:127.0.0.1:0")
    except LinkError as e:
        return fail(e)
    proc = None
    if not args.connect:
        proc = spawn_vehicle(
            mission,
            frame,
            port=link.local_port,
            pacing=pacing,
            speedup=speedup,
            log_path=run_dir / "vehicle.log",
        )
    sink = RerunSink(
        run_dir / "recording.rrd",
        recording_name=f"{mission.name} {run_dir.name}",
        viewer=args.viewer,
        say=say if not args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True)),
    )
    sink.log_scene(
        nodes_m={
            "bs": mission.scene.bs_m,
            "bob": mission.scene.bob_m,
            "eve": mission.scene.eve_m,
            "start": mission.scene.start_m,
            "end": mission.scene.end_m,
        },
        altitude_m=mission.mission.altitude_m,
        plan_time_s=plan.time_s,
        plan_position_m=plan.position_m,
        plan_power_w=plan.power_w,
        mission_toml=Path(args.mission).read_text(),
        mission=mission,
        n_ticks=n_ticks,
        dt_s=cfg.dt_s,
        plan_method=plan.method,
        plan_avg_secrecy_bps_hz=plan.avg_secrecy_bps_hz,
    )
    log = FlightLog()
    session = Session(link, cfg, frame, sink, estimator, log)
    status, reason = FlightStatus.COMPLETED, ""
    # Ctrl-C / SIGTERM only set a flag: the loop acts on it at its next step, at a safe point
    # (never half-way through a recording flush), and lands the vehicle. A second one while
    # landing leaves the vehicle to its own failsafe.
    previous = {
        sig: signal.signal(sig, lambda *_: session.request_interrupt())
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    wall0 = time.monotonic()
    land_wall_s = 30.0 if pacing is Pacing.LOCKSTEP else 150.0 / speedup
    try:
        try:
            session.pump(0.0)
            fly_mission(session, controller, lambda k: _ref_state(reference, k), n_ticks, say=say)
        except FlightAborted as e:
            status, reason = e.status, e.reason
            say(f"flight aborted: {reason}")
            if status is FlightStatus.INTERRUPTED:
                say("landing the vehicle (interrupt again to leave it to its failsafe)")
            # A pilot who took the vehicle out of GUIDED keeps it; a lost vehicle lands itself.
            if status in (
                FlightStatus.TIMEOUT,
                FlightStatus.COMMAND_REJECTED,
                FlightStatus.ESTIMATOR_DEGRADED,
                FlightStatus.INTERRUPTED,
            ):
                land_now(session, wall_timeout_s=land_wall_s, say=say)
        except Exception as e:  # a bug of ours: land the vehicle first, then report it
            status, reason = FlightStatus.INTERNAL_ERROR, f"{type(e).__name__}: {e}"
            (run_dir / "error.txt").write_text(traceback.format_exc())
            say(
                f"internal error ({reason}); landing the vehicle. Traceback: {run_dir / 'error.txt'}"
            )
            try:
                land_now(session, wall_timeout_s=land_wall_s, say=say)
            except Exception:  # noqa: BLE001 - already failing; the vehicle's failsafe lands it
                pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        wall_s = time.monotonic() - wall0
        vehicle_rc = _reap(proc)  # before closing the recording: its exit code is recorded
        sink.close(
            link_stats=link.stats,
            status=status.value,
            reason=reason,
            wall_s=wall_s,
            sim_s=session.sim_elapsed_s,
            clock=cfg.pacing.value,
            landed=log.landed,
            disarmed=log.disarmed,
            events=log.events,
            vehicle_exit_code=vehicle_rc,
        )
        link.close()
    summary = _summary(
        mission,
        plan,
        log,
        cfg,
        status=status,
        reason=reason,
        wall_s=wall_s,
        sim_s=session.sim_elapsed_s,
        run_dir=run_dir,
        vehicle_rc=vehicle_rc,
    )
    _write_json_atomic(run_dir / "summary.json", summary)
    say(
        f"{status.value}: tracking RMSE {summary['tracking_rmse_m']:.2f} m, secrecy planned "
        f"{summary['avg_secrecy_planned_bps_hz']:.4f} / flown {summary['avg_secrecy_flown_bps_hz']:.4f} bps/Hz, "
        f"{summary['wall_s']:.1f} s wall ({summary['speedup']:.1f}x)"
    )
    print(run_dir / "summary.json", flush=True)
    if status is FlightStatus.COMPLETED:
        return 0
    return 130 if status is FlightStatus.INTERRUPTED else 1


def _summary(
    m: Mission,
    plan: Plan,
    log: FlightLog,
    cfg: FlightConfig,
    *,
    status,
    reason,
    wall_s,
    sim_s,
    run_dir: Path,
    vehicle_rc,
) -> dict:
    """summary.json: every figure is recomputed FROM THE RECORDING (``replay.flight_metrics``)."""
    from ..telemetry.replay import flight_metrics, load

    figures = flight_metrics(load(run_dir / "recording.rrd"))
    out = {
        "mission": m.name,
        "status": status.value,
        "reason": reason,
        "clock": cfg.pacing.value,
        "duration_s": m.mission.duration_s,
        "wall_s": round(wall_s, 3),
        "sim_s": round(sim_s, 3),
        "speedup": round(sim_s / wall_s, 2) if wall_s > 0 else None,
        "plan_method": plan.method,
        "plan_avg_secrecy_bps_hz": plan.avg_secrecy_bps_hz,
        "landed": log.landed,
        "disarmed": log.disarmed,
        "vehicle_exit_code": vehicle_rc,
        "events": log.events,
        "recording": "recording.rrd",
        "config": m.to_dict(),
    }
    out.update(figures)
    return out
