"""MPC tracking with control.model = "arducopter" on sim_vehicle configured ArduCopter-like
(SIM_GUID_SHAPE 1, WPNAV_ACCEL 500, PSC_JERK_XY 5, ANGLE_MAX 4500, PSC_VELXY_I 1), in process,
the true state as the estimate (this measures the controller, not the EKF)."""

import numpy as np
import pytest

from groundstation.control.arducopter import mpc_overrides
from groundstation.control.mpc import MpcConfig, MpcController
from groundstation.control.reference import resample_plan
from groundstation.control.scenarios import paper_like_plan
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import GuidedSetpoint, SetpointKind
from sim_vehicle.simulation import PHYSICS_RATE_HZ, Simulation

DT_S = 0.1
ARDUCOPTER_LIKE = {
    "SIM_GUID_SHAPE": 1,
    "WPNAV_ACCEL": 500.0,
    "PSC_JERK_XY": 5.0,
    "ANGLE_MAX": 4500,
    "PSC_VELXY_I": 1.0,
    "SIM_GPS1_NOISE": 0.0,
}


def _fly(controller, ref, params):
    sim = Simulation(ParamStore(params), seed=0)
    ap = sim.autopilot
    ap.set_mode(4, sim.t_s, sim.state)
    ap.arm(True, False, sim.t_s, sim.state)
    ap.takeoff(30.0, sim.t_s, sim.state)
    while sim.state.p_ned_m[2] > -29.5:
        sim.tick()
    offset = ref.p_m[0] - sim.state.p_ned_m[:2]  # the plan starts where the vehicle is
    n, u, err = controller.config.horizon, np.zeros(2), []
    per = int(round(DT_S * PHYSICS_RATE_HZ))
    for k in range(ref.n_samples - 1):
        s = sim.state
        x = np.concatenate([s.p_ned_m[:2] + offset, s.v_ned_mps[:2], u])
        if controller.config.model == "paper":
            x = np.concatenate([x[:2], u])
            u = controller.solve(x, ref.window(k, n)).v_cmd_mps
        else:
            u = controller.solve(x, ref.ground_window(k, n)).v_cmd_mps
        sp = GuidedSetpoint(kind=SetpointKind.VELOCITY, v_ned_mps=np.array([u[0], u[1], 0.0]))
        ap.setpoint(sp, sim.t_s, sim.state)
        for _ in range(per):
            sim.tick()
        err.append(np.linalg.norm(sim.state.p_ned_m[:2] + offset - ref.p_m[k + 1]))
    return np.array(err)


@pytest.mark.parametrize("duration_s, bound_m", [(150.0, 0.07), (100.0, 0.15)])
def test_arducopter_model_tracks_arducopter_like_sim_vehicle(duration_s, bound_m):
    # plan peaks 11.6 m/s (150 s) and 17.4 m/s (100 s). Measured RMSE arducopter / lag(2, 0.3)
    # / paper: 0.042 / 0.515 / 0.342 m and 0.095 / 0.786 / 0.787 m; bounds: measured + ~60 %
    t_plan, p_plan = paper_like_plan(duration_s=duration_s)
    ref = resample_plan(t_plan, p_plan, DT_S, interpolation="pchip")
    common = dict(
        dt_s=DT_S,
        horizon=20,
        vmax_mps=30.0,
        accel_max_mps2=5.0,
        time_limit_s=0.0,
        accel_polygon_sides=16,
    )
    rmse = {}
    for name, extra in (
        ("arducopter", mpc_overrides(5.0, 5.0)),
        ("lag", {"model": "lag", "demand_max_mps2": 7.5}),
        ("paper", {"model": "paper", "accel_polygon_sides": 8}),
    ):
        cfg = MpcConfig(**{**common, **extra})
        e = _fly(MpcController(cfg), ref, ARDUCOPTER_LIKE)
        rmse[name] = float(np.sqrt(np.mean(e**2)))
    print(
        f"{duration_s:.0f} s plan, tracking RMSE m: "
        + ", ".join(f"{k} {v:.3f}" for k, v in rmse.items())
    )
    assert rmse["arducopter"] < bound_m
    assert rmse["arducopter"] < 0.5 * min(rmse["lag"], rmse["paper"])
