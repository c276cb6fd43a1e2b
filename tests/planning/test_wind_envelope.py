"""The wind envelope of the planner's vehicle model (planning/dynamics.py) against dense sampling
and closed forms, and its gust allowance: the "accel" envelope of a gusty wind is the envelope of
the stronger steady wind, the "thrust" bound loses the gust's drag."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from groundstation.drag import G_MPS2, DragLaw
from groundstation.planning.dynamics import (
    AIRSPEED_MARGIN,
    ARDUCOPTER_SITL_DRAG,
    GUST_MARGIN,
    ground_speed_limit_mps,
    problem_in_wind,
    wind_envelope,
)
from groundstation.planning.problem import PlanProblem, wind_ne_mps

TILT30 = math.radians(30.0)


def _sitl_envelope(w, **kw):
    """The envelope of ArduCopter SITL's frame at 30 deg, 8 m/s and 4 m/s^2, in wind ``w``."""
    return wind_envelope(
        vmax_mps=8.0,
        accel_max_mps2=4.0,
        wind_ne_mps=w,
        drag=ARDUCOPTER_SITL_DRAG,
        tilt_max_rad=TILT30,
        **kw,
    )


def _worst_ground_speed(w, v_air: float) -> float:
    """Independent: the least top ground speed over 3601 directions in the steady wind ``w``."""
    return min(
        ground_speed_limit_mps((math.cos(a), math.sin(a)), w, v_air)
        for a in np.linspace(0, 2 * math.pi, 3601)
    )


@pytest.mark.parametrize("wind", [(0.0, 0.0), (3.0, -2.0), (-7.0, 1.0)])
@pytest.mark.parametrize("deg", [0.0, 45.0, 137.0, 200.0, 300.0])
def test_ground_speed_limit_against_dense_sampling(wind, deg):
    v_air = 10.3
    u = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
    s = np.linspace(0.0, 25.0, 250_001)
    ok = np.hypot(s * u[0] - wind[0], s * u[1] - wind[1]) <= v_air
    assert ground_speed_limit_mps(u * 3.0, wind, v_air) == pytest.approx(s[ok].max(), abs=2e-4)


def test_ground_speed_into_and_with_the_wind():
    w = wind_ne_mps(4.0, 0.0)  # from the north: blowing south
    assert ground_speed_limit_mps((1, 0), w, 10.3) == pytest.approx(6.3)  # into it
    assert ground_speed_limit_mps((-1, 0), w, 10.3) == pytest.approx(14.3)  # with it
    assert ground_speed_limit_mps((0, 1), w, 10.3) == pytest.approx(math.sqrt(10.3**2 - 16))
    assert ground_speed_limit_mps((1, 0), (0, 11.0), 10.3) == 0.0  # cannot even hover


@pytest.mark.parametrize("speed", [0.0, 1.0, 4.0, 8.0])
def test_envelope_is_the_worst_direction(speed):
    w = wind_ne_mps(speed, 120.0)
    env = _sitl_envelope(w)
    v_air = ARDUCOPTER_SITL_DRAG.top_airspeed_mps(TILT30)
    worst = _worst_ground_speed(w, AIRSPEED_MARGIN * v_air)
    assert env.vmax_mps == pytest.approx(min(8.0, worst), abs=1e-4)
    # the acceleration the tilt leaves at a hover in that wind, dense check of the drag
    tilt_left = G_MPS2 * math.tan(TILT30) - ARDUCOPTER_SITL_DRAG.accel_mps2(speed)
    assert env.accel_max_mps2 == pytest.approx(min(4.0, tilt_left))
    if speed == 0.0:  # still air: the mission's own bounds
        assert (env.vmax_mps, env.accel_max_mps2) == (8.0, 4.0)
    if speed == 4.0:  # 0.9 * 10.3 - 4
        assert env.vmax_mps == pytest.approx(0.9 * 10.30 - 4.0, abs=0.02)


