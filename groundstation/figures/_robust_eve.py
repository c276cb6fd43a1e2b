"""Figures and table of eavesdroppers known only to discs (``figures planner``): the robust
(worst-case) plan against the nominal plan (planned for the centre points), on the paper's
problem (T = 60 s, no vehicle limits) and on the mission with its limits."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from . import draw_problem, pyplot, save

RADII_M = (0.0, 10.0, 25.0, 50.0)
THIRD = ((150.0, 250.0), 15.0)
"""The third suspect of the table: beside the route from Bob to the end, known to 15 m."""
DRAWS = 1000
SEED = 0


def _pair(problem, eves):
    """(robust plan, nominal plan, robust figures, nominal figures) with the same draws."""
    import numpy as np

    from groundstation.planning import plan
    from groundstation.planning.robustness import draw_eves_m, robustness

    pr = dataclasses.replace(problem, eves=eves, eve_m=eves[0][0], objective="worst_case")
    robust = plan(pr)
    naive = plan(dataclasses.replace(pr, objective="nominal"))
    draws = draw_eves_m(pr, DRAWS, np.random.default_rng(SEED))
    rob = robustness(pr, robust.position_m, robust.power_w, draws)
    nom = robustness(pr, naive.position_m, naive.power_w, draws)
    return robust, naive, rob, nom


def _discs(ax, eves) -> None:
    from matplotlib.patches import Circle

    for i, (c, r) in enumerate(eves):
        ax.add_patch(Circle(c, r, color="tab:red", alpha=0.25, lw=0))
        ax.add_patch(Circle(c, r, fill=False, color="tab:red", lw=1.0))
        if i:
            ax.plot(c[0], c[1], "v", color="tab:red", mfc="none", ms=8)


def robust_figures(mission_path: Path, out_dir: Path) -> None:
    """Plan every case, draw the two figures into ``out_dir``, print the table on stdout."""
    from groundstation.mission import load_mission
    from groundstation.planning import problem_from_mission

    paper = problem_from_mission(load_mission(mission_path, ["planner.accel_max_mps2=inf"]))
    limits = problem_from_mission(load_mission(mission_path))
    (c_eve, r_eve), second = paper.eves[0], paper.eves[1]
    cases = []  # (label, problem, eves)
    for r in RADII_M:
        cases.append((f"Eve within {r:g} m", paper, ((c_eve, r),)))
    for r in RADII_M:
        cases.append((f"Eve within {r:g} m + second suspect 10 m", paper, ((c_eve, r), second)))
    cases.append(
        (f"Eve {r_eve:g} m + second 10 m + third 15 m", paper, ((c_eve, r_eve), second, THIRD))
    )
    cases.append((f"the mission: Eve {r_eve:g} m + second 10 m, limits", limits, limits.eves))
    results = {}
    for label, problem, eves in cases:
        results[label] = (problem, eves, *_pair(problem, eves))
        rob, nom = results[label][4], results[label][5]
        print(
            f"  {label}: worst case robust {rob.worst_case_bps_hz:.4f}, "
            f"nominal {nom.worst_case_bps_hz:.4f}",
            file=sys.stderr,
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = pyplot()

    # the trajectories: Eve within 50 m; the mission's two suspects within the vehicle's limits
    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    for ax, label in zip(axes, ("Eve within 50 m", cases[-1][0]), strict=True):
        problem, eves, robust, naive, rob, nom = results[label]
        _discs(ax, eves)
        for r, fig_rb, name, style in (
            (naive, nom, "nominal (centres)", "--"),
            (robust, rob, "robust (worst case)", "-"),
        ):
            q = r.position_m
            (line,) = ax.plot(
                q[:, 0],
                q[:, 1],
                style,
                lw=1.6,
                label=f"{name}: worst case {fig_rb.worst_case_bps_hz:.3f} bps/Hz",
            )
            ax.plot(q[::20, 0], q[::20, 1], ".", color=line.get_color(), ms=5)
        draw_problem(ax, problem)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncols=2)
        ax.set_title(label + " (dots every 10 s)", fontsize=10)
    save(fig, out_dir / "fig_robust_trajectories.png", dpi=130)

    # worst case against Eve's radius, robust vs nominal, one suspect and two; and the gain
    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(15, 4.6))
    series = (
        ("", "tab:blue", "Eve alone", ax0),
        (" + second suspect 10 m", "tab:red", "Eve + a second suspect (10 m)", ax1),
    )
    for suffix, colour, name, ax in series:
        rob = [results[f"Eve within {r:g} m{suffix}"][4].worst_case_bps_hz for r in RADII_M]
        nom = [results[f"Eve within {r:g} m{suffix}"][5].worst_case_bps_hz for r in RADII_M]
        ax.plot(RADII_M, rob, "o-", color=colour, label="robust plan (worst case)")
        ax.plot(RADII_M, nom, "x--", color="k", label="nominal plan (centres)")
        ax.set_title(name, fontsize=10)
        ax.set_ylabel("worst-case average secrecy (bps/Hz)")
        gain = [100 * (x / y - 1) for x, y in zip(rob, nom, strict=True)]
        ax2.plot(RADII_M, gain, "o-", color=colour, label=name)
    ax2.set_title("robust over nominal, worst case", fontsize=10)
    ax2.set_ylabel("gain (%)")
    for ax in (ax0, ax1, ax2):
        ax.set_xlabel("Eve's radius of uncertainty (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("The secrecy a plan can guarantee (the paper's problem, T = 60 s)", fontsize=11)
    save(fig, out_dir / "fig_robust_worst_case_vs_radius.png", dpi=130)

    print(
        "\n| eavesdroppers | worst case: nominal plan | robust plan | gain | Monte-Carlo mean: "
        "nominal / robust | 5th percentile: nominal / robust | at the centres: nominal / robust |"
    )
    print("|---|---|---|---|---|---|---|")
    for label, (_, _, _, _, rob, nom) in results.items():
        gain = 100 * (rob.worst_case_bps_hz / nom.worst_case_bps_hz - 1)
        print(
            f"| {label} | {nom.worst_case_bps_hz:.4f} | {rob.worst_case_bps_hz:.4f} | "
            f"{gain:+.2f} % | {nom.mc_mean_bps_hz:.4f} / {rob.mc_mean_bps_hz:.4f} | "
            f"{nom.mc_p5_bps_hz:.4f} / {rob.mc_p5_bps_hz:.4f} | "
            f"{nom.nominal_bps_hz:.4f} / {rob.nominal_bps_hz:.4f} |"
        )
    print(
        f"wrote {out_dir / 'fig_robust_trajectories.png'} and "
        f"{out_dir / 'fig_robust_worst_case_vs_radius.png'}",
        file=sys.stderr,
    )
