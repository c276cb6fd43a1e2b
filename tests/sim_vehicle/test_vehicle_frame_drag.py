"""The ArduCopter flavour's frame drag and wind profile (dynamics.quad_drag_ne, wind.profile_scale)
against closed forms: the tilt-limited top airspeed in still air, into and with the wind; the
per-body-axis drag against a rotation matrix; SITL's square-law wind profile. Across the wind:
tests/sim_vehicle/test_vehicle_flavour_wind.py (it needs the GUIDED position target)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_vehicle.dynamics import G_MPS2, DynamicsParams, VehicleState, quad_drag_ne, step
from sim_vehicle.params import ParamStore
from sim_vehicle.shaping import ShapedVelocity, hold_at_limit, position_error_max_m
from sim_vehicle.simulation import Simulation, dynamics_params_from
from sim_vehicle.wind import profile_scale, wind_from_to_ned

# the flavour's physics (groundstation/vehicle_child.py, docs/vehicle.md)
C1, C2 = 0.264, 0.0276
FLAVOUR = DynamicsParams(
    velocity_gain_per_s=2.0,
    ki_xy_per_s2=1.0,
    drag_per_s=C1,
    drag_quad_per_m=C2,
    angle_max_rad=math.radians(30.0),
    v_xy_max_mps=40.0,
    arducopter_accel_limit=True,
)
A_MAX = G_MPS2 * math.tan(math.radians(30.0))


def hold(v_cmd, wind, params=FLAVOUR, seconds=40.0, yaw=0.0):
    s = VehicleState(p_ned_m=(0.0, 0.0, -70.0), yaw_rad=yaw, landed=False)
    for _ in range(int(seconds / 0.01)):
        s = step(s, v_cmd, wind, params, 0.01)
    return s


def test_quadratic_drag_per_body_axis_against_a_rotation_matrix():
    rng = np.random.default_rng(4)
    for _ in range(50):
        air = rng.normal(size=2) * 8
        yaw = rng.uniform(-math.pi, math.pi)
        r = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        b = r.T @ air
        want = r @ (0.03 * np.abs(b) * b)
        assert np.allclose(quad_drag_ne(*air, yaw, 0.03), want, rtol=1e-12, atol=1e-12)
    # along a body axis it is k v^2; at 45 deg to both axes 1/sqrt(2) of that
    assert quad_drag_ne(10.0, 0.0, 0.0, 0.03) == pytest.approx((3.0, 0.0))
    d = quad_drag_ne(10.0, 0.0, math.pi / 4, 0.03)
    assert math.hypot(*d) == pytest.approx(3.0 / math.sqrt(2.0))


def test_still_air_top_speed_is_where_drag_meets_the_tilt_limit():
    v_top = (-C1 + math.sqrt(C1 * C1 + 4 * C2 * A_MAX)) / (2 * C2)
    assert v_top == pytest.approx(10.31, abs=0.02)  # ArduCopter SITL at ANGLE_MAX 3000: 10.3
    s = hold((30.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert s.v_ned_mps[0] == pytest.approx(v_top, rel=2e-3)
    assert math.hypot(*s.a_cmd_ned_mps2[:2]) == pytest.approx(A_MAX, rel=1e-9)


@pytest.mark.parametrize("wind_mps", [4.0, 8.0])
def test_headwind_and_tailwind_shift_the_top_ground_speed_by_the_wind(wind_mps):
    v_top = (-C1 + math.sqrt(C1 * C1 + 4 * C2 * A_MAX)) / (2 * C2)
    into = hold((30.0, 0.0, 0.0), wind_from_to_ned(wind_mps, 0.0))  # flying north, wind from N
    assert into.v_ned_mps[0] == pytest.approx(v_top - wind_mps, rel=5e-3)
    down = hold((30.0, 0.0, 0.0), wind_from_to_ned(wind_mps, 180.0))
    assert down.v_ned_mps[0] == pytest.approx(v_top + wind_mps, rel=5e-3)


def test_below_the_limit_the_integrator_leaves_no_offset_in_wind():
    s = hold((5.0, 0.0, 0.0), wind_from_to_ned(4.0, 0.0))
    assert s.v_ned_mps[0] == pytest.approx(5.0, abs=0.01)
    # and the tilt it needs is the drag at 9 m/s airspeed
    assert s.a_cmd_ned_mps2[0] == pytest.approx(C1 * 9.0 + C2 * 81.0, rel=1e-3)


def test_default_vehicle_has_no_quadratic_drag_and_no_wind_profile():
    store = ParamStore()
    assert dynamics_params_from(store).drag_quad_per_m == 0.0
    assert Simulation(store).wind.profile_alt_m is None


def test_square_law_wind_profile_as_arducopter_sitl():
    assert profile_scale(60.0, 60.0) == 1.0 and profile_scale(120.0, 60.0) == 1.0
    assert profile_scale(30.0, 60.0) == pytest.approx(math.sqrt(0.5))
    assert profile_scale(15.0, 60.0) == pytest.approx(0.5)
    assert profile_scale(-1.0, 60.0) == 0.0
    sim = Simulation(ParamStore({"SIM_WIND_SPD": 8.0, "SIM_WIND_DIR": 90.0, "SIM_WIND_T": 0}))
    sim.state = VehicleState(p_ned_m=(0.0, 0.0, -30.0), landed=False)
    sim.tick()
    assert np.allclose(sim.wind_ned_mps, (0.0, -8.0 * math.sqrt(0.5), 0.0), atol=1e-12)
    sim.params.set("SIM_WIND_T", 1)  # at run time, as a PARAM_SET does
    sim.tick()
    assert sim.wind_ned_mps[1] == pytest.approx(-8.0)


def test_position_target_leash_and_hold_at_the_limit():
    # inv_sqrt_controller: 10 m/s at 5 m/s^2 with gain 1: 10^2 / (2 5) + 5 / 2 = 12.5 m
    assert position_error_max_m(10.0, 5.0, 1.0) == pytest.approx(12.5)
    assert position_error_max_m(2.0, 5.0, 1.0) == pytest.approx(2.0)  # linear: v / kp
    prev = ShapedVelocity((10.0, 0.0), (1.0, 0.0))
    new = ShapedVelocity((10.01, 0.0), (1.0, 0.0))
    # not limited: the target moves v dt + a dt^2 / 2, the velocity as shaped
    sh, pt = hold_at_limit(prev, new, (2.0, 0.0), (0.0, 0.0), (9.0, 0.0), (0.0, 0.0), 1.0, 0.01)
    assert pt == pytest.approx((2.0 + 0.1 + 0.5e-4, 0.0)) and sh == new
    # limited north with the target ahead: neither moves on
    sh, pt = hold_at_limit(prev, new, (2.0, 0.0), (0.0, 0.0), (9.0, 0.0), (5.6, 0.0), 1.0, 0.01)
    assert pt == (2.0, 0.0) and sh.v_ne_mps == (10.0, 0.0)
    # the leash: the target is pulled back to error_max from the vehicle
    _, pt = hold_at_limit(
        prev, new, (30.0, 0.0), (0.0, 0.0), (9.0, 0.0), (0.0, 0.0), 1.0, 0.01, 12.5
    )
    assert pt == pytest.approx((12.5, 0.0))
