"""dynamics.step against closed forms: steady state, first-order transient, limits, ground."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_vehicle.dynamics import G_MPS2, DynamicsParams, VehicleState, step, wrap_pi

DT = 0.01


def fly(state, v_cmd, wind, params, seconds, **kw):
    for _ in range(int(round(seconds / DT))):
        state = step(state, np.asarray(v_cmd, float), np.asarray(wind, float), params, DT, **kw)
    return state


def airborne(v=(0.0, 0.0, 0.0)):
    return VehicleState(p_ned_m=np.array([0.0, 0.0, -50.0]), v_ned_mps=np.array(v), landed=False)


@settings(max_examples=25, deadline=None)
@given(
    vn=st.floats(-8, 8),
    ve=st.floats(-8, 8),
    wn=st.floats(-6, 6),
    we=st.floats(-6, 6),
    kp=st.floats(0.5, 4.0),
    kd=st.floats(0.0, 1.0),
)
def test_steady_velocity_matches_closed_form(vn, ve, wn, we, kp, kd):
    p = DynamicsParams(velocity_gain_per_s=kp, drag_per_s=kd)
    s = fly(airborne(), (vn, ve, 0.0), (wn, we, 0.0), p, 12.0 / (kp + kd) + 1.0)
    expected = (kp * np.array([vn, ve]) + kd * np.array([wn, we])) / (kp + kd)
    assert np.allclose(s.v_ned_mps[:2], expected, atol=1e-3)


def test_transient_is_first_order_with_rate_kp_plus_kdrag():
    p = DynamicsParams()
    lam = p.velocity_gain_per_s + p.drag_per_s
    v_inf = p.velocity_gain_per_s * 4.0 / lam
    s = airborne()
    for k in range(1, 201):
        s = step(s, np.array([4.0, 0.0, 0.0]), np.zeros(3), p, DT)
        exact = v_inf * (1.0 - math.exp(-lam * k * DT))
        assert abs(s.v_ned_mps[0] - exact) < 0.02 * v_inf  # explicit Euler, O(lam dt)


def test_integrator_removes_the_wind_drift():
    p = DynamicsParams(ki_xy_per_s2=1.0)
    s = fly(airborne(), (5.0, 0.0, 0.0), (0.0, 4.0, 0.0), p, 40.0)
    assert np.allclose(s.v_ned_mps[:2], [5.0, 0.0], atol=0.02)


def test_tilt_limits_horizontal_acceleration():
    p = DynamicsParams(angle_max_rad=math.radians(30.0), drag_per_s=0.0)
    s = step(airborne(), np.array([30.0, 0.0, 0.0]), np.zeros(3), p, DT)
    a = s.v_ned_mps[0] / DT
    assert a == pytest.approx(G_MPS2 * math.tan(math.radians(30.0)), rel=1e-9)
    roll, pitch, _ = s.attitude_rad()
    assert pitch == pytest.approx(-math.radians(30.0), rel=1e-9) and abs(roll) < 1e-12


def test_commands_are_clamped_to_vehicle_limits():
    p = DynamicsParams(v_xy_max_mps=10.0, v_up_max_mps=2.0, v_down_max_mps=1.0, drag_per_s=0.0)
    s = fly(airborne(), (30.0, 40.0, -9.0), np.zeros(3), p, 20.0)
    assert np.allclose(s.v_ned_mps, [6.0, 8.0, -2.0], atol=1e-3)


def test_ground_contact_takeoff_and_touchdown():
    p = DynamicsParams()
    ground = VehicleState.on_ground()
    # Wind and horizontal commands do not move a landed vehicle; no lift-off without climb.
    s = fly(ground, (3.0, 0.0, 0.0), (5.0, 5.0, 0.0), p, 1.0)
    assert s.landed and np.all(s.p_ned_m == 0.0)
    s = fly(ground, (0.0, 0.0, -2.0), np.zeros(3), p, 3.0)
    assert not s.landed and s.p_ned_m[2] < -4.0
    s = fly(s, (0.0, 0.0, 2.0), np.zeros(3), p, 10.0)
    assert s.landed and s.p_ned_m[2] == 0.0 and np.all(s.v_ned_mps == 0.0)


def test_disarmed_in_air_falls_and_lands():
    s = fly(airborne(), (0.0, 0.0, 0.0), np.zeros(3), DynamicsParams(), 1.0, motors_on=False)
    assert s.v_ned_mps[2] > 0.9 * G_MPS2 * 0.7
    s = fly(s, (0.0, 0.0, 0.0), np.zeros(3), DynamicsParams(), 20.0, motors_on=False)
    assert s.landed


def test_yaw_tracks_target_with_rate_limit_and_wraps():
    p = DynamicsParams(yaw_rate_max_radps=math.radians(90))
    s = airborne()
    s = fly(s, (0, 0, 0), np.zeros(3), p, 0.5, yaw_target_rad=math.pi)
    assert s.yaw_rad == pytest.approx(math.radians(45.0), abs=1e-9)
    s = fly(s, (0, 0, 0), np.zeros(3), p, 10.0, yaw_target_rad=-3.0)
    assert abs(wrap_pi(s.yaw_rad + 3.0)) < 1e-3
    s = fly(airborne(), (0, 0, 0), np.zeros(3), p, 3.0, yaw_rate_cmd_radps=2.0)  # above the limit
    assert s.yaw_rad == pytest.approx(wrap_pi(math.radians(90) * 3.0), abs=1e-6)


def test_bad_inputs_are_rejected_with_names():
    with pytest.raises(ValueError, match="dt_s"):
        step(airborne(), np.zeros(3), np.zeros(3), DynamicsParams(), 0.0)
    with pytest.raises(ValueError, match="p_ned_m"):
        VehicleState(p_ned_m=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="drag_per_s"):
        DynamicsParams(drag_per_s=-1.0)
    with pytest.raises(ValueError, match="angle_max_rad"):
        DynamicsParams(angle_max_rad=2.0)


def test_step_is_pure():
    s = airborne((1.0, 2.0, 0.0))
    before = (s.p_ned_m.copy(), s.v_ned_mps.copy())
    a = step(s, np.array([3.0, 0, 0]), np.array([1.0, 0, 0]), DynamicsParams(), DT)
    b = step(s, np.array([3.0, 0, 0]), np.array([1.0, 0, 0]), DynamicsParams(), DT)
    assert np.array_equal(a.p_ned_m, b.p_ned_m) and np.array_equal(a.v_ned_mps, b.v_ned_mps)
    assert np.array_equal(s.p_ned_m, before[0]) and np.array_equal(s.v_ned_mps, before[1])
