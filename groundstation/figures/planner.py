"""The paper's Fig. 2 (trajectories for several durations) and Fig. 3 (average secrecy rate
versus duration for 5 W and 10 W against straight flight), and the plot of one plan.

``groundstation figures planner [--out-dir docs/figures]`` writes
``fig2_trajectories.png`` and ``fig3_secrecy_vs_duration.png`` (the paper's problem: no vehicle
limits, ``planner.accel_max_mps2 = inf``) and, beyond the paper,
``fig3_cost_of_feasibility.png``: the planned secrecy against the vehicle's acceleration bound
for both models, T = 60 and 100 s, end free and at rest; it prints the tables (markdown) on
stdout.

Beyond the paper, eavesdroppers known only to discs (``--only robust`` draws just these):
``fig_robust_trajectories.png`` (the nominal and the robust plan of the paper's problem with Eve
known to 50 m, and with the two suspects of ``missions/paper-uncertain-eve.toml``) and
``fig_robust_worst_case_vs_radius.png`` (the worst-case average secrecy against Eve's radius,
robust vs nominal), and the table of robust vs nominal plans (worst case, Monte-Carlo mean and 5th
percentile over 1000 draws of every suspect uniform in its disc).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from . import draw_problem, pyplot, save

if TYPE_CHECKING:
    from groundstation.planning import PlanProblem, PlanResult

HELP = "reproduce the paper's Fig. 2 and Fig. 3 (planner) as PNGs, print the table of values"

_DURATIONS = (60.0, 70.0, 80.0, 90.0, 100.0)
_POWERS = (5.0, 10.0)
_PAPER = "planner.accel_max_mps2=inf"
_ACCELS = (2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 9.8, 12.0, 15.0)
_FEASIBILITY_DURATIONS = (60.0, 100.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out-dir", type=Path, default=Path("docs/figures"))
    parser.add_argument(
        "--mission", type=Path, default=Path("missions/paper.toml"), help="base scenario"
    )
    parser.add_argument("--no-ao", action="store_true", help="skip the paper's AO curve (faster)")
    parser.add_argument(
        "--only",
        choices=("all", "paper", "robust"),
        default="all",
        help="draw only the paper's figures, or only those of eavesdroppers known to discs",
    )
    parser.add_argument(
        "--robust-mission",
        type=Path,
        default=Path("missions/paper-uncertain-eve.toml"),
        help="the scenario with eavesdroppers known to discs ([[scene.eve]])",
    )
    parser.add_argument(
        "--accels",
        default=",".join(str(a) for a in _ACCELS),
        help="comma-separated planner.accel_max_mps2 values of the cost-of-feasibility figure",
    )


def plot_plan(problem: PlanProblem, result: PlanResult, path: Path) -> None:
    """One plan: trajectory with the scene, and power and per-slot rates over time."""
    import numpy as np

    from groundstation.planning.evaluate import plan_rates

    plt = pyplot()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 5))
    q = result.position_m
    ax0.plot(q[:, 0], q[:, 1], "-", color="tab:purple", lw=1.5, label="plan")
    ax0.plot(q[:, 0], q[:, 1], ".", color="tab:purple", ms=3)
    draw_problem(ax0, problem)
    ax0.legend(fontsize=8)
    ax0.set_title(f"{result.avg_secrecy_bps_hz:.3f} bps/Hz ({result.method}, {result.start})")
    r = plan_rates(problem, q, result.power_w)
    ax1.plot(result.time_s, r.r_ub - r.r_ue, label="secrecy R_ub - R_ue (bps/Hz)")
    ax1.plot(result.time_s, r.r_au, "--", label="relay R_au (bps/Hz)")
    ax1.set_xlabel("t (s)")
    ax1b = ax1.twinx()
    ax1b.semilogy(result.time_s, np.maximum(result.power_w, 1e-6), "k:", label="power (W)")
    ax1b.set_ylabel("UAV power (W)")
    h0, l0 = ax1.get_legend_handles_labels()
    h1, l1 = ax1b.get_legend_handles_labels()
    ax1.legend(h0 + h1, l0 + l1, loc="upper left", fontsize=8)
    ax1.grid(True, alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    save(fig, path, dpi=120)


def run(args: argparse.Namespace) -> int:
    from groundstation.mission import MissionError
    from groundstation.planning import PlanError

    try:
        return _run(args)
    except (MissionError, PlanError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    if args.only in ("all", "robust"):
        from groundstation.figures._robust_eve import robust_figures

        robust_figures(args.robust_mission, args.out_dir)
    if args.only == "robust":
        return 0
    import numpy as np

    from groundstation.mission import load_mission
    from groundstation.planning import plan, problem_from_mission

    plt = pyplot()
    # the paper's problem: no vehicle limits (planner.accel_max_mps2 = inf)
    base = load_mission(args.mission, [_PAPER])

    def problem(duration_s: float, power_w: float) -> PlanProblem:
        m = load_mission(
            args.mission,
            [_PAPER, f"mission.duration_s={duration_s}", f"radio.uav_avg_power_w={power_w}"],
        )
        return problem_from_mission(m)

    rows = []
    plans: dict[tuple[float, float], PlanResult] = {}
    for power in _POWERS:
        for d in _DURATIONS:
            pr = problem(d, power)
            r = plan(pr)
            plans[(d, power)] = r
            ao = None if args.no_ao else plan(pr, method="ao").avg_secrecy_bps_hz
            rows.append((d, power, r, ao))
            print(f"  T={d:.0f} s P={power:.0f} W: {r.avg_secrecy_bps_hz:.4f}", file=sys.stderr)
    args.out_dir.mkdir(parents=True, exist_ok=True)

    # Fig. 2: trajectories for every duration at the mission's average power
    p_fig2 = base.radio.uav_avg_power_w if base.radio.uav_avg_power_w in _POWERS else _POWERS[-1]
    fig, (ax, axd) = plt.subplots(1, 2, figsize=(13, 6), width_ratios=(1.1, 1))
    bob = np.asarray(base.scene.bob_m)
    for d in _DURATIONS:
        r = plans[(d, p_fig2)]
        q = r.position_m
        (line,) = ax.plot(q[:, 0], q[:, 1], "-", lw=1.5, label=f"T = {d:.0f} s")
        ax.plot(q[::20, 0], q[::20, 1], ".", color=line.get_color(), ms=5)
        axd.plot(
            r.time_s,
            np.linalg.norm(q - bob, axis=1),
            color=line.get_color(),
            label=f"T = {d:.0f} s",
        )
    draw_problem(ax, problem(_DURATIONS[0], p_fig2))
    ax.legend(fontsize=8, ncols=2)
    ax.set_title(f"Optimised trajectories, P = {p_fig2:.0f} W average (dots every 10 s)")
    axd.set_xlabel("t (s)")
    axd.set_ylabel("horizontal distance to Bob (m)")
    axd.set_title("The paths coincide; longer missions hover longer")
    axd.grid(True, alpha=0.3)
    axd.legend(fontsize=8)
    save(fig, args.out_dir / "fig2_trajectories.png", dpi=130)

    # Fig. 3: average secrecy versus duration
    fig, ax = plt.subplots(figsize=(7, 5))
    for power, color in zip(_POWERS, ("tab:blue", "tab:red"), strict=True):
        sel = [row for row in rows if row[1] == power]
        ds = [row[0] for row in sel]
        ax.plot(
            ds,
            [row[2].avg_secrecy_bps_hz for row in sel],
            "o-",
            color=color,
            label=f"proposed (joint), {power:.0f} W",
        )
        if not args.no_ao:
            ax.plot(
                ds, [row[3] for row in sel], "x--", color=color, label=f"paper AO, {power:.0f} W"
            )
        ax.plot(
            ds,
            [row[2].baselines["straight_equal_power"] for row in sel],
            "s:",
            color=color,
            label=f"straight flight, {power:.0f} W",
        )
    ax.axhline(
        rows[0][2].baselines["hover_upper_bound"],
        color="gray",
        ls="-.",
        label="hover bound (any T)",
    )
    ax.set_xlabel("duration T (s)")
    ax.set_ylabel("average secrecy rate (bps/Hz)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Average secrecy rate versus duration")
    save(fig, args.out_dir / "fig3_secrecy_vs_duration.png", dpi=130)

    print(
        "| T (s) | P (W) | proposed | paper AO | straight, equal power | straight, opt. power"
        " | hover bound | start |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for d, power, r, ao in rows:
        b = r.baselines
        ao_s = "-" if ao is None else f"{ao:.4f}"
        print(
            f"| {d:.0f} | {power:.0f} | {r.avg_secrecy_bps_hz:.4f} | {ao_s} | "
            f"{b['straight_equal_power']:.4f} | {b['straight_optimal_power']:.4f} | "
            f"{b['hover_upper_bound']:.4f} | {r.start} |"
        )
    accels = tuple(float(a) for a in args.accels.split(",") if a.strip())
    _cost_of_feasibility(args, accels, args.out_dir / "fig3_cost_of_feasibility.png")
    print(
        f"wrote {args.out_dir / 'fig2_trajectories.png'}, "
        f"{args.out_dir / 'fig3_secrecy_vs_duration.png'} and "
        f"{args.out_dir / 'fig3_cost_of_feasibility.png'}",
        file=sys.stderr,
    )
    return 0


def _cost_of_feasibility(args: argparse.Namespace, accels: tuple[float, ...], path: Path) -> None:
    """Planned secrecy against planner.accel_max_mps2 (the mission's wind and drag)."""
    from groundstation.mission import load_mission
    from groundstation.planning import TooShortError, plan, problem_from_mission

    plt = pyplot()

    fig, ax = plt.subplots(figsize=(8, 5.5))
    table = []
    colors = {60.0: "tab:blue", 100.0: "tab:red"}
    for d in _FEASIBILITY_DURATIONS:
        free = plan(
            problem_from_mission(load_mission(args.mission, [_PAPER, f"mission.duration_s={d}"]))
        ).avg_secrecy_bps_hz
        ax.axhline(free, color=colors[d], lw=0.8, ls=":", label=f"T = {d:.0f} s, no limit (paper)")
        for model, marker in (("thrust", "o"), ("accel", "x")):
            for rest, ls in ((False, "-"), (True, "--")):
                xs, ys = [], []
                for a in accels:
                    sets = [
                        f"mission.duration_s={d}",
                        f"planner.model={model}",
                        f"planner.accel_max_mps2={a}",
                        f"planner.end_at_rest={str(rest).lower()}",
                    ]
                    try:
                        pr = problem_from_mission(load_mission(args.mission, sets))
                    except TooShortError:
                        table.append((d, model, rest, a, None, free))
                        continue
                    v = plan(pr).avg_secrecy_bps_hz
                    xs.append(a)
                    ys.append(v)
                    table.append((d, model, rest, a, v, free))
                    print(f"  T={d:.0f} {model} A={a:g} rest={rest}: {v:.4f}", file=sys.stderr)
                ax.plot(
                    xs,
                    ys,
                    marker=marker,
                    ls=ls,
                    color=colors[d],
                    ms=4,
                    label=f"T = {d:.0f} s, {model}, {'at rest' if rest else 'end free'}",
                )
    ax.set_xlabel("planner.accel_max_mps2 (m/s^2)")
    ax.set_ylabel("planned average secrecy (bps/Hz)")
    ax.set_title("The cost of feasibility: plans from rest within the vehicle's limits")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncols=2)
    save(fig, path, dpi=130)
    print("\n| T (s) | model | end | accel_max (m/s^2) | planned | % of no limit |")
    print("|---|---|---|---|---|---|")
    for d, model, rest, a, v, free in table:
        end = "at rest" if rest else "free"
        if v is None:
            print(f"| {d:.0f} | {model} | {end} | {a:g} | too short | - |")
        else:
            print(f"| {d:.0f} | {model} | {end} | {a:g} | {v:.4f} | {100 * v / free:.1f} |")
