"""The ArduCopter flavour in the wind, in-process, against ArduCopter SITL's measured step table
(tests/data/vehicle/arducopter_sitl_wind_steps.csv, from tools/wind_steps.py) and against the
closed form of its top speed across the wind; PARAM_SET of SIM_WIND_* at run time over UDP."""

from __future__ import annotations

import csv
import math

import pytest
from flavour_steps import (
    SITL_TABLE,
    flavour_params,
    fly_steps,
    relative_error,
    step_plan,
    summarise,
)
from scipy.optimize import brentq
from sim_vehicle_harness import GUIDED, mavlink, running_vehicle

from sim_vehicle.dynamics import G_MPS2

A = mavlink


def sitl_table() -> dict[tuple, tuple[float, float]]:
    with open(SITL_TABLE, newline="") as f:
        return {
            (float(r["wind_mps"]), float(r["wind_from_deg"]), r["rel"], float(r["cmd_mps"])): (
                float(r["top_mps"]),
                float(r["rise_s"]),
            )
            for r in csv.DictReader(f)
        }


def crosswind_top_mps(params: dict[str, float], wind_mps: float) -> float:
    """Facing its track with the wind from the side: the thrust cancels c1 b + c2 |b| b on both
    body axes within g tan(ANGLE_MAX)."""
    c1, c2 = params["SIM_DRAG_COEF"], params["SIM_DRAG_QUAD"]
    a_max = G_MPS2 * math.tan(math.radians(params["ANGLE_MAX"] / 100.0))
    cross = c1 * wind_mps + c2 * wind_mps**2
    return brentq(lambda v: math.hypot(c1 * v + c2 * v * v, cross) - a_max, 0.0, 30.0)


def _check_against_sitl(winds, speeds, step_s, hold_s):
    params = flavour_params()
    got = summarise(fly_steps(params, step_plan(winds, speeds, step_s, hold_s)))
    want = sitl_table()
    assert set(got) <= set(want)
    worst = max(relative_error(top, want[key][0]) for key, (top, _) in got.items())
    assert worst < 0.10, {k: (v[0], want[k][0]) for k, v in got.items()}
    return params, got


def test_top_ground_speed_into_across_and_with_8_mps_is_within_10_percent_of_sitl():
    params, got = _check_against_sitl([(0.0, 0.0), (8.0, 0.0)], [20.0], 14.0, 6.0)
    # and each against its closed form (the flavour's own physics)
    a_max = G_MPS2 * math.tan(math.radians(30.0))
    c1, c2 = params["SIM_DRAG_COEF"], params["SIM_DRAG_QUAD"]
    v_air = (-c1 + math.sqrt(c1 * c1 + 4 * c2 * a_max)) / (2 * c2)
    assert got[(0.0, 0.0, "into", 20.0)][0] == pytest.approx(v_air, rel=0.01)
    assert got[(8.0, 0.0, "into", 20.0)][0] == pytest.approx(v_air - 8.0, rel=0.02)
    assert got[(8.0, 0.0, "with", 20.0)][0] == pytest.approx(v_air + 8.0, rel=0.01)
    assert got[(8.0, 0.0, "across", 20.0)][0] == pytest.approx(
        crosswind_top_mps(params, 8.0), rel=0.01
    )


@pytest.mark.slow
def test_whole_sitl_step_table_within_10_percent():
    """Every step of the table: 0, 4 and 8 m/s, from 0 and 120 deg, 5, 10 and 20 m/s."""
    winds = [(0.0, 0.0), (4.0, 0.0), (4.0, 120.0), (8.0, 0.0), (8.0, 120.0)]
    _, got = _check_against_sitl(winds, [5.0, 10.0, 20.0], 16.0, 8.0)
    assert len(got) == len(sitl_table())


def test_wind_set_at_run_time_by_param_set_over_udp():
    """SIM_WIND_SPD / _DIR / _TURB set by PARAM_SET in flight change the WIND the vehicle reports
    and slow a flavour vehicle flying into it, as on ArduCopter SITL."""
    extra = []
    for name, value in flavour_params().items():
        if not name.startswith(("SIM_GPS1_STAMP",)):
            extra += ["--param", f"{name}={value:g}"]
    with running_vehicle(*extra, "--param", "SIM_WIND_T=1") as (_proc, gcs):
        gcs.heartbeat()
        gcs.command(176, 1, GUIDED)
        gcs.step(1.0)
        ack, _ = gcs.command(400, 1)
        assert ack.result == A.MAV_RESULT_ACCEPTED
        gcs.command(22, 0, 0, 0, 0, 0, 0, 20.0)
        for _ in range(14):
            gcs.heartbeat()
            gcs.step(1.0)
        for name, value in (("SIM_WIND_DIR", 0.0), ("SIM_WIND_SPD", 8.0), ("SIM_WIND_TURB", 1.0)):
            gcs.mav.param_set_send(1, 1, name.encode(), value, A.MAV_PARAM_TYPE_REAL32)
            pv = gcs.wait("PARAM_VALUE", 2.0, cond=lambda m, n=name: m.param_id == n)
            assert pv is not None and pv.param_value == pytest.approx(value)
        winds, speeds = [], []
        for k in range(250):  # 25 s north at 20 m/s, into the wind
            gcs.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 3527, 0, 0, 0, 20.0, 0, 0, 0, 0, 0, 0, 0
            )
            if k % 10 == 0:
                gcs.heartbeat()
            msgs = gcs.step(0.1)
            winds += [m for m in msgs if m.get_type() == "WIND"]
            speeds += [m.vx for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert winds and all(min(w.direction % 360.0, 360.0 - w.direction % 360.0) < 45 for w in winds)
    mean_wind = sum(w.speed for w in winds) / len(winds)
    assert 6.0 < mean_wind < 10.0
    assert len({round(w.speed, 3) for w in winds}) > 3  # turbulence on
    top = sum(speeds[-50:]) / 50
    assert 1.0 < top < 4.0  # SITL: 2.3 m/s in a steady 8 m/s headwind
