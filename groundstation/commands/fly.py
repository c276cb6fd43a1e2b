"""``groundstation fly MISSION``: plan, start (or connect to) the vehicle, fly, record, summarise.

Only what the parser needs is imported at the top (``fly --help`` answers without numpy); each
step imports its parts when it runs, so the planning starts within about 0.3 s of launch
(``groundstation bench cli``)."""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from .. import cpu_latency
from ..interrupts import deferred_interrupt
from ..mission import Mission, MissionError, load_mission
from .common import add_mission_arguments, fail
from .signing import add_signing_arguments, child_key_file, link_facts, signing_key

if TYPE_CHECKING:
    import numpy as np

    from ..flight import FlightConfig, FlightLog

PACING_NAMES = ("lockstep", "realtime", "speedup")  # flight.Pacing's values (tests/test_cli.py)
VEHICLE_STARTS = ("subprocess", "fork")  # vehicle_child.VEHICLE_STARTERS' keys (tests/test_cli.py)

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
        choices=PACING_NAMES,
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
    p.add_argument(
        "--cpu-latency-hold",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="in lockstep, hold a 0 us CPU wake-up latency request (Linux PM QoS, "
        "/dev/cpu_dma_latency; needs write permission) while flying: idle cores answer the "
        "other process's datagram at once (default: on; the summary's cpu_latency_hold says "
        "what happened)",
    )
    p.add_argument("--quiet", action="store_true", help="print only the summary path and errors")
    p.add_argument(
        "--vehicle-start",
        choices=VEHICLE_STARTS,
        default="subprocess",
        help="how the child sim-vehicle starts: subprocess (default: a new interpreter) or fork "
        "(forked from this process, for one that has imported the vehicle program: a sweep's)",
    )
    add_signing_arguments(p)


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
            import numpy as np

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
        _check_plan_within_limits(mission, plan, plan_path)
        return plan
    import numpy as np

    from ..planning import plan as run_planner
    from ..planning import problem_from_mission

    with deferred_interrupt():
        res = run_planner(problem_from_mission(mission), clock=time.perf_counter)
    return Plan(
        np.asarray(res.time_s),
        np.asarray(res.position_m),
        np.asarray(res.power_w),
        float(res.avg_secrecy_bps_hz),
        f"{res.method}/{res.start}",
    )


def _check_plan_within_limits(mission: Mission, plan: Plan, plan_path: Path) -> None:
    """A plan file flies only within the mission's own limits (speed, the planner's acceleration
    model and bound from rest, end points, power): the MPC, the reference and the vehicle checks
    all use the mission's numbers. Checked on the plan itself, not on the labels it carries."""
    from ..planning import problem_from_mission
    from ..planning.evaluate import violations
    from ..planning.planner import FEASIBILITY_TOL

    worst = {
        k: v
        for k, v in violations(problem_from_mission(mission), plan.position_m, plan.power_w).items()
        if v > FEASIBILITY_TOL
    }
    if worst:
        pl = mission.planner
        what = ", ".join(f"{k} by {v:.3g}" for k, v in worst.items())
        hint = (
            " (a plan of the paper's problem: --set planner.accel_max_mps2=inf)"
            if "force_mps2" in worst
            else ""
        )
        raise MissionError(
            f"--plan {str(plan_path)!r}: violates this mission's limits ({what}) with "
            f"planner.model = {pl.model!r}, planner.accel_max_mps2 = {pl.accel_max_mps2:g}, "
            f"planner.end_at_rest = {str(pl.end_at_rest).lower()}; expected a plan within them"
            f"{hint}"
        )


def _ref_state(reference, k: int):
    """[p_n, p_e, v_n, v_e] of the reference at tick k (held at the end)."""
    import numpy as np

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


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    os.replace(tmp, path)


