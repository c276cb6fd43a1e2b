"""The gust allowance of the wind envelope (planning/dynamics.py): the "accel" envelope of a
gusty wind is the envelope of the stronger steady wind, the "thrust" bound loses the gust's drag."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from groundstation.planning.dynamics import (
    ARDUCOPTER_SITL_DRAG,
    GUST_MARGIN,
    ground_speed_limit_mps,
    problem_in_wind,
    wind_envelope,
)
from groundstation.planning.problem import PlanProblem, wind_ne_mps

TILT30 = math.radians(30.0)


@pytest.mark.parametrize("speed,gust", [(0.0, 1.0), (3.3, 1.6), (5.0, 0.5)])
def test_a_gusty_wind_is_planned_as_the_stronger_wind(speed, gust):
    w = np.array(wind_ne_mps(speed, 120.0))
    env = wind_envelope(
        vmax_mps=8.0,
        accel_max_mps2=4.0,
        wind_ne_mps=w,
        drag=ARDUCOPTER_SITL_DRAG,
        tilt_max_rad=TILT30,
        gust_mps=gust,
    )
    # independent: the worst direction's top ground speed (dense) in a steady wind stronger by
    # GUST_MARGIN gusts, at 0.9 of the top air speed
    strong = (speed + GUST_MARGIN * gust) * np.array([math.cos(2.0), math.sin(2.0)])
    v_air = 0.9 * ARDUCOPTER_SITL_DRAG.top_airspeed_mps(TILT30)
    worst = min(
        ground_speed_limit_mps((math.cos(a), math.sin(a)), strong, v_air)
        for a in np.linspace(0, 2 * math.pi, 3601)
    )
    assert env.vmax_mps == pytest.approx(min(8.0, worst), abs=1e-4)
    tilt_left = 9.80665 * math.tan(TILT30) - ARDUCOPTER_SITL_DRAG.accel_mps2(
        speed + GUST_MARGIN * gust
    )
    assert env.accel_max_mps2 == pytest.approx(min(4.0, tilt_left))
    calm = wind_envelope(
        vmax_mps=8.0, accel_max_mps2=4.0, wind_ne_mps=w, drag=ARDUCOPTER_SITL_DRAG,
        tilt_max_rad=TILT30,
    )  # fmt: skip
    assert env.vmax_mps <= calm.vmax_mps and env.accel_max_mps2 <= calm.accel_max_mps2


def test_thrust_bound_loses_the_gusts_drag():
    p = PlanProblem(
        start_m=(0, 0), end_m=(400, 0), bs_m=(0, 50), bob_m=(200, 0), eve_m=(400, 50),
        altitude_m=100, duration_s=60, slot_s=0.5, vmax_mps=30, gamma0_per_w=1e7,
        bs_power_w=10, avg_power_w=10, model="thrust", accel_max_mps2=9.0, drag_per_s=0.3,
    )  # fmt: skip
    w = wind_ne_mps(8.0, 300.0)
    q = problem_in_wind(p, w, gust_mps=2.0)
    assert q.wind_ne_mps == pytest.approx(w)
    assert q.accel_max_mps2 == pytest.approx(9.0 - 0.3 * GUST_MARGIN * 2.0)
    assert problem_in_wind(p, w).accel_max_mps2 == 9.0  # steady air: only the wind
    accel = dataclasses.replace(p, model="accel", drag_per_s=0.0, accel_max_mps2=4.0)
    assert problem_in_wind(accel, w, gust_mps=2.0).accel_max_mps2 == 4.0  # needs an envelope
