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
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .. import cpu_latency
from ..interrupts import deferred_interrupt
from ..mission import Mission, MissionError, load_mission
from .common import add_mission_arguments, fail
from .signing import add_signing_arguments, child_key_file, link_facts, signing_key

if TYPE_CHECKING:
    import numpy as np

    from ..wiring import Flight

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
        "--plan-cache",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="reuse the plan of an identical planning problem planned before, and keep this "
        "one (default: on; $GROUNDSTATION_PLAN_CACHE, default ~/.cache/groundstation/plans)",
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

    @classmethod
    def from_dict(cls, d: dict, *, method: str = "file") -> Plan:
        """From a PLAN.json's fields (``PlanResult.to_dict``; a plan cache entry is one): KeyError,
        TypeError or ValueError when one is missing or not numbers."""
        import numpy as np

        return cls(
            np.asarray(d["time_s"], float),
            np.asarray(d["position_m"], float),
            np.asarray(d["power_w"], float),
            float(d["avg_secrecy_bps_hz"]),
            str(d.get("method", method)),
        )


def _plan(mission: Mission, plan_path: Path | None, use_cache: bool, say) -> Plan:
    """The plan file's, the plan cache's or one computed now; says which (and how long the
    planning took)."""
    t_plan = time.monotonic()
    plan, cached_solve_s = _read_or_compute_plan(mission, plan_path, use_cache)
    took = f"{time.monotonic() - t_plan:.2f} s"
    if cached_solve_s is not None:
        took += f", from the plan cache: planned before in {cached_solve_s:.2f} s"
    say(
        f"plan: {plan.method}, planned average secrecy {plan.avg_secrecy_bps_hz:.4f} bps/Hz ({took})"
    )
    return plan


def _read_or_compute_plan(
    mission: Mission, plan_path: Path | None, use_cache: bool
) -> tuple[Plan, float | None]:
    """(the plan, its original solve time when it came from the plan cache, else None)."""
    if plan_path is not None:
        return _read_plan_file(mission, plan_path), None

    from .. import plan_cache

    with deferred_interrupt():  # the planner's imports (scipy, casadi) and its solves
        from ..planning import plan as run_planner
        from ..planning import problem_from_mission

        problem = problem_from_mission(mission)
        cache_key = plan_cache.key(problem) if use_cache else None
        hit = plan_cache.load(cache_key) if cache_key else None
        if hit is not None:
            return Plan.from_dict(hit), float(hit["solve_s"])
        res = run_planner(problem, clock=time.perf_counter)
    # the PLAN.json `groundstation plan` writes, its method naming the start that won
    planned = {**res.to_dict(), "method": f"{res.method}/{res.start}"}
    if cache_key:
        plan_cache.store(cache_key, planned)
    return Plan.from_dict(planned), None


