"""The ArduCopter flavour's golden trace (tests/data/vehicle/arducopter_wind.npz) is the flavour
the ground station starts, and it sees a change of the frame drag and of the wind profile."""

from __future__ import annotations

import numpy as np
import vehicle_golden as golden
from flavour_steps import flavour_params


def test_the_golden_flight_flies_the_flavour_the_ground_station_starts():
    child = flavour_params()
    for name, value in golden.ARDUCOPTER_FLAVOUR.items():
        assert child[name] == value, name


def test_the_flavour_trace_sees_one_percent_more_frame_drag():
    params = dict(golden.ARDUCOPTER_FLAVOUR)
    try:
        golden.ARDUCOPTER_FLAVOUR["SIM_DRAG_QUAD"] = params["SIM_DRAG_QUAD"] * 1.01
        got = golden.arducopter_wind().recording()
        problems, _ = golden.compare(golden.load("arducopter_wind"), got)
    finally:
        golden.ARDUCOPTER_FLAVOUR.update(params)
    assert any(p.startswith("rows.v_") for p in problems), problems


def test_the_flavour_trace_feels_the_profiled_wind_at_30_m():
    rec = golden.load("arducopter_wind")
    col = {c: i for i, c in enumerate(golden.COLUMNS)}
    rows = rec["rows"]
    t = rows[:, col["t_s"]]
    # 4 m/s from 120 deg at 30 m: sqrt(30 / 60) of it, before the turbulence starts
    w = rows[(t > 17.0) & (t < 43.0)]
    alt = -w[:, col["p_d_m"]]
    speed = np.hypot(w[:, col["wind_n_mps"]], w[:, col["wind_e_mps"]])
    # (the wind of a row is the one sampled at the start of its tick, the altitude its end)
    assert np.allclose(speed, 4.0 * np.sqrt(np.minimum(alt, 60.0) / 60.0), rtol=2e-3)
    # into 8 m/s from the north at 20 m/s, turbulent: at the tilt limit, the top airspeed
    leg = rows[(t > 50.0) & (t < 56.0)]
    air = np.hypot(*(leg[:, col[f"v_{a}_mps"]] - leg[:, col[f"wind_{a}_mps"]] for a in "ne"))
    assert abs(air.mean() - 10.31) < 0.05 * 10.31
    assert np.all(np.hypot(leg[:, col["a_cmd_n_mps2"]], leg[:, col["a_cmd_e_mps2"]]) > 5.6)