def test_plan_problem_in_wind():
    p = PlanProblem(
        start_m=(0, 0),
        end_m=(100, 0),
        bs_m=(0, 50),
        bob_m=(50, 0),
        eve_m=(100, 50),
        altitude_m=30,
        duration_s=40,
        slot_s=0.5,
        vmax_mps=8,
        gamma0_per_w=1e7,
        bs_power_w=10,
        avg_power_w=10,
        model="accel",
        accel_max_mps2=4.0,
        end_at_rest=True,
    )
    w = wind_ne_mps(4.0, 0.0)
    env = _sitl_envelope(w)
    q = problem_in_wind(p, w, env)
    assert q.wind_ne_mps == pytest.approx(w)
    assert q.vmax_mps == pytest.approx(env.vmax_mps) and q.vmax_mps < 8.0
    assert q.accel_max_mps2 == pytest.approx(env.accel_max_mps2)
    assert problem_in_wind(p, w).vmax_mps == 8.0  # no envelope: only the wind


def test_linear_law_top_speed_closed_form():
    law = DragLaw(0.3)
    assert law.top_airspeed_mps(math.radians(45)) == pytest.approx(G_MPS2 / 0.3)


def test_learned_wind_is_not_told_to_the_first_plan():
    from pathlib import Path

    from groundstation.mission import MissionError, load_mission
    from groundstation.planning.problem import problem_from_mission

    path = Path(__file__).resolve().parents[2] / "missions" / "paper.toml"
    windy = ["wind.speed_mps=8", "wind.from_deg=120"]
    told = problem_from_mission(load_mission(path, overrides=windy))
    assert told.wind_ne_mps == pytest.approx(wind_ne_mps(8.0, 120.0))
    learned = load_mission(path, overrides=[*windy, "planner.wind=learned"])
    assert learned.wind.speed_mps == 8.0  # the child vehicle still flies in it
    assert problem_from_mission(learned).wind_ne_mps == (0.0, 0.0)
    with pytest.raises(MissionError, match=r"planner\.wind = 'guessed': expected one of"):
        load_mission(path, overrides=["planner.wind=guessed"])


def test_sitl_wind_profile_factor():
    from groundstation.flight.wind_step import profile_factor

    # ArduPilot SITL's square law below SIM_WIND_T_ALT (SIM_WIND_T = 0): 4 m/s is 2.83 at 30 m
    assert 4.0 * profile_factor(30.0, 0.0, 60.0) == pytest.approx(2.8284, abs=1e-4)
    assert profile_factor(90.0, 0.0, 60.0) == 1.0  # above the reference height
    assert profile_factor(30.0, 1.0, 60.0) == 1.0  # SIM_WIND_T = 1: no profile
    assert profile_factor(30.0, None, None) == 1.0  # sim_vehicle: no such parameters


@pytest.mark.parametrize("speed,gust", [(0.0, 1.0), (3.3, 1.6), (5.0, 0.5)])
def test_a_gusty_wind_is_planned_as_the_stronger_wind(speed, gust):
    w = np.array(wind_ne_mps(speed, 120.0))
    env = _sitl_envelope(w, gust_mps=gust)
    # independent: the worst direction's top ground speed (dense) in a steady wind stronger by
    # GUST_MARGIN gusts, at 0.9 of the top air speed
    strong = (speed + GUST_MARGIN * gust) * np.array([math.cos(2.0), math.sin(2.0)])
    worst = _worst_ground_speed(strong, 0.9 * ARDUCOPTER_SITL_DRAG.top_airspeed_mps(TILT30))
    assert env.vmax_mps == pytest.approx(min(8.0, worst), abs=1e-4)
    tilt_left = G_MPS2 * math.tan(TILT30) - ARDUCOPTER_SITL_DRAG.accel_mps2(
        speed + GUST_MARGIN * gust
    )
    assert env.accel_max_mps2 == pytest.approx(min(4.0, tilt_left))
    calm = _sitl_envelope(w)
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
