"""Autopilot modes in-process (Simulation, no sockets) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from sim_vehicle.modes import Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.simulation import PHYSICS_RATE_HZ, Simulation

KP, KD, KPZ = 2.0, 0.3, 5.0


def airborne(alt_m=30.0, **params) -> Simulation:
    sim = Simulation(ParamStore({"SIM_GPS1_DISABLE": 1, **params}), seed=0)
    ap = sim.autopilot
    assert ap.set_mode(int(Mode.GUIDED), 0.0, sim.state) == 0
    assert ap.arm(True, False, 0.0, sim.state) == 0
    assert ap.takeoff(alt_m, 0.0, sim.state) == 0
    run(sim, alt_m / 4.0 + 6.0)
    assert -sim.state.p_ned_m[2] == pytest.approx(alt_m, abs=0.3)
    return sim


def run(sim: Simulation, seconds: float) -> None:
    for _ in range(int(round(seconds * PHYSICS_RATE_HZ))):
        sim.tick()


def test_loiter_holds_with_the_closed_form_wind_offset():
    sim = airborne(SIM_WIND_SPD=4.0, SIM_WIND_DIR=270.0)  # blows towards +east
    p0 = sim.state.p_ned_m
    sim.autopilot.set_mode(int(Mode.LOITER), sim.t_s, sim.state)
    run(sim, 30.0)
    # v = 0 needs Kp v_cmd + k w = 0, v_cmd = Kpos e  ->  e = -k w / (Kp Kpos), downwind offset.
    offset_e = sim.state.p_ned_m[1] - p0[1]  # LOITER holds where it was entered
    assert offset_e == pytest.approx(KD * 4.0 / (KP * 1.0), abs=0.01)
    assert abs(sim.state.p_ned_m[0] - p0[0]) < 0.01
    assert np.linalg.norm(sim.state.v_ned_mps) < 1e-3


def test_brake_zero_velocity_drifts_with_the_wind():
    sim = airborne(SIM_WIND_SPD=4.0, SIM_WIND_DIR=270.0)
    sim.autopilot.set_mode(int(Mode.BRAKE), sim.t_s, sim.state)
    run(sim, 15.0)
    assert sim.state.v_ned_mps[1] == pytest.approx(KD * 4.0 / (KP + KD), abs=1e-3)


def test_land_descends_fast_then_slow_and_disarms():
    sim = airborne(40.0)
    sim.autopilot.set_mode(int(Mode.LAND), sim.t_s, sim.state)
    run(sim, 6.0)
    assert sim.state.v_ned_mps[2] == pytest.approx(KPZ * 3.0 / (KPZ + KD), abs=1e-3)  # DN 3 m/s
    while -sim.state.p_ned_m[2] > 9.0:
        sim.tick()
    run(sim, 3.0)
    assert sim.state.v_ned_mps[2] == pytest.approx(KPZ * 0.5 / (KPZ + KD), abs=1e-3)  # 0.5 m/s
    run(sim, 30.0)
    assert sim.state.landed and not sim.autopilot.armed


def test_position_target_is_approached_with_wpnav_accel_and_speed():
    sim = airborne(20.0, WPNAV_SPEED=500.0, WPNAV_ACCEL=100.0)
    from sim_vehicle.setpoint import SetpointRequest, decode_setpoint

    sp = decode_setpoint(
        SetpointRequest(frame=1, type_mask=0xDF8, x_m=200.0, y_m=0.0, z_m=-20.0),
        p_ned_m=sim.state.p_ned_m,
        yaw_rad=0.0,
    )
    assert sim.autopilot.setpoint(sp, sim.t_s, sim.state) == "accepted"
    run(sim, 2.0)  # command ramps at 1 m/s^2: 2 m/s after 2 s, the vehicle lags behind
    assert 1.0 < sim.state.v_ned_mps[0] < 2.0
    run(sim, 20.0)  # cruise: command clamped to WPNAV_SPEED 5 m/s
    assert sim.state.v_ned_mps[0] == pytest.approx(KP * 5.0 / (KP + KD), abs=0.01)
    run(sim, 60.0)
    assert abs(sim.state.p_ned_m[0] - 200.0) < 0.1
