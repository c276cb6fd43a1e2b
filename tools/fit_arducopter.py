"""Fit the lag, delay and target wind-up of ``ArduCopterResponse`` to the SITL step tests.

    python tools/fit_arducopter.py            # reads tests/data/arducopter/*.csv, writes fit.json

Training, in two stages on the stock and the WPNAV_ACCEL=500 / ANGLE_MAX=4500 runs: lag and
delay on the 2 and 10 m/s steps, reversals and stops (below top speed, the regime the MPC keeps
to); then, with those fixed, the target wind-up on the 30 m/s steps (held at top speed). Held out: their 5 m/s series and east step, and the whole
WPNAV_ACCEL=800 / ANGLE_MAX=4500 run. Acceleration and jerk come from the vehicle's parameters
(WPNAV_ACCEL, PSC_JERK_XY), the top speed from each run's own 30 m/s plateau. Prints and writes
the RMS velocity error (norm of the 2-D error, m/s) per run and phase group.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from groundstation.control.arducopter import ArduCopterResponse

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "arducopter"
RUNS = ("stock", "accel500_angle4500", "accel800_angle4500")
TRAIN_RUNS = RUNS[:2]
GROUPS = {
    "train": ("step2", "rev2", "stop2", "step10", "rev10", "stop10"),
    "top_speed": ("step30", "rev30", "stop30"),
    "held_out_5mps": ("step5", "rev5", "stop5", "east5", "stopeast"),
}


def load(name: str):
    rows = list(csv.DictReader(open(DATA / f"{name}.csv")))
    col = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    u = np.column_stack([col("u_n_mps"), col("u_e_mps")])
    v = np.column_stack([col("v_n_mps"), col("v_e_mps")])
    phase = np.array([r["phase"] for r in rows])
    keep = phase != "timeout"  # setpoints stopped there: not a response to u
    meta = json.loads((DATA / f"{name}.json").read_text())
    return col("t_s")[keep], u[keep], v[keep], phase[keep], meta


def vehicle(meta, v, phase, **fit) -> ArduCopterResponse:
    p = meta["params"]
    top = float(np.abs(v[np.isin(phase, ("step30", "rev30")), 0]).max())
    return ArduCopterResponse(
        accel_max_mps2=p["WPNAV_ACCEL"] / 100.0,
        jerk_max_mps3=p["PSC_JERK_XY"],
        top_speed_mps=round(top, 1),
        **fit,
    )


def rms(model: ArduCopterResponse, t, u, v, phase, group) -> float:
    e = model.simulate(t, u, v[0]) - v
    sel = np.isin(phase, group)
    return float(np.sqrt(np.mean(np.sum(e[sel] ** 2, axis=1))))


def main() -> int:
    data = {n: load(n) for n in RUNS}

    def cost(fit, group):
        errs = [
            rms(vehicle(m, v, ph, **fit), t, u, v, ph, GROUPS[group]) ** 2
            for t, u, v, ph, m in (data[n] for n in TRAIN_RUNS)
        ]
        return float(np.sqrt(np.mean(errs)))

    opts = {"xatol": 1e-3, "fatol": 1e-4, "maxiter": 300}
    res = minimize(
        lambda x: cost({"lag_s": max(x[0], 0.02), "delay_s": max(x[1], 0.0)}, "train"),
        [0.2, 0.1],
        method="Nelder-Mead",
        options=opts,
    )
    fit = {
        "lag_s": round(max(float(res.x[0]), 0.02), 3),
        "delay_s": round(max(float(res.x[1]), 0.0), 3),
    }
    res2 = minimize(
        lambda x: cost({**fit, "windup_mps": max(x[0], 0.0)}, "top_speed"),
        [2.0],
        method="Nelder-Mead",
        options=opts,
    )
    fit["windup_mps"] = round(max(float(res2.x[0]), 0.0), 2)
    out = {
        "fit": fit,
        "train_rms_mps": round(float(res.fun), 3),
        "top_speed_rms_mps": round(float(res2.fun), 3),
        "runs": {},
    }
    for n, (t, u, v, ph, m) in data.items():
        model = vehicle(m, v, ph, **fit)
        first = ArduCopterResponse(
            **{**model.__dict__, "lag_s": 0.02, "delay_s": 0.0, "windup_mps": 0.0}
        )
        out["runs"][n] = {
            "accel_max_mps2": model.accel_max_mps2,
            "jerk_max_mps3": model.jerk_max_mps3,
            "top_speed_mps": model.top_speed_mps,
            "gain_per_s": model.gain_per_s,
            **{f"rms_{g}_mps": round(rms(model, t, u, v, ph, grp), 3) for g, grp in GROUPS.items()},
            **{
                f"rms_{g}_shaper_only_mps": round(rms(first, t, u, v, ph, grp), 3)
                for g, grp in GROUPS.items()
            },
        }
    (DATA / "fit.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
