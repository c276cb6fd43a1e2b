"""dynamics.step against closed forms (steady state, first-order transient, limits, ground) and
against scipy's DOP853 integration of the same continuous-time model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sim_vehicle.dynamics import G_MPS2, DynamicsParams, VehicleState, step, wrap_pi

DT = 0.01


def fly(state, v_cmd, wind, params, seconds, dt=DT, **kw):
    for _ in range(int(round(seconds / dt))):
        state = step(state, v_cmd, wind, params, dt, **kw)
    return state


def airborne(v=(0.0, 0.0, 0.0)):
    return VehicleState(p_ned_m=(0.0, 0.0, -50.0), v_ned_mps=v, landed=False)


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
    assert s.landed and s.p_ned_m == (0.0, 0.0, 0.0)
    s = fly(ground, (0.0, 0.0, -2.0), np.zeros(3), p, 3.0)
    assert not s.landed and s.p_ned_m[2] < -4.0
    s = fly(s, (0.0, 0.0, 2.0), np.zeros(3), p, 10.0)
    assert s.landed and s.p_ned_m[2] == 0.0 and s.v_ned_mps == (0.0, 0.0, 0.0)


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
        VehicleState(p_ned_m=(0.0, np.nan, 0.0)).checked()
    with pytest.raises(ValueError, match="p_ned_m"):
        step(VehicleState(p_ned_m=(0.0, 0.0)), np.zeros(3), np.zeros(3), DynamicsParams(), DT)
    with pytest.raises(ValueError, match=r"expected \(3,\)"):
        step(airborne(), np.zeros(2), np.zeros(3), DynamicsParams(), DT)
    with pytest.raises(ValueError, match="expected 3 finite floats"):  # the new state is not
        step(airborne(), (1e308, 0.0, 0.0), (0.0, 0.0, 0.0), DynamicsParams(v_xy_max_mps=1e308), DT)
    with pytest.raises(ValueError, match="drag_per_s"):
        DynamicsParams(drag_per_s=-1.0)
    with pytest.raises(ValueError, match="angle_max_rad"):
        DynamicsParams(angle_max_rad=2.0)


def test_step_is_pure_and_gives_a_state_of_floats():
    s = airborne((1.0, 2.0, 0.0))
    a = step(s, np.array([3.0, 0, 0]), np.array([1.0, 0, 0]), DynamicsParams(), DT)
    b = step(s, (3.0, 0.0, 0.0), [1.0, 0.0, 0.0], DynamicsParams(), DT)
    assert a == b and s == airborne((1.0, 2.0, 0.0))
    for name in ("p_ned_m", "v_ned_mps", "v_err_int_ned_m", "a_cmd_ned_mps2"):
        v = getattr(a, name)
        assert type(v) is tuple and len(v) == 3 and all(type(x) is float for x in v), name


def _continuous(params: DynamicsParams, v_cmd, wind):
    """The module docstring's model as an ODE in (p, v, integral), for scipy (no ground)."""
    kp, ki, kz, kd = (
        params.velocity_gain_per_s,
        params.ki_xy_per_s2,
        params.vertical_velocity_gain_per_s,
        params.drag_per_s,
    )
    c, w = np.asarray(v_cmd, float), np.asarray(wind, float)

    def f(_t, x):
        v, integ = x[3:6], x[6:8]
        e = c[:2] - v[:2]
        a_cmd = np.r_[kp * e + ki * integ, np.clip(kz * (c[2] - v[2]), -5.0, 5.0)]
        return np.r_[v, a_cmd - kd * (v - w), e]

    return f


@pytest.mark.parametrize("ki", [0.0, 0.8])
def test_step_converges_to_the_dop853_solution_at_first_order(ki):
    """Semi-implicit Euler against DOP853 (rtol 1e-11) on the continuous model, without
    saturation: the error at 10 s shrinks ~10x when dt does, and is small at the tick's 10 ms."""
    params = DynamicsParams(ki_xy_per_s2=ki, velocity_gain_per_s=1.5, drag_per_s=0.4)
    v_cmd, wind, v0 = (3.0, -2.0, -0.4), (1.5, 2.5, 0.2), (0.5, 0.0, 0.0)
    t_end = 10.0
    x0 = np.r_[0.0, 0.0, -50.0, v0, 0.0, 0.0]
    ref = solve_ivp(
        _continuous(params, v_cmd, wind), (0.0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-11
    ).y[:, -1]
    errors = []
    for dt in (0.01, 0.001):
        s = fly(airborne(v0), v_cmd, wind, params, t_end, dt=dt)
        errors.append(np.abs(np.r_[s.p_ned_m, s.v_ned_mps] - ref[:6]).max())
    assert errors[0] < 0.05  # m, m/s after 10 s at the simulation's 100 Hz
    print(f"ki {ki}: max |error| {errors[0]:.2e} (dt 10 ms), {errors[1]:.2e} (dt 1 ms)")
    assert 7.0 < errors[0] / errors[1] < 13.0, errors  # first order
