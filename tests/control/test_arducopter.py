"""control.model = "arducopter": the identified shaper model against the SITL data, the linear
prediction against an independent ODE solve, and the MPC flying the nonlinear surrogate."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from groundstation.control.arducopter import (
    ArduCopterPlant,
    ArduCopterResponse,
    mpc_overrides,
    shape_step,
    sqrt_shaped,
)
from groundstation.control.model import lag_prediction_model
from groundstation.control.mpc import MpcConfig, MpcController
from groundstation.control.reference import resample_plan
from groundstation.control.scenarios import paper_like_plan

DATA = Path(__file__).resolve().parent.parent / "data" / "arducopter"
HELD_OUT = ("step5", "rev5", "stop5", "east5", "stopeast")


def _load(name):
    rows = list(csv.DictReader(open(DATA / f"{name}.csv")))
    col = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    phase = np.array([r["phase"] for r in rows])
    keep = phase != "timeout"
    u = np.column_stack([col("u_n_mps"), col("u_e_mps")])[keep]
    v = np.column_stack([col("v_n_mps"), col("v_e_mps")])[keep]
    return col("t_s")[keep], u, v, phase[keep], json.loads((DATA / f"{name}.json").read_text())


@pytest.mark.parametrize(
    "name, top_speed", [("stock", 10.3), ("accel500_angle4500", 15.2), ("accel800_angle4500", 15.2)]
)
def test_identified_model_matches_sitl_on_held_out_steps(name, top_speed):
    # measured 0.150 / 0.161 / 0.154 m/s (accel800 is a whole held-out run); bound: +0.05 m/s
    t, u, v, phase, meta = _load(name)
    p = meta["params"]
    model = ArduCopterResponse(
        accel_max_mps2=p["WPNAV_ACCEL"] / 100.0,
        jerk_max_mps3=p["PSC_JERK_XY"],
        top_speed_mps=top_speed,
    )
    err = model.simulate(t, u, v[0]) - v
    sel = np.isin(phase, HELD_OUT)
    rms = float(np.sqrt(np.mean(np.sum(err[sel] ** 2, axis=1))))
    assert rms < 0.21
    # and it is the model that explains it: the sim_vehicle law (Kp 2, drag 0.3) misses the
    # shaping by several times more (no acceleration limit below the tilt, a drag offset)
    naive = np.empty_like(v)
    naive[0] = v[0]
    for i in range(1, len(t)):
        h = t[i] - t[i - 1]
        naive[i] = naive[i - 1] + h * (2.0 * (u[i - 1] - naive[i - 1]) - 0.3 * naive[i - 1])
    rms_naive = float(np.sqrt(np.mean(np.sum((naive - v)[sel] ** 2, axis=1))))
    assert rms_naive > 3.0 * rms


def test_sitl_settles_on_the_command_below_top_speed():
    # the fact the linear model's "no drag" rests on: ArduCopter's integrator leaves no offset
    t, u, v, phase, _ = _load("accel500_angle4500")
    for ph, target in (("step5", 5.0), ("rev5", -5.0), ("step10", 10.0)):
        last = v[phase == ph][-10:, 0]
        assert abs(last.mean() - target) < 0.05 * abs(target)


def test_sqrt_controller_is_continuous_and_linear_near_zero():
    k, lim, dt = 2.0, 5.0, 1e-3
    edge = lim / k**2
    for e in (edge - 1e-9, edge + 1e-9):
        assert sqrt_shaped(e, k, lim, dt) == pytest.approx(k * edge, rel=1e-6)
    assert sqrt_shaped(0.1, k, lim, dt) == pytest.approx(0.2)
    assert sqrt_shaped(-4.0, k, lim, dt) == pytest.approx(-np.sqrt(2 * lim * (4.0 - edge / 2)))


def test_small_step_is_the_first_order_closed_form():
    # inside the linear regime the shaper is dv/dt = K (u - v), v = du (1 - exp(-K t))
    a_max, j_max, h, du = 2.5, 5.0, 1e-3, 0.05
    k = j_max / a_max
    vt, at = np.zeros(2), np.zeros(2)
    for _ in range(2000):
        vt, at = shape_step(vt, at, np.array([du, 0.0]), a_max, j_max, h)
    exact = du * (1 - np.exp(-k * 2.0))
    assert vt[0] == pytest.approx(exact, rel=k * h * 2)  # explicit Euler: O(K h) relative


def test_large_step_respects_the_acceleration_and_jerk_limits():
    a_max, j_max, h = 5.0, 5.0, 0.01
    vt, at = np.zeros(2), np.zeros(2)
    acc = []
    for i in range(1500):
        u = np.array([30.0, 0.0]) if i < 700 else np.array([-30.0, 10.0])
        vt, at = shape_step(vt, at, u, a_max, j_max, h)
        acc.append(at.copy())
    acc = np.array(acc)
    assert np.linalg.norm(acc, axis=1).max() <= a_max + 1e-9
    assert np.linalg.norm(np.diff(acc, axis=0), axis=1).max() <= j_max * h + 1e-9
    assert np.linalg.norm(acc, axis=1).max() > 0.99 * a_max  # reached: the limit is active


def test_linear_prediction_equals_an_ode_solve_of_the_shaper_linear_regime():
    o = mpc_overrides(5.0, 5.0)
    assert o["model"] == "lag" and o["drag_per_s"] == 0.0 and o["demand_max_mps2"] == 5.0
    k, dt = o["velocity_gain_per_s"], 0.1
    m = lag_prediction_model(dt, k, o["drag_per_s"])
    rng = np.random.default_rng(3)
    z = np.concatenate([rng.normal(size=2) * 10, rng.normal(size=2), rng.normal(size=2)])
    for _ in range(15):
        du = rng.normal(size=2) * 0.3
        u = z[4:] + du
        sol = solve_ivp(
            lambda _t, s, u=u: np.concatenate([s[2:], k * (u - s[2:])]),
            (0, dt),
            z[:4],
            rtol=1e-11,
            atol=1e-12,
        )
        z = m.a @ z + m.b @ du
        assert np.allclose(z[:4], sol.y[:, -1], atol=1e-8)
        assert np.allclose(z[4:], u)


@pytest.mark.parametrize("bad", [(0.0, 5.0), (5.0, -1.0), (float("nan"), 5.0)])
def test_overrides_reject_bad_limits(bad):
    with pytest.raises(ValueError, match="expected a finite number > 0"):
        mpc_overrides(*bad)


def _fly(controller, ref, plant, dt):
    n = controller.config.horizon
    u = np.zeros(2)
    err = []
    for k in range(ref.n_samples - 1):
        x = np.concatenate([plant.p, plant.v, u])
        u = controller.solve(x, ref.ground_window(k, n)).v_cmd_mps
        plant.advance(u, dt)
        err.append(np.linalg.norm(plant.p - ref.p_m[k + 1]))
    return np.array(err)


def test_arducopter_model_tracks_the_surrogate_better_than_the_sim_vehicle_lag_model():
    # WPNAV_ACCEL 500, ANGLE_MAX 4500 (top speed 15.2 m/s); the plan peaks at 11.6 m/s
    dt = 0.1
    t_plan, p_plan = paper_like_plan(duration_s=150.0, start_m=(0.0, 0.0))
    ref = resample_plan(t_plan, p_plan, dt, interpolation="pchip")
    resp = ArduCopterResponse(accel_max_mps2=5.0, jerk_max_mps3=5.0, top_speed_mps=15.2)
    common = dict(
        dt_s=dt,
        horizon=20,
        vmax_mps=15.0,
        accel_max_mps2=5.0,
        time_limit_s=0.0,
        accel_polygon_sides=16,
    )
    ac = MpcController(MpcConfig(**common, **mpc_overrides(5.0, 5.0)))
    lag = MpcController(MpcConfig(**common, model="lag", demand_max_mps2=7.5))
    e_ac = _fly(ac, ref, ArduCopterPlant(resp, p0_ne_m=ref.p_m[0]), dt)
    e_lag = _fly(lag, ref, ArduCopterPlant(resp, p0_ne_m=ref.p_m[0]), dt)
    rmse_ac, rmse_lag = np.sqrt(np.mean(e_ac**2)), np.sqrt(np.mean(e_lag**2))
    print(
        f"tracking RMSE arducopter {rmse_ac:.3f} m, lag(2, 0.3) {rmse_lag:.3f} m, "
        f"max {e_ac.max():.3f} / {e_lag.max():.3f} m"
    )
    # measured 0.017 m vs 0.450 m (max 0.04 vs 0.86 m)
    assert rmse_ac < 0.05
    assert rmse_ac < 0.2 * rmse_lag


def test_mission_key_selects_the_arducopter_model():
    from groundstation.adapters import mpc_config_for
    from groundstation.mission import MissionError, load_mission

    root = Path(__file__).resolve().parents[2]
    m = load_mission(
        root / "missions" / "paper.toml", ["control.model=arducopter", "control.jerk_mps3=4"]
    )
    cfg = mpc_config_for(m)
    assert cfg.model == "lag" and cfg.drag_per_s == 0.0
    assert cfg.velocity_gain_per_s == pytest.approx(4.0 / m.vehicle.accel_max_mps2)
    assert cfg.demand_max_mps2 == m.vehicle.accel_max_mps2
    with pytest.raises(MissionError, match="control.jerk_mps3"):
        load_mission(root / "missions" / "paper.toml", ["control.jerk_mps3=0"])