def _pacing(args, say) -> tuple[str, float]:
    """The clock's name (a ``flight.Pacing`` value) and speed-up, checked before planning."""
    pacing = args.clock or ("realtime" if args.connect else "lockstep")
    if args.speedup is not None and pacing != "speedup":
        raise MissionError(f"--speedup {args.speedup}: only applies with --clock speedup")
    speedup = 1.0 if pacing == "realtime" else (args.speedup or 10.0)
    if pacing == "speedup" and not (0 < speedup <= 1000):
        raise MissionError(f"--speedup {speedup}: expected a factor in (0, 1000]")
    if pacing == "lockstep" and args.connect:
        say("note: lockstep needs a vehicle that honours SIM_STEP (sim-vehicle --clock lockstep)")
    return pacing, speedup


def _log_scene(sink, mission: Mission, plan: Plan, args, n_ticks: int) -> None:
    sc = mission.scene
    sink.log_scene(
        nodes_m={"bs": sc.bs_m, "bob": sc.bob_m, "eve": sc.eve_m, "start": sc.start_m,
                 "end": sc.end_m},
        altitude_m=mission.mission.altitude_m,
        plan_time_s=plan.time_s,
        plan_position_m=plan.position_m,
        plan_power_w=plan.power_w,
        mission_toml=Path(args.mission).read_text(),
        mission=mission,
        n_ticks=n_ticks,
        dt_s=mission.control.dt_s,
        plan_method=plan.method,
        plan_avg_secrecy_bps_hz=plan.avg_secrecy_bps_hz,
    )  # fmt: skip


def _start_child(
    boot: contextlib.ExitStack,
    args,
    mission: Mission,
    pacing: str,
    speedup: float,
    key: bytes | None,
):
    """The child vehicle, started before the plan is computed (it boots meanwhile and waits at
    t = 0 for its first SIM_STEP; in real time it idles on the ground): its run directory, its
    UDP port (a socket the link adopts later, so none of its messages is lost) and its key
    file. ``boot`` undoes all of it, the run directory included, unless the flight starts."""
    from ..frames import LocalFrame
    from ..link.udp import reserve_udp_port
    from ..vehicle_child import VEHICLE_STARTERS, VehicleProcess

    run_dir = new_run_dir(args.log_dir, mission.name)
    flying = [False]  # set once the flight owns the run directory
    boot.callback(lambda: flying[0] or shutil.rmtree(run_dir, ignore_errors=True))
    sock = reserve_udp_port()
    boot.callback(sock.close)
    key_file, remove_key_file = child_key_file(args, key)
    boot.callback(remove_key_file)  # once the child has exited (unwound after it)
    o = mission.origin
    frame = LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    vehicle = VehicleProcess(mission, frame, port=sock.getsockname()[1], pacing=pacing,
                             speedup=speedup, log_path=run_dir / "vehicle.log",
                             signing_key_file=key_file,
                             starter=VEHICLE_STARTERS[args.vehicle_start])  # fmt: skip
    boot.push(vehicle)  # reaped on exit: registered before it starts, so no start goes unreaped
    vehicle.start()
    return run_dir, sock, vehicle, flying


