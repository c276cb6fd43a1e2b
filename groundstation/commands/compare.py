"""``groundstation compare A.rrd B.rrd``: two flights side by side (table, overlay plot PNG)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import fail, format_figure

NAME = "compare"
HELP = "compare two flight recordings: a table of their figures and an overlay plot (PNG)"

ROWS = (
    "status",
    "tracking_rmse_m",
    "tracking_mse_m2",
    "estimate_rmse_m",
    "ekf_rmse_m",
    "ekf_nees_mean",
    "avg_secrecy_planned_bps_hz",
    "avg_secrecy_flown_bps_hz",
    "mission_ticks",
    "setpoints_sent",
    "telemetry_received",
    "link_loss_ratio",
    "telemetry_age_median_s",
    "sim_s",
    "wall_s",
    "recording_cost_fraction",
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("a", type=Path, metavar="A.rrd", help="the first recording")
    p.add_argument("b", type=Path, metavar="B.rrd", help="the second recording")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="overlay.png",
        help="overlay plot (tracks, tracking error, secrecy per slot); default: compare.png "
        "beside A; never overwritten",
    )


def table(fa: dict, fb: dict, names: tuple[str, str]) -> str:
    """The figures of two flights, one per line, with B - A for numbers."""
    lines = [f"{'figure':<28} {names[0]:>16} {names[1]:>16} {'B - A':>12}"]
    for k in ROWS:
        a, b = fa.get(k), fb.get(k)
        d = ""
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
            d = format_figure(float(b) - float(a))
        lines.append(f"{k:<28} {format_figure(a):>16} {format_figure(b):>16} {d:>12}")
    return "\n".join(lines)


def overlay_png(ra, rb, names: tuple[str, str], out: Path) -> None:
    """Top-down tracks with the scene, tracking error and flown secrecy per slot, both flights."""
    from ..figures import pyplot
    from ..telemetry.replay import mission_of

    plt = pyplot()

    fig, ax = plt.subplots(1, 3, figsize=(16, 5))
    m = mission_of(ra)
    for label, key in (("BS", "bs_m"), ("Bob", "bob_m"), ("Eve", "eve_m")):
        n, e = getattr(m.scene, key)
        ax[0].plot(e, n, "k^", ms=8)
        ax[0].annotate(label, (e, n), textcoords="offset points", xytext=(5, 5))
    slots = ra.static.get("plan/slots", {})
    if slots:
        ax[0].plot(slots["east_m"], slots["north_m"], ":", color="0.5", label="plan (A)")
    for rec, name, color in ((ra, names[0], "tab:blue"), (rb, names[1], "tab:orange")):
        if "truth/position_ned_m" in rec.series:
            p = rec["truth/position_ned_m"].array().reshape(-1, 3)
            ax[0].plot(
                p[:, 1],
                p[:, 0],
                color=color,
                label=f"{name} truth" + (" (plan dotted)" if name == "A" else ""),
            )
        if "metrics/tracking_error_m" in rec.series:
            s = rec["metrics/tracking_error_m"]
            t0 = s.t_s[0] if len(s.t_s) else 0.0
            ax[1].plot(s.t_s - t0, s.array(), color=color, label=name)
        for ent, style in (("secrecy/flown_bps_hz", "-"), ("secrecy/planned_bps_hz", "--")):
            if ent in rec.series and len(rec[ent].t_s):
                s = rec[ent]
                ax[2].plot(
                    s.t_s - s.t_s[0],
                    s.array(),
                    style,
                    color=color,
                    label=f"{name} {ent.split('/')[1].split('_')[0]}",
                )
    ax[0].set(xlabel="east (m)", ylabel="north (m)", title="tracks (top-down)", aspect="equal")
    ax[1].set(xlabel="time since first tick (s)", ylabel="m", title="tracking error")
    ax[2].set(xlabel="time since mission start (s)", ylabel="bps/Hz", title="secrecy rate")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "xb") as f:  # exclusive: never overwrite
        fig.savefig(f, format="png", dpi=90)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from ..telemetry.replay import RecordingError, flight_metrics, load

    try:
        ra, rb = load(args.a), load(args.b)
        fa, fb = flight_metrics(ra), flight_metrics(rb)
    except RecordingError as e:
        return fail(e)
    names = ("A", "B")
    print(f"A: {args.a}\nB: {args.b}")
    print(table(fa, fb, names))
    out = args.out or args.a.parent / "compare.png"
    if out.exists():
        return fail(FileExistsError(f"--out {str(out)!r} exists: not overwritten"))
    overlay_png(ra, rb, names, out)
    print(f"overlay: {out}")
    return 0
