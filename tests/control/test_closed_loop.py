"""Closed loops: the paper's kinematics, a known drift, and the lag vehicle in a crosswind."""

import numpy as np
import pytest

from groundstation.control.model import augmented_model, step, terminal_weight
from groundstation.control.mpc import MpcConfig, MpcController
from groundstation.control.plant import LagVehicle
from groundstation.control.reference import resample_plan
from groundstation.control.scenarios import paper_like_plan

DT_S = 0.1
# No wall-clock limit in these loops: the runs must not depend on the machine's load.
NO_TIME_LIMIT = {"time_limit_s": 0.0}


def _fly_kinematic(controller, ref, *, start_offset_m, drift_mps=None, tell_drift=False):
    n = controller.config.horizon
    x = np.concatenate([ref.p_m[0] + start_offset_m, np.zeros(2)])
    err = np.empty(ref.n_samples - 1)
    for k in range(ref.n_samples - 1):
        sol = controller.solve(x, ref.window(k, n), drift_mps if tell_drift else None)
        assert not sol.fallback_used
        x = step(x, sol.dv_mps, DT_S, drift_mps)  # the paper's model (10), plus the true drift
        err[k] = np.linalg.norm(x[:2] - ref.p_m[k + 1])
    return ref.t_s[1:], err


@pytest.mark.parametrize("horizon", [5, 10, 20])
def test_kinematics_track_the_plan_within_centimetres_after_the_transient(horizon):
    t_plan, p_plan = paper_like_plan(duration_s=60.0)  # peak speed 28 m/s, peak accel 4.3 m/s^2
    ref = resample_plan(t_plan, p_plan, DT_S, interpolation="pchip")
    c = MpcController(MpcConfig(horizon=horizon, **NO_TIME_LIMIT))
    t, err = _fly_kinematic(c, ref, start_offset_m=np.array([3.0, -3.0]))
    assert err[0] > 1.0  # there is a transient
    assert err[t > 15.0].max() < 0.05
    assert np.sqrt(np.mean(err[t > 15.0] ** 2)) < 0.02


def test_a_known_constant_drift_leaves_no_offset_with_the_offset_free_variant():
    t_plan, p_plan = paper_like_plan(duration_s=60.0)
    ref = resample_plan(t_plan, p_plan, DT_S, interpolation="pchip")
    c = MpcController(MpcConfig(horizon=10, **NO_TIME_LIMIT))
    drift = np.array([0.8, -0.5])
    t, err_plain = _fly_kinematic(c, ref, start_offset_m=np.zeros(2), drift_mps=drift)
    c.reset()
    _, err_of = _fly_kinematic(c, ref, start_offset_m=np.zeros(2), drift_mps=drift, tell_drift=True)
    hover = (t > 24.0) & (t < 34.0)  # the plan hovers from 22 s to 38 s
    assert err_plain[hover].min() > 0.5  # the paper's MPC holds a steady offset
    # ... which is the LQR equilibrium: K_q e + K_v (-d) = 0 with K from the Riccati solution
    a_hat, b_hat = augmented_model(DT_S)
    r3 = terminal_weight(a_hat, b_hat, np.eye(4), np.eye(2))
    gain = np.linalg.solve(np.eye(2) + b_hat.T @ r3 @ b_hat, b_hat.T @ r3 @ a_hat)
    offset = np.linalg.solve(gain[:, :2], gain[:, 2:] @ drift)
    assert err_plain[(t > 30.0) & (t < 34.0)] == pytest.approx(np.linalg.norm(offset), abs=1e-3)
    assert err_of[hover].max() < 1e-3
    assert err_of[t > 15.0].max() < 0.05


def _fly_lag(controller, ref, wind_mps, disturbance):
    vehicle = LagVehicle(velocity_gain_per_s=2.0, drag_per_s=0.3, accel_max_mps2=5.0)
    n = controller.config.horizon
    p, v, v_cmd = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    err = np.empty(ref.n_samples - 1)
    for k in range(ref.n_samples - 1):
        d = disturbance(vehicle, v, v_cmd, wind_mps)
        sol = controller.solve(np.concatenate([p, v_cmd]), ref.window(k, n), d)
        v_cmd = sol.v_cmd_mps
        p, v = vehicle.step(p, v, v_cmd, wind_mps, DT_S)
        err[k] = np.linalg.norm(p - ref.p_m[k + 1])
    return ref.t_s[1:], err


def test_lag_vehicle_in_a_crosswind_offset_free_removes_the_lag():
    t_plan, p_plan = paper_like_plan(duration_s=100.0)  # peak 17 m/s: reachable with drag
    ref = resample_plan(t_plan, p_plan, DT_S, interpolation="pchip")
    c = MpcController(MpcConfig(horizon=10, **NO_TIME_LIMIT))
    wind = np.array([0.0, 5.0])  # 5 m/s from the west, across the first leg
    t, plain = _fly_lag(c, ref, wind, lambda veh, v, v_cmd, w: None)
    c.reset()
    _, steady = _fly_lag(c, ref, wind, lambda veh, v, v_cmd, w: veh.steady_drift(v_cmd, w))
    c.reset()
    _, observed = _fly_lag(c, ref, wind, lambda veh, v, v_cmd, w: v - v_cmd)
    hover = (t > 42.0) & (t < 60.0)
    mse = {
        name: float(np.mean(e**2))
        for name, e in (("plain", plain), ("steady", steady), ("observed", observed))
    }
    assert plain[hover].mean() > 0.5  # steady crosswind offset while hovering
    assert steady[hover].max() < 0.01 and observed[hover].max() < 0.01
    assert mse["steady"] < mse["plain"] / 5.0
    assert mse["observed"] < mse["plain"] / 100.0