def run(args: argparse.Namespace) -> int:
    say = (lambda _msg: None) if args.quiet else (lambda msg: print(msg, flush=True))
    try:
        key = signing_key(args)
        mission = load_mission(args.mission, args.set)
        pacing, speedup = _pacing(args, say)
    except (MissionError, ValueError) as e:
        return fail(e)
    # Held from the child's start to the recording's close, so that nothing that stops fly (a
    # plan refused, a core's check, Ctrl-C at any point) leaves the child unreaped. ``stack``
    # unwinds first: link closed, child reaped, its key file and socket closed, its run directory
    # removed unless the flight started; then ``recording``: the recording closed (once there is
    # one) with the child's exit code and the flight's outcome (replay reproduces every key of
    # summary.json from it).
    with contextlib.ExitStack() as recording, contextlib.ExitStack() as stack:
        child = None if args.connect else _start_child(stack, args, mission, pacing, speedup, key)
        try:
            t_plan = time.monotonic()
            plan = _plan(mission, args.plan)
        except (MissionError, ValueError) as e:
            return fail(e)
        say(f"plan: {plan.method}, planned average secrecy {plan.avg_secrecy_bps_hz:.4f} bps/Hz "
            f"({time.monotonic() - t_plan:.2f} s)")  # fmt: skip

        # the flight's parts, imported once the plan is there (the planning starts without them)
        from ..control.reference import resample_plan
        from ..flight import FlightLog, FlightStatus, Pacing, Session
        from ..frames import LocalFrame
        from ..link.mavlink_link import LinkError, MavlinkLink
        from ..wiring import (
            CONTROLLERS,
            ESTIMATORS,
            SINKS,
            Outcome,
            flight_config,
            fly_session,
            replanner_for,
        )

        pacing = Pacing(pacing)
        o = mission.origin
        frame = LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
        c = mission.control
        reference = resample_plan(plan.time_s, plan.position_m, c.dt_s,
                                  interpolation=c.interpolation)  # fmt: skip
        cfg = flight_config(mission, pacing, speedup, remote=bool(args.connect))
        n_ticks = round(mission.mission.duration_s / c.dt_s)
        try:  # a mission the loader accepts but a core's own checks refuse: still one line
            estimator = ESTIMATORS[mission.estimation.method](mission, frame)
            controller = CONTROLLERS[c.controller](mission, reference, pacing)
        except ValueError as e:
            return fail(e)

        if child is None:
            run_dir, vehicle = new_run_dir(args.log_dir, mission.name), None
            address, sock = args.connect, None
        else:
            run_dir, sock, vehicle, flying = child
            address = f"udpin:127.0.0.1:{sock.getsockname()[1]}"
        try:
            link = MavlinkLink(address, signing_key=key, udp_socket=sock,
                               timestamp_file=args.signing_timestamp_file)  # fmt: skip
        except (LinkError, ValueError) as e:
            return fail(e)
        stack.callback(link.close)  # before the child is reaped (unwound first)
        if child is not None:
            flying[0] = True  # the run directory is the flight's from now on

        sink_say = say if not args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
        sink = SINKS["rerun"](run_dir / "recording.rrd", f"{mission.name} {run_dir.name}",
                              viewer=args.viewer, say=sink_say)  # fmt: skip
        log = FlightLog()
        session = Session(link, cfg, frame, sink, estimator, log, clock=time.monotonic)
        out = Outcome(FlightStatus.INTERNAL_ERROR, "the flight loop did not return", 0.0)
        replanner = None

        def vehicle_rc():
            return None if vehicle is None else vehicle.exit_code

        latency_hold = cpu_latency.OFF  # what the hold did (set when the flight starts)
        recording.callback(lambda: sink.close(
            link_stats=link.stats, status=out.status.value, reason=out.reason, wall_s=out.wall_s,
            sim_s=session.sim_elapsed_s,
            flight=_flight_facts(log, cfg, vehicle_rc(), replanner, link.stats,
                                 latency_hold)))  # fmt: skip
        _log_scene(sink, mission, plan, args, n_ticks)
        replanner = replanner_for(mission, plan, controller, session, pacing)
        # The imports and the set-up leave ~1e5 long-lived objects that every full collection
        # would walk again: 0.2 s of a lockstep flight's ground station went to the collector
        # (0.16 s in gen-2), 0.06 s with them collected once and frozen out of its sight
        # (docs/performance.md). No number of the flight changes.
        gc.collect()
        gc.freeze()
        # released when ``stack`` unwinds (or the process exits): docs/performance.md
        latency_hold = stack.enter_context(
            cpu_latency.hold(args.cpu_latency_hold and pacing is Pacing.LOCKSTEP)
        )
        if latency_hold.startswith("unavailable"):
            say(f"CPU wake-up latency request {latency_hold} (lockstep runs slower without it; "
                "--no-cpu-latency-hold silences this)")  # fmt: skip
        # the controller's reference: a replan splices a new one in (flight.replanning)
        out = fly_session(session, controller, lambda k: _ref_state(controller.reference, k),
                          n_ticks, run_dir=run_dir, say=say, replanner=replanner)  # fmt: skip
    if replanner is not None:
        _write_json_atomic(run_dir / "flown_plan.json", _flown_plan(plan, replanner))
    summary = _summary(mission, plan, log, cfg, status=out.status, reason=out.reason,
                       wall_s=out.wall_s, sim_s=session.sim_elapsed_s, run_dir=run_dir,
                       vehicle_rc=vehicle_rc(), replanner=replanner,
                       link_stats=link.stats, latency_hold=latency_hold)  # fmt: skip
    _write_json_atomic(run_dir / "summary.json", summary)
    say(
        f"{out.status.value}: tracking RMSE {summary['tracking_rmse_m']:.2f} m, secrecy planned "
        f"{summary['avg_secrecy_planned_bps_hz']:.4f} / flown "
        f"{summary['avg_secrecy_flown_bps_hz']:.4f} bps/Hz, "
        f"{summary['wall_s']:.1f} s wall ({summary['speedup']:.1f}x)"
    )
    print(run_dir / "summary.json", flush=True)
    return out.status.exit_code


