"""SIM_GUID_SHAPE = 1: GUIDED velocity commands shaped as ArduCopter does, checked against the
real ArduCopter SITL step test (tests/data/arducopter), against the ground station's separate
model of the same law (groundstation/control/arducopter.py) and against the shaper's own limits."""

import csv
import math
from pathlib import Path

import numpy as np

from groundstation.control.arducopter import shape_step
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import GuidedSetpoint, SetpointKind
from sim_vehicle.shaping import ShapedVelocity, shape_horizontal
from sim_vehicle.simulation import PHYSICS_RATE_HZ, Simulation

DATA = Path(__file__).resolve().parent.parent / "data" / "arducopter"


def _fly_step(params: dict, v_cmd_n: float, seconds: float):
    sim = Simulation(ParamStore(params), seed=0)
    ap = sim.autopilot
    ap.set_mode(4, sim.t_s, sim.state)
    ap.arm(True, False, sim.t_s, sim.state)
    ap.takeoff(20.0, sim.t_s, sim.state)
    while sim.state.p_ned_m[2] > -19.5:
        sim.tick()
    for _ in range(300):  # settle the hover
        sim.tick()
    t0, out = sim.t_s, []
    for i in range(int(seconds * PHYSICS_RATE_HZ)):
        if i % 10 == 0:  # a setpoint every 0.1 s, as the step-test tool sends
            sp = GuidedSetpoint(kind=SetpointKind.VELOCITY, v_ned_mps=np.array([v_cmd_n, 0.0, 0.0]))
            ap.setpoint(sp, sim.t_s, sim.state)
        sim.tick()
        out.append((sim.t_s - t0, sim.state.v_ned_mps[0], sim.state.a_cmd_ned_mps2[0]))
    return np.array(out)


def test_shaped_step_matches_arducopter_sitl():
    rows = [
        r for r in csv.DictReader(open(DATA / "accel500_angle4500.csv")) if r["phase"] == "step10"
    ]
    t_sitl = np.array([float(r["t_s"]) for r in rows])
    v_sitl = np.array([float(r["v_n_mps"]) for r in rows])
    t_sitl -= t_sitl[0]
    params = {
        "SIM_GUID_SHAPE": 1,
        "WPNAV_ACCEL": 500.0,
        "PSC_JERK_XY": 5.0,
        "ANGLE_MAX": 4500,
        "PSC_VELXY_I": 1.0,
    }
    r = _fly_step(params, 10.0, t_sitl[-1] + 0.1)
    v_sim = np.interp(t_sitl, r[:, 0], r[:, 1])
    rms = float(np.sqrt(np.mean((v_sim - v_sitl) ** 2)))
    unshaped = _fly_step({"ANGLE_MAX": 4500, "PSC_VELXY_I": 1.0}, 10.0, t_sitl[-1] + 0.1)
    rms_unshaped = float(
        np.sqrt(np.mean((np.interp(t_sitl, unshaped[:, 0], unshaped[:, 1]) - v_sitl) ** 2))
    )
    print(f"step 10 m/s vs SITL: shaped {rms:.3f} m/s, unshaped {rms_unshaped:.3f} m/s")
    assert rms < 0.5  # measured 0.43 m/s (unshaped 1.88)
    assert rms < 0.3 * rms_unshaped


def test_shaper_is_the_ground_stations_model_of_the_law():
    """Two implementations of shape_vel_accel_xy (vectors there, components here) agree."""
    rng = np.random.default_rng(2)
    for _ in range(5000):
        vt, at, cmd = (rng.normal(size=2) * rng.choice([0.01, 1.0, 20.0]) for _ in range(3))
        if rng.random() < 0.05:
            cmd = vt.copy()  # no error
        accel, jerk = float(rng.uniform(1, 10)), float(rng.uniform(0.5, 30))
        dt = float(rng.choice([0.01, 0.1]))
        want_v, want_a = shape_step(vt, at, cmd, accel, jerk, dt)
        got = shape_horizontal(ShapedVelocity(tuple(vt), tuple(at)), tuple(cmd), accel, jerk, dt)
        assert np.allclose(got.v_ne_mps, want_v, rtol=1e-12, atol=1e-12)
        assert np.allclose(got.a_ne_mps2, want_a, rtol=1e-12, atol=1e-12)


def test_shaper_respects_its_limits_and_reaches_the_command():
    accel, jerk, dt = 5.0, 5.0, 0.01
    sh, cmd = ShapedVelocity(), (10.0, -4.0)
    prev_a = (0.0, 0.0)
    for _ in range(3000):  # 30 s: the linear region's time constant is accel / jerk = 1 s
        sh = shape_horizontal(sh, cmd, accel, jerk, dt)
        assert math.hypot(*sh.a_ne_mps2) <= accel * (1 + 1e-12)
        da = math.hypot(sh.a_ne_mps2[0] - prev_a[0], sh.a_ne_mps2[1] - prev_a[1])
        assert da <= jerk * dt * (1 + 1e-12)
        prev_a = sh.a_ne_mps2
    assert np.allclose(sh.v_ne_mps, cmd, atol=1e-6) and np.allclose(sh.a_ne_mps2, 0.0, atol=1e-6)
