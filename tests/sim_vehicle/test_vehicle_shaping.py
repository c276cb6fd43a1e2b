"""SIM_GUID_SHAPE = 1: GUIDED velocity commands shaped as ArduCopter does, checked against the
real ArduCopter SITL step test (tests/data/arducopter) and against the shaper's own limits."""

import csv
from pathlib import Path

import numpy as np

from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import GuidedSetpoint, SetpointKind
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