def _flight_facts(
    log: FlightLog,
    cfg: FlightConfig,
    vehicle_rc,
    replanner=None,
    link_stats=None,
    latency_hold: str = "off",
) -> dict:
    """The keys of summary.json that only the loop knows; recorded at close (replay reads them).
    With replanning also the replans (the recording's ``plan/slots`` is the spliced plan, so the
    flown secrecy already uses the power actually flown)."""
    replans = {} if replanner is None else {
        "replans_requested": len(replanner.results),
        "replans_applied": len(replanner.applied),
        "flown_plan": "flown_plan.json",
    }  # fmt: skip
    return {
        **replans,
        **link_facts(link_stats),  # signing and dropped-telemetry counts (commands/signing.py)
        "clock": cfg.pacing.value,
        "cpu_latency_hold": latency_hold,  # cpu_latency.hold: "held", "off" or "unavailable: .."
        "landed": log.landed,
        "disarmed": log.disarmed,
        "vehicle_exit_code": vehicle_rc,
        "events": log.events,
        "ready_s": None if log.ready_s is None else round(log.ready_s, 3),
        "streams": log.streams,
        "vehicle_limits": log.vehicle_limits,
        "lockstep": {"steps": log.lockstep_steps, "step_retries": log.lockstep_retries},
    }


def _flown_plan(plan: Plan, replanner) -> dict:
    """flown_plan.json: the plan actually flown (the mission's plan with every applied replan
    spliced in) and each replan's outcome."""
    return {
        "time_s": plan.time_s.tolist(),
        "position_m": replanner.position_m.tolist(),
        "power_w": replanner.power_w.tolist(),
        "replans": [
            {
                "from_slot": r.from_slot,
                "accepted": r.accepted,
                "reason": r.reason,
                "old_bps_hz": r.old_bps_hz,
                "new_bps_hz": r.new_bps_hz,
                "solve_s": r.solve_s,
                # the remainder's own problem: from this state, with this bound
                "start_m": [float(x) for x in r.position_m[0]],
                "initial_velocity_ne_mps": list(r.initial_velocity_ne_mps),
                "accel_max_mps2": r.accel_max_mps2,
            }
            for r in replanner.results
        ],
    }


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
    replanner=None,
    link_stats=None,
    latency_hold: str = "off",
) -> dict:
    """summary.json: every figure is recomputed FROM THE RECORDING (``replay.flight_metrics``)."""
    from ..telemetry.replay import flight_metrics, load

    figures = flight_metrics(load(run_dir / "recording.rrd"))
    out = {
        "mission": m.name,
        "status": status.value,
        "reason": reason,
        "duration_s": m.mission.duration_s,
        "wall_s": round(wall_s, 3),
        "sim_s": round(sim_s, 3),
        "speedup": round(sim_s / wall_s, 2) if wall_s > 0 else None,
        "plan_method": plan.method,
        "plan_avg_secrecy_bps_hz": plan.avg_secrecy_bps_hz,
        **_flight_facts(log, cfg, vehicle_rc, replanner, link_stats, latency_hold),
        "recording": "recording.rrd",
        "config": m.to_dict(),
    }
    out.update(figures)
    return out