def _read_plan_file(mission: Mission, plan_path: Path) -> Plan:
    """A PLAN.json of `groundstation plan`, checked against this mission (slots, limits)."""
    try:
        plan = Plan.from_dict(json.loads(plan_path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise MissionError(f"--plan {str(plan_path)!r}: not a readable PLAN.json ({e})") from None
    n = round(mission.mission.duration_s / mission.planner.slot_s)
    if plan.position_m.shape != (n, 2) or plan.time_s.shape != (n,) or plan.power_w.shape != (n,):
        raise MissionError(
            f"--plan {str(plan_path)!r}: holds {len(plan.time_s)} slots, expected {n} "
            "for this mission (duration_s / slot_s)"
        )
    _check_plan_within_limits(mission, plan, plan_path)
    return plan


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
        nodes_m={
            "bs": sc.bs_m,
            "bob": sc.bob_m,
            "eve": sc.eve_m,
            "start": sc.start_m,
            "end": sc.end_m,
        },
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
    )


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
        try:
            child, sock = _vehicle_end(stack, mission, args, pacing, speedup, key)
            plan = _plan(mission, args.plan, args.plan_cache, say)
            flight = _build(stack, mission, plan, args, pacing, speedup, child, sock, key, say)
        except (MissionError, ValueError, OSError) as e:  # OSError: the link's LinkError
            return fail(e)
        recording.callback(_close_recording, flight)
        _log_scene(flight.recording, mission, plan, args, flight.n_ticks)
        _fly(flight, stack, args.cpu_latency_hold, say)
    _write_results(flight, say)
    return flight.outcome.status.exit_code


def _vehicle_end(stack, mission: Mission, args, pacing: str, speedup: float, key):
    """(child, socket), started before planning: without --connect the child sim-vehicle (it
    boots while the plan is computed); with a listening --connect its port, bound now, so that
    what MAVProxy or the vehicle sends meanwhile meets an open port, not an ICMP refusal (the
    queue is discarded before the flight: ``link.udp.drain_stale``). Each is closed when
    ``stack`` unwinds."""
    if args.connect:
        from ..link.udp import bind_listening_address

        sock = bind_listening_address(args.connect)
        if sock is not None:
            stack.callback(sock.close)
        return None, sock
    from ..vehicle_child import start_child

    child = start_child(
        stack,
        mission,
        log_dir=args.log_dir,
        pacing=pacing,
        speedup=speedup,
        key_file=child_key_file(args, key),
        vehicle_start=args.vehicle_start,
    )
    return child, None


def _build(
    stack, mission: Mission, plan: Plan, args, pacing: str, speedup: float, child, sock, key, say
):
    """The flight's parts (``wiring.build_flight``), imported once the plan is there."""
    from ..flight import Pacing
    from ..wiring import build_flight

    sink_say = say if not args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    return build_flight(
        stack,
        mission,
        plan,
        pacing=Pacing(pacing),
        speedup=speedup,
        connect=args.connect,
        connect_socket=sock,
        child=child,
        signing_key=key,
        timestamp_file=args.signing_timestamp_file,
        log_dir=args.log_dir,
        viewer=args.viewer,
        say=sink_say,
    )


def _fly(flight: Flight, stack: contextlib.ExitStack, latency_hold: bool, say) -> None:
    """Fly (``wiring.fly_session``) with the CPU wake-up latency request held in lockstep."""
    from ..flight import Pacing
    from ..wiring import fly_session

    # The imports and the set-up leave ~1e5 long-lived objects that every full collection
    # would walk again: 0.2 s of a lockstep flight's ground station went to the collector
    # (0.16 s in gen-2), 0.06 s with them collected once and frozen out of its sight
    # (docs/performance.md). No number of the flight changes.
    gc.collect()
    gc.freeze()
    # released when ``stack`` unwinds (or the process exits): docs/performance.md
    flight.latency_hold = stack.enter_context(
        cpu_latency.hold(latency_hold and flight.cfg.pacing is Pacing.LOCKSTEP)
    )
    if flight.latency_hold.startswith("unavailable"):
        say(
            f"CPU wake-up latency request {flight.latency_hold} (lockstep runs slower without "
            "it; --no-cpu-latency-hold silences this)"
        )
    flight.outcome = fly_session(
        flight.session,
        flight.controller,
        flight.reference_state,
        flight.n_ticks,
        run_dir=flight.run_dir,
        say=say,
        replanner=flight.replanner,
        hooks=flight.hooks,
    )


def _close_recording(flight: Flight) -> None:
    out = flight.outcome
    flight.recording.close(
        link_stats=flight.link.stats,
        status=out.status.value,
        reason=out.reason,
        wall_s=out.wall_s,
        sim_s=flight.session.steps.elapsed_s,
        flight=_flight_facts(flight),
    )


def _write_results(flight: Flight, say) -> None:
    """flown_plan.json (with replanning), summary.json, and the summary's line."""
    if flight.replanner is not None:
        _write_json_atomic(flight.run_dir / "flown_plan.json", _flown_plan(flight))
    summary = _summary(flight)
    _write_json_atomic(flight.run_dir / "summary.json", summary)
    # eavesdroppers known only to discs: the worst case beside the nominal (docs/planning.md)
    worst_case = any(d.radius_m > 0 for d in flight.mission.scene.eve)
    say(result_line(flight.outcome.status.value, summary, worst_case=worst_case))
    print(flight.run_dir / "summary.json", flush=True)


def _figure(summary: dict, key: str, fmt: str, unit: str) -> str:
    """One figure of the result line, or why it is unavailable (``<key>_unavailable``)."""
    v = summary.get(key)
    if v is None:
        return f"unavailable ({summary.get(key + '_unavailable', 'not computed')})"
    return f"{v:{fmt}}{unit}"


def result_line(status: str, summary: dict, *, worst_case: bool = False) -> str:
    """The one line ``fly`` prints at the end; an unavailable figure says why. ``worst_case``:
    the worst-case secrecy over the eavesdroppers' discs too."""
    # the worst-case secrecy is either shown or, every radius 0, the nominal one again
    shown = (
        "tracking_rmse_m",
        "avg_secrecy_planned_bps_hz",
        "avg_secrecy_flown_bps_hz",
        "avg_secrecy_worst_case_planned_bps_hz",
        "avg_secrecy_worst_case_flown_bps_hz",
    )
    unavailable = [
        k
        for k, v in summary.items()
        if v is None and f"{k}_unavailable" in summary and k not in shown
    ]
    speed = summary.get("speedup")
    return (
        f"{status}: tracking RMSE {_figure(summary, 'tracking_rmse_m', '.2f', ' m')}, "
        f"secrecy planned {_figure(summary, 'avg_secrecy_planned_bps_hz', '.4f', '')} / flown "
        f"{_figure(summary, 'avg_secrecy_flown_bps_hz', '.4f', ' bps/Hz')}, "
        + (
            "worst case planned "
            f"{_figure(summary, 'avg_secrecy_worst_case_planned_bps_hz', '.4f', '')} / flown "
            f"{_figure(summary, 'avg_secrecy_worst_case_flown_bps_hz', '.4f', ' bps/Hz')}, "
            if worst_case
            else ""
        )
        + f"{summary.get('wall_s') or 0.0:.1f} s wall"
        + (f" ({speed:.1f}x)" if speed is not None else "")
        + (f"; also unavailable: {', '.join(unavailable)}" if unavailable else "")
    )


def _flight_facts(flight: Flight) -> dict:
    """The keys of summary.json that only the loop knows; recorded at close (replay reads them).
    With replanning also the replans (the recording's ``plan/slots`` is the spliced plan, so the
    flown secrecy already uses the power actually flown); ``controller``: the controller's own
    counters (``Controller.summary_counters``)."""
    log, steps, replanner = flight.session.log, flight.session.steps, flight.replanner
    replans = (
        {}
        if replanner is None
        else {
            "replans_requested": len(replanner.results),
            "replans_applied": len(replanner.applied),
            "wind_replans_applied": sum(a.cause == "wind" for a in replanner.applied),
            "flown_plan": "flown_plan.json",
        }
    )
    return {
        **replans,
        **link_facts(flight.link.stats),  # signing and dropped-telemetry counts (signing.py)
        "clock": flight.cfg.pacing.value,
        "cpu_latency_hold": flight.latency_hold,
        "landed": log.landed,
        "disarmed": log.disarmed,
        "vehicle_exit_code": flight.vehicle_exit_code,
        "events": log.events,
        "ready_s": None if log.ready_s is None else round(log.ready_s, 3),
        "streams": log.streams,
        "streams_unavailable": dict(flight.session.streams.unavailable),
        "streams_rerequested": dict(flight.session.streams.rerequested),
        "link": flight.link.stats.per_direction(),
        "vehicle_limits": log.vehicle_limits,
        "truth_source": log.truth_source,
        "truth_unavailable": log.truth_unavailable,
        "lockstep": {"steps": steps.acked_steps, "step_retries": steps.retries},
        "controller": flight.controller.summary_counters(),
        **({} if flight.wind is None else {"wind": flight.wind.facts()}),  # flight/wind_step.py
    }


def _flown_plan(flight: Flight) -> dict:
    """flown_plan.json: the plan actually flown (the mission's plan with every applied replan
    spliced in) and each replan's outcome."""
    replanner = flight.replanner
    return {
        "time_s": flight.plan.time_s.tolist(),
        "position_m": replanner.position_m.tolist(),
        "power_w": replanner.power_w.tolist(),
        "replans": [
            {
                "from_slot": r.from_slot,
                "cause": cause,  # "periodic" or "wind"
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
            for r, cause in zip(replanner.results, replanner.causes, strict=True)
        ],
    }


def _summary(flight: Flight) -> dict:
    """summary.json: every figure from the flight's own records (``flight.records``) by the
    functions replay uses on the recording (``metrics.flight_figures`` and the others), so that
    ``groundstation replay --json`` gives the same."""
    from .. import metrics

    m, out, stats, sink = flight.mission, flight.outcome, flight.link.stats, flight.recording
    series = flight.records.series()
    sim_s = flight.session.steps.elapsed_s
    outcome = metrics.FlightOutcome(
        status=out.status.value,
        reason=out.reason,
        wall_s=out.wall_s,
        sim_s=sim_s,
        sink_cost_s=sink.cost_s,
        sink_loop_cost_s=sink.loop_cost_to_last_tick_s,
    )
    figures = {
        "mission": m.name,
        "duration_s": m.mission.duration_s,
        "plan_method": flight.plan.method,
        "plan_avg_secrecy_bps_hz": flight.plan.avg_secrecy_bps_hz,
        **_flight_facts(flight),
        "recording": "recording.rrd",
        "config": m.to_dict(),
        **metrics.flight_figures(
            series, radio=m.radio, scene=m.scene, altitude_m=m.mission.altitude_m
        ),
        **metrics.link_figures(
            received=stats.received_total,
            sent=sum(stats.sent.values()),
            lost=stats.lost,
            by_type=dict(stats.received),
            span_s=sim_s,
        ),
        **metrics.timing_figures(series.tick_t_s, series.tick_wall_s, outcome),
    }
    return figures
