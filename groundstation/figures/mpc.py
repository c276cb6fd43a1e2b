"""The paper's Fig. 4 (reference against flown path, T = 60 and 100 s) and Fig. 5 (CDF of the
per-run tracking MSE over wind seeds, N1 in {5, 10, 20}, T = 60 s), FROM RECORDED FLIGHTS, and the
beyond-the-paper tables (offset-free disturbance, the lag model) on the same seeds.

``groundstation figures mpc [--out-dir docs/figures] [--seeds 50] [--workers N]`` flies every run
on the sweep engine (``groundstation.sweep``, Dask: ``groundstation fly missions/paper.toml --plan
PLAN --set ... --quiet`` per run, lockstep, the loopback simulator; one local worker per core, or
``--scheduler``), then reads each run's recording back with ``replay.load`` +
``replay.flight_metrics``; nothing is re-simulated here. The plan of each duration is computed
once (``groundstation plan``) so that every run flies the same reference. ``--runs-dir DIR`` is
the sweep's directory: it keeps the runs (and results.parquet / .csv) and skips those already
flown (resume; Ctrl-C lands the running flights and stops).

Writes ``fig4_paths.png``, ``fig5_mse_cdf.png`` and ``fig5_beyond_cdf.png``, and prints the
tables (markdown) on stdout; ``--groups`` selects what to fly. The paper's groups fly the paper's
plan (``planner.accel_max_mps2 = inf``: no acceleration limit, as in the paper); the ``feasible``
group flies the mission's default controller on both the paper's plan and the mission's own
dynamically feasible plan, T = 60 and 100 s, and writes ``fig4_feasible_paths.png``
and ``fig5_feasible_cdf.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from . import draw_scene, pyplot, save

if TYPE_CHECKING:
    import numpy as np

HELP = (
    "fly the paper's Fig. 4 / Fig. 5 MPC runs (and the beyond-the-paper variants) in lockstep, "
    "plot them from the recordings, print the tables"
)

HORIZONS = (5, 10, 20)
GROUPS = ("fig5", "fig4", "crosswind", "lag", "feasible")
PLANS = ("paper", "feasible")  # the paper's plan (no acceleration limit) or the mission's own
PAPER_PLAN = ("planner.accel_max_mps2=inf",)
PAPER_MPC = ("control.model=paper", "control.offset_free=false")
CROSSWIND = ("wind.speed_mps=5", "wind.turbulence_mps=1")
LATE_S = 15.0  # the first dash (30 m/s from a standstill) is over by then


def m_dt(rec) -> float:
    """The control period of a recording (s), from its mission."""
    from groundstation.telemetry.replay import mission_of

    return mission_of(rec).control.dt_s


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """One flight: a unique key (its directory name), the duration, the ``--set`` overrides and
    the disturbance signal (``control.disturbance``; None = the mission's)."""

    key: str
    group: str
    variant: str
    seed: int
    horizon: int
    duration_s: float
    sets: tuple[str, ...]
    disturbance: str | None = None
    plan: str = "paper"  # PLANS


def _variants() -> dict[str, tuple[tuple[str, ...], str | None, str]]:
    """Variant name -> (overrides, disturbance, description)."""
    return {
        "paper": (PAPER_MPC, None, "paper model, no disturbance (the paper's MPC)"),
        "paper+drift": (
            ("control.model=paper", "control.offset_free=true"),
            "drift",
            "paper model, offset-free with the EKF's drift d",
        ),
        "paper+observed": (
            ("control.model=paper", "control.offset_free=true"),
            "observed",
            "paper model, offset-free with v_hat - v_cmd",
        ),
        "lag": (
            ("control.model=lag", "control.offset_free=false"),
            None,
            "lag model (Kp, drag), no wind",
        ),
        "lag+wind": (
            ("control.model=lag", "control.offset_free=true"),
            None,
            "lag model, offset-free with the EKF's wind",
        ),
        "default": ((), None, "the mission's own controller (lag MPC + EKF wind in paper.toml)"),
    }


def run_specs(groups, seeds, beyond_seeds=None) -> list[RunSpec]:
    """Every flight of the selected groups (shared runs are listed once, by key). ``seeds`` for
    Fig. 4/5, ``beyond_seeds`` (default: the same) for the crosswind and lag groups."""
    beyond_seeds = seeds if beyond_seeds is None else beyond_seeds
    var = _variants()
    out: dict[str, RunSpec] = {}

    def add(group, variant, seed, horizon, duration, extra=(), plan="paper"):
        sets, dist, _ = var[variant]
        key = f"{variant}-T{duration:g}-N{horizon}-w{'x' if extra else 'p'}-s{seed:03d}"
        key += "" if plan == "paper" else f"-{plan}"
        all_sets = (
            *(PAPER_PLAN if plan == "paper" else ()),
            *sets,
            *extra,
            f"control.horizon={horizon}",
            f"wind.seed={seed}",
            f"mission.duration_s={duration:g}",
        )
        out.setdefault(
            key,
            RunSpec(
                key=key,
                group=group,
                variant=variant,
                seed=seed,
                horizon=horizon,
                duration_s=duration,
                sets=all_sets,
                disturbance=dist,
                plan=plan,
            ),
        )

    for g in groups:
        if g == "fig5":
            for n in HORIZONS:
                for s in seeds:
                    add(g, "paper", s, n, 60.0)
        elif g == "fig4":
            for t in (60.0, 100.0):
                add(g, "paper", seeds[0], 20, t)
        elif g == "crosswind":
            for v in ("paper", "paper+drift", "paper+observed", "lag+wind"):
                for s in beyond_seeds:
                    add(g, v, s, 20, 60.0, CROSSWIND)
        elif g == "lag":
            for v in ("paper", "lag", "lag+wind", "paper+observed"):
                for s in beyond_seeds:
                    add(g, v, s, 20, 60.0)
        elif g == "feasible":
            for plan in PLANS:
                for s in beyond_seeds:
                    add(g, "default", s, 20, 60.0, plan=plan)
                add(g, "default", beyond_seeds[0], 20, 100.0, plan=plan)
    return list(out.values())


# ------------------------------------------------------------------------------------ flying
def sweep_runs(specs, mission: Path):
    """The figures' flights as sweep runs (``groundstation.sweep``): the same ``fly`` arguments
    as before the sweep engine (the overrides in the same order, ``control.disturbance`` last),
    and each plan made by ``groundstation plan MISSION --set mission.duration_s=T`` (plus
    ``planner.accel_max_mps2=inf`` for the paper's plan), shared by every run of that duration
    and plan."""
    from groundstation.sweep.spec import RunSpec as SweepRun

    runs = []
    for spec in specs:
        dist = () if spec.disturbance is None else (f"control.disturbance={spec.disturbance}",)
        plan_sets = (
            f"mission.duration_s={spec.duration_s:g}",
            *(PAPER_PLAN if spec.plan == "paper" else ()),
        )
        runs.append(
            SweepRun(
                run_id=spec.key, mission=mission, overrides=(*spec.sets, *dist), plan_sets=plan_sets
            )
        )
    return runs


def fly_all(
    specs,
    *,
    mission: Path,
    runs_dir: Path,
    jobs: int | None = None,
    scheduler=None,
    say=print,
    stop=None,
) -> list[RunResult]:
    """Fly every run on the sweep engine (Dask: ``jobs`` local workers, or the cluster at
    ``scheduler``; runs already flown in ``runs_dir`` are skipped) and read each run's
    recording; runs without a summary are reported and left out."""
    from groundstation.sweep.engine import client_for, run_sweep

    with client_for(jobs, scheduler, say=say) as client:
        res = run_sweep(
            sweep_runs(specs, mission),
            runs_dir,
            client,
            plan_mode="shared",
            stop=stop,
            progress_stream=sys.stderr,
        )
    by_id = {r["run_id"]: r for r in res.rows}
    results: list[RunResult] = []
    for spec in specs:
        row = by_id.get(spec.key)
        if row is None or not row.get("summary"):
            if row is not None:
                say(f"  {spec.key}: FAILED ({row.get('status')}: {row.get('reason')})")
            continue
        results.append(read_run(spec, Path(row["summary"]).parent / "recording.rrd"))
    if res.interrupted:
        raise KeyboardInterrupt
    return results


@dataclass(frozen=True, kw_only=True)
class RunResult:
    spec: RunSpec
    mse_m2: float
    mse_late_m2: float  # over the mission's ticks from LATE_S on (after the first dash)
    secrecy_flown_bps_hz: float
    secrecy_planned_bps_hz: float
    status: str
    truth_m: np.ndarray  # (K, 2) true [north, east] over the mission's ticks
    reference_m: np.ndarray  # (K, 2)


def read_run(spec: RunSpec, recording: Path) -> RunResult:
    """Every number of a run from its recording (``replay.load`` + ``replay.flight_metrics``)."""
    import numpy as np

    from groundstation.telemetry.replay import flight_metrics, load

    rec = load(recording)
    m = flight_metrics(rec)
    inm = rec["tick/in_mission"].array() > 0.5
    truth = rec["tick/truth_ne_m"].array().reshape(-1, 2)[inm]
    ref = rec["reference/position_ne_m"].array().reshape(-1, 2)[inm]
    err2 = np.sum((truth - ref) ** 2, axis=1)
    late = err2[round(LATE_S / m_dt(rec)) :]
    return RunResult(
        spec=spec,
        mse_m2=float(m["tracking_mse_m2"]),
        mse_late_m2=float(np.mean(late)) if len(late) else math.nan,
        secrecy_flown_bps_hz=float(m["avg_secrecy_flown_bps_hz"]),
        secrecy_planned_bps_hz=float(m["avg_secrecy_planned_bps_hz"]),
        status=str(m["status"]),
        truth_m=truth,
        reference_m=ref,
    )


# ------------------------------------------------------------------------------------ tables
def _pct(x, q):
    import numpy as np

    return float(np.percentile(x, q)) if len(x) else math.nan


def summary_rows(results, select, key) -> list[dict]:
    """Rows per ``key(run)`` over the runs where ``select(run)``: MSE percentiles (m^2) and the
    flown secrecy (bps/Hz)."""
    import numpy as np

    sel: dict[str, list[RunResult]] = {}
    for r in results:
        if select(r):
            sel.setdefault(key(r), []).append(r)
    rows = []
    for k, rs in sel.items():
        mse = np.array([r.mse_m2 for r in rs])
        late = np.array([r.mse_late_m2 for r in rs])
        sec = np.array([r.secrecy_flown_bps_hz for r in rs])
        rows.append(
            {
                "key": k,
                "runs": len(rs),
                "completed": sum(r.status == "completed" for r in rs),
                "mse_p10": _pct(mse, 10),
                "mse_median": _pct(mse, 50),
                "mse_p90": _pct(mse, 90),
                "mse_mean": float(np.mean(mse)),
                "rmse_median": math.sqrt(_pct(mse, 50)),
                "late_median": _pct(late, 50),
                "late_p90": _pct(late, 90),
                "secrecy_mean": float(np.nanmean(sec)),
                "secrecy_p10": _pct(sec, 10),
                "planned": rs[0].secrecy_planned_bps_hz,
            }
        )
    return rows


def _markdown(rows, head: str) -> str:
    out = [
        f"| {head} | runs | MSE p10 (m^2) | MSE median | MSE p90 | MSE mean | RMSE median (m) "
        f"| MSE after {LATE_S:.0f} s median | p90 | flown secrecy mean (bps/Hz) | flown p10 "
        "| planned |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['key']} | {r['completed']}/{r['runs']} | {r['mse_p10']:.2f} | "
            f"{r['mse_median']:.2f} | {r['mse_p90']:.2f} | {r['mse_mean']:.2f} | "
            f"{r['rmse_median']:.2f} | {r['late_median']:.2f} | {r['late_p90']:.2f} | "
            f"{r['secrecy_mean']:.4f} | {r['secrecy_p10']:.4f} | "
            f"{r['planned']:.4f} |"
        )
    return "\n".join(out)


def _is_fig5(r: RunResult) -> bool:
    """A Fig. 5 run: the paper's MPC, T = 60 s, the mission's own wind."""
    return r.spec.variant == "paper" and r.spec.duration_s == 60.0 and "-wp-" in r.spec.key


def _plan_label(plan: str) -> str:
    return "the paper's plan" if plan == "paper" else "the feasible plan"


# ------------------------------------------------------------------------------------ figures
def _draw_paths(ax, r: RunResult, m, title: str) -> None:
    """One Fig. 4 panel: the reference against the flown path, with the ground nodes."""
    ax.plot(
        r.reference_m[:, 0],
        r.reference_m[:, 1],
        "-",
        color="tab:purple",
        lw=2.5,
        alpha=0.6,
        label="reference",
    )
    ax.plot(r.truth_m[:, 0], r.truth_m[:, 1], "--", color="k", lw=1.2, label="flown (truth)")
    draw_scene(ax, {"BS": m.scene.bs_m, "Bob": m.scene.bob_m, "Eve": m.scene.eve_m})
    ax.set_title(
        f"{title}: MSE {r.mse_m2:.1f} m^2\n"
        f"secrecy planned {r.secrecy_planned_bps_hz:.3f} / flown "
        f"{r.secrecy_flown_bps_hz:.3f} bps/Hz"
    )
    ax.legend(fontsize=8)


def _fig4(results, out: Path, mission_path: Path) -> None:
    plt = pyplot()

    from groundstation.mission import load_mission

    m = load_mission(mission_path)
    runs = sorted(
        (r for r in results if r.spec.variant == "paper" and r.spec.horizon == 20),
        key=lambda r: (r.spec.duration_s, r.spec.seed),
    )
    picks = {}
    for r in runs:
        picks.setdefault(r.spec.duration_s, r)
    if not picks:
        return
    fig, axes = plt.subplots(1, len(picks), figsize=(6.5 * len(picks), 6), squeeze=False)
    for ax, (t, r) in zip(axes[0], sorted(picks.items()), strict=True):
        _draw_paths(ax, r, m, f"T = {t:.0f} s, N1 = 20, seed {r.spec.seed}")
    fig.suptitle("Fig. 4: the paper's MPC, reference against flown path (lockstep loopback)")
    save(fig, out / "fig4_paths.png", dpi=120)


def _fig4_feasible(results, out: Path, mission_path: Path) -> None:
    """Fig. 4 with the mission's own controller: the paper's plan (top) against the feasible
    plan (bottom), T = 60 and 100 s."""
    plt = pyplot()

    from groundstation.mission import load_mission

    m = load_mission(mission_path)
    picks = {}
    for r in sorted(results, key=lambda r: r.spec.seed):
        if r.spec.group == "feasible":
            picks.setdefault((r.spec.plan, r.spec.duration_s), r)
    durations = sorted({t for _, t in picks})
    if not picks:
        return
    fig, axes = plt.subplots(
        len(PLANS), len(durations), figsize=(6.5 * len(durations), 12), squeeze=False
    )
    for i, plan in enumerate(PLANS):
        for j, t in enumerate(durations):
            r = picks.get((plan, t))
            if r is None:
                axes[i][j].set_axis_off()
                continue
            _draw_paths(axes[i][j], r, m, f"{_plan_label(plan)}, T = {t:.0f} s")
    fig.suptitle(
        "Fig. 4 flown: the paper's plan (top, no acceleration limit) against the mission's\n"
        "feasible plan (bottom); the mission's controller (lag MPC + EKF), lockstep loopback"
    )
    save(fig, out / "fig4_feasible_paths.png", dpi=110)


def _fig5_feasible(results, out: Path) -> None:
    """The per-run tracking MSE and flown secrecy over wind seeds, both plans, T = 60 s."""
    import numpy as np

    plt = pyplot()

    fig, (ax_mse, ax_sec) = plt.subplots(1, 2, figsize=(13, 5))
    for plan in PLANS:
        rs = [
            r
            for r in results
            if r.spec.group == "feasible" and r.spec.plan == plan and r.spec.duration_s == 60.0
        ]
        if not rs:
            continue
        mse = [r.mse_m2 for r in rs]
        sec = [r.secrecy_flown_bps_hz for r in rs]
        _cdf(ax_mse, mse, f"{_plan_label(plan)} ({len(rs)} seeds, median {np.median(mse):.2f} m^2)")
        _cdf(
            ax_sec,
            sec,
            f"{_plan_label(plan)}: planned {rs[0].secrecy_planned_bps_hz:.3f}, "
            f"flown median {np.median(sec):.3f} bps/Hz",
        )
    ax_mse.set_xscale("log")
    ax_mse.set_xlabel("per-run tracking MSE (m^2, log)")
    ax_sec.set_xlabel("per-run flown secrecy (bps/Hz)")
    for ax in (ax_mse, ax_sec):
        ax.set_ylabel("CDF")
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("The paper's plan against the feasible plan: N1 = 20, T = 60 s, wind seeds")
    save(fig, out / "fig5_feasible_cdf.png", dpi=120)


def _cdf(ax, values, label, **kw):
    import numpy as np

    x = np.sort(np.asarray(values, float))
    ax.step(x, np.arange(1, len(x) + 1) / len(x), where="post", label=label, **kw)


def _fig5(results, out: Path) -> None:
    import numpy as np

    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 5))
    for n in HORIZONS:
        mse = [r.mse_m2 for r in results if _is_fig5(r) and r.spec.horizon == n]
        if mse:
            _cdf(ax, mse, f"N1 = {n} ({len(mse)} seeds, median {np.median(mse):.1f} m^2)")
    ax.set_xlabel("per-run tracking MSE (m^2)")
    ax.set_ylabel("CDF")
    ax.set_title("Fig. 5: the paper's MPC, T = 60 s, wind seeds (lockstep loopback)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, out / "fig5_mse_cdf.png", dpi=120)


def _lag_baseline(r: RunResult, seeds) -> bool:
    """The paper's MPC at N1 = 20 in the mission's wind, on the lag table's seeds."""
    return _is_fig5(r) and r.spec.horizon == 20 and r.spec.seed in seeds


def _fig5_beyond(results, out: Path, seeds) -> None:
    import numpy as np

    plt = pyplot()

    groups = [
        (g, t)
        for g, t in (
            ("crosswind", "5 m/s crosswind, 1 m/s turbulence"),
            ("lag", "the paper's wind (3 m/s, 0.5 m/s)"),
        )
    ]
    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    for ax, (g, title) in zip(axes, groups, strict=True):
        by: dict[str, list[float]] = {}
        for r in results:
            if r.spec.group == g or (g == "lag" and _lag_baseline(r, seeds)):
                by.setdefault(r.spec.variant, []).append(r.mse_m2)
        for v, mse in sorted(by.items()):
            _cdf(ax, mse, f"{v} (median {np.median(mse):.1f} m^2)")
        ax.set_xscale("log")
        ax.set_xlabel("per-run tracking MSE (m^2, log)")
        ax.set_ylabel("CDF")
        ax.set_title(f"N1 = 20, T = 60 s, {title}")
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("Beyond the paper: offset-free disturbance and the lag model (same seeds)")
    save(fig, out / "fig5_beyond_cdf.png", dpi=120)


# ------------------------------------------------------------------------------------ command
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out-dir", type=Path, default=Path("docs/figures"))
    parser.add_argument("--mission", type=Path, default=Path("missions/paper.toml"))
    parser.add_argument("--seeds", type=int, default=50, help="wind seeds 0..S-1 (default 50)")
    parser.add_argument(
        "--beyond-seeds",
        type=int,
        default=None,
        help="wind seeds 0..S-1 of the crosswind and lag groups (default: --seeds)",
    )
    parser.add_argument(
        "--jobs",
        "--workers",
        dest="jobs",
        type=int,
        default=None,
        help="local Dask workers, one flight each at a time (default: one per core)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="fly on this Dask cluster instead (docs/sweep.md)",
    )
    parser.add_argument(
        "--groups",
        default=",".join(GROUPS),
        help=f"comma list among {','.join(GROUPS)} (default: all)",
    )
    parser.add_argument(
        "--runs-dir",
        type=Path,
        default=None,
        help="the sweep's directory: keep the runs here and skip those already flown (default: a "
        "temporary directory)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")


def run(args: argparse.Namespace) -> int:
    groups = tuple(g.strip() for g in args.groups.split(",") if g.strip())
    bad = [g for g in groups if g not in GROUPS]
    if bad or not groups:
        print(
            f"error: --groups {args.groups!r}: expected a comma list of {GROUPS}", file=sys.stderr
        )
        return 2
    if args.seeds < 1 or (args.jobs is not None and args.jobs < 1):
        print(f"error: --seeds {args.seeds} / --jobs {args.jobs}: expected >= 1", file=sys.stderr)
        return 2
    from groundstation.mission import MissionError, load_mission

    try:
        load_mission(args.mission)
    except MissionError as e:
        print(f"error: --mission: {e}", file=sys.stderr)
        return 2
    seeds = list(range(args.seeds))
    beyond = None if args.beyond_seeds is None else list(range(max(args.beyond_seeds, 1)))
    specs = run_specs(groups, seeds, beyond)
    beyond_set = set(seeds if beyond is None else beyond)
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    tmp = None
    if args.runs_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="figures-mpc-")
        runs_dir = Path(tmp.name)
    else:
        runs_dir = args.runs_dir
        runs_dir.mkdir(parents=True, exist_ok=True)
    say(f"{len(specs)} flights in {runs_dir}")
    from groundstation.sweep.engine import Stop

    stop = Stop()
    previous = signal.signal(signal.SIGINT, stop.request)
    try:
        results = fly_all(
            specs,
            mission=args.mission,
            runs_dir=runs_dir,
            jobs=args.jobs,
            scheduler=args.scheduler,
            say=say,
            stop=stop,
        )
    except KeyboardInterrupt:
        say("stopped: run again with the same --runs-dir to continue")
        return 130
    finally:
        signal.signal(signal.SIGINT, previous)
        if tmp is not None:
            tmp.cleanup()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    tables = {}
    if "fig5" in groups:
        rows = summary_rows(results, _is_fig5, lambda r: f"N1 = {r.spec.horizon}")
        rows.sort(key=lambda r: int(r["key"].split("=")[1]))
        tables["fig5"] = rows
        print("### Fig. 5: the paper's MPC, T = 60 s, the paper's wind\n")
        print(_markdown(rows, "N1") + "\n")
        _fig5(results, args.out_dir)
    if "fig4" in groups or "fig5" in groups:
        _fig4(results, args.out_dir, args.mission)
    for g, title in (
        ("crosswind", "5 m/s crosswind + 1 m/s turbulence, N1 = 20, T = 60 s"),
        ("lag", "the paper's wind, N1 = 20, T = 60 s"),
    ):
        if g in groups:
            rows = summary_rows(
                results,
                lambda r, g=g: r.spec.group == g or (g == "lag" and _lag_baseline(r, beyond_set)),
                lambda r: r.spec.variant,
            )
            rows.sort(key=lambda r: r["key"])
            tables[g] = rows
            print(f"### {title}\n")
            print(_markdown(rows, "variant") + "\n")
    if "crosswind" in groups or "lag" in groups:
        _fig5_beyond(results, args.out_dir, beyond_set)
    if "feasible" in groups:
        rows = summary_rows(
            results,
            lambda r: r.spec.group == "feasible" and r.spec.duration_s == 60.0,
            lambda r: _plan_label(r.spec.plan),
        )
        tables["feasible"] = rows
        print("### The paper's plan against the feasible plan, N1 = 20, T = 60 s\n")
        print(_markdown(rows, "plan") + "\n")
        _fig4_feasible(results, args.out_dir, args.mission)
        _fig5_feasible(results, args.out_dir)
    if args.json is not None:
        args.json.write_text(json.dumps(tables, indent=2) + "\n")
    return 0
