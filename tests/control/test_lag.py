"""The lag prediction model (beyond the paper): discretisation, prediction, demand rows, loops."""

import numpy as np
import pytest

from groundstation.control.condensed import build_condensed_qp
from groundstation.control.model import lag_model, lag_prediction_model, lag_steady_velocity
from groundstation.control.mpc import MpcConfig, MpcController, terminal_weight_for
from groundstation.control.plant import LagVehicle
from groundstation.control.reference import Reference, resample_plan
from groundstation.control.scenarios import paper_like_plan

DT_S = 0.1
KP, KD = 2.0, 0.3


def _rk4(p, v, u, w, dt, steps=2000):
    """Independent integration of dp/dt = v, dv/dt = Kp (u - v) - k (v - w)."""

    def f(s):
        return np.concatenate([s[2:], KP * (u - s[2:]) - KD * (s[2:] - w)])

    s, h = np.concatenate([p, v]), dt / steps
    for _ in range(steps):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_lag_model_is_the_exact_zero_order_hold_of_the_velocity_loop():
    a, b, g = lag_model(DT_S, KP, KD)
    rng = np.random.default_rng(3)
    for _ in range(5):
        p, v, u_prev, du, w = (rng.normal(size=2) * s for s in (50.0, 10.0, 10.0, 2.0, 5.0))
        z = np.concatenate([p, v, u_prev])
        nxt = a @ z + b @ du + g @ w
        ref = _rk4(p, v, u_prev + du, w, DT_S)
        assert nxt[:4] == pytest.approx(ref, abs=1e-9)
        assert nxt[4:] == pytest.approx(u_prev + du, abs=1e-12)


def test_lag_model_settles_at_the_closed_form_steady_velocity():
    a, b, g = lag_model(DT_S, KP, KD)
    u, w = np.array([20.0, -3.0]), np.array([1.0, 5.0])
    z = np.concatenate([np.zeros(4), u])
    for _ in range(400):
        z = a @ z + g @ w
    assert z[2:4] == pytest.approx(lag_steady_velocity(u, w, KP, KD), abs=1e-9)
    assert z[2:4] == pytest.approx((KP * u + KD * w) / (KP + KD), abs=1e-9)


def test_lag_prediction_equals_stepping_the_model():
    model = lag_prediction_model(DT_S, KP, KD)
    cfg = MpcConfig(horizon=7, model="lag")
    qp = build_condensed_qp(
        dt_s=DT_S, horizon=7, r1=np.eye(4), r2=np.eye(2), r3=terminal_weight_for(cfg), model=model
    )
    rng = np.random.default_rng(5)
    z0, w = rng.normal(size=6) * 5.0, rng.normal(size=2)
    plan = rng.normal(size=(7, 2))
    pred = qp.predict(z0, plan, w)
    z = z0
    for i in range(7):
        assert pred[i] == pytest.approx(z, abs=1e-9)
        z = model.a @ z + model.b @ plan[i] + model.g @ w
    assert pred[7] == pytest.approx(z, abs=1e-9)


def test_lag_unconstrained_solution_is_the_stacked_least_squares_optimum():
    cfg = MpcConfig(
        horizon=6,
        model="lag",
        vmax_mps=1e4,
        demand_max_mps2=1e5,
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=20000,
        time_limit_s=0.0,
    )
    c = MpcController(cfg)
    rng = np.random.default_rng(8)
    z = np.concatenate([rng.normal(size=2) * 3.0, rng.normal(size=2), rng.normal(size=2)])
    ref = rng.normal(size=(7, 4)) * np.array([3.0, 3.0, 1.0, 1.0])
    w = rng.normal(size=2)
    sol = c.solve(z, ref, w)
    # independent: minimise sum ||W_i (x_i - r_i)||^2 + ||dv||^2 by least squares on stepped rows
    model = lag_prediction_model(DT_S, KP, KD)
    r3 = c.r3
    rows, rhs = [], []
    n = 6
    for i in range(n + 1):
        # x_i = A^i z + sum_j A^{i-1-j} (B dv_j + G w)
        ai = np.linalg.matrix_power(model.a, i)
        fi = np.zeros((6, 2 * n))
        ci = ai @ z
        for j in range(i):
            aij = np.linalg.matrix_power(model.a, i - 1 - j)
            fi[:, 2 * j : 2 * j + 2] = aij @ model.b
            ci = ci + aij @ model.g @ w
        target = np.concatenate([ref[i], np.zeros(2)])
        wt = (
            np.diag([1, 1, 1, 1, 0, 0.0]) if i < n else np.linalg.cholesky(r3 + 1e-15 * np.eye(6)).T
        )
        rows.append(wt @ fi)
        rhs.append(wt @ (target - ci))
    rows.append(np.eye(2 * n))
    rhs.append(np.zeros(2 * n))
    dv = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0].reshape(n, 2)
    assert sol.dv_plan_mps == pytest.approx(dv, abs=1e-5)
    assert c.qp.unconstrained(z, ref, w) == pytest.approx(dv, abs=1e-8)


def test_lag_demand_rows_hold_on_the_predicted_plan():
    cfg = MpcConfig(
        horizon=15,
        model="lag",
        demand_max_mps2=6.0,
        accel_polygon_sides=16,
        vmax_mps=40.0,
        time_limit_s=0.0,
        max_iter=4000,
        eps_abs=1e-6,
        eps_rel=1e-6,
    )
    c = MpcController(cfg)
    # far behind a fast reference: the loop wants to accelerate as hard as it may
    z = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    ref = np.column_stack(
        [np.arange(16) * 3.0 + 50.0, np.zeros(16), np.full(16, 30.0), np.zeros(16)]
    )
    sol = c.solve(z, ref, np.array([0.0, 3.0]))
    assert not sol.fallback_used
    pred = sol.predicted
    commands = pred[1:, 4:6]  # u_k is the u_prev part of state k + 1
    demand = KP * (commands - pred[:-1, 2:4])
    norms = np.linalg.norm(demand, axis=1)
    assert norms.max() <= 6.0 + 1e-3
    assert norms.max() > 0.9 * 6.0  # the rows are active: the loop is driven at the limit
    assert np.linalg.norm(np.diff(np.vstack([z[4:], commands]), axis=0), axis=1).max() <= (
        cfg.dv_max_mps + 1e-9
    )


def _fly(c, ref, vehicle, wind, *, lag, tell_wind):
    n = c.config.horizon
    p, v, u = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    err = np.empty(ref.n_samples - 1)
    for k in range(ref.n_samples - 1):
        if lag:
            sol = c.solve(
                np.concatenate([p, v, u]), ref.ground_window(k, n), wind if tell_wind else None
            )
        else:
            sol = c.solve(np.concatenate([p, u]), ref.window(k, n))
        u = sol.v_cmd_mps
        p, v = vehicle.step(p, v, u, wind, DT_S)
        err[k] = np.linalg.norm(p - ref.p_m[k + 1])
    return ref.t_s[1:], err


def test_lag_model_tracks_the_velocity_loop_far_better_than_the_paper_model():
    t_plan, p_plan = paper_like_plan(duration_s=100.0)  # peak 17 m/s
    ref = resample_plan(t_plan, p_plan, DT_S, interpolation="pchip")
    veh = LagVehicle(velocity_gain_per_s=KP, drag_per_s=KD, accel_max_mps2=9.8, clip_demand=True)
    wind = np.array([0.0, 5.0])
    common = dict(horizon=10, vmax_mps=40.0, accel_max_mps2=8.0, time_limit_s=0.0)
    paper = MpcController(MpcConfig(**common))
    lag = MpcController(
        MpcConfig(**common, model="lag", demand_max_mps2=12.0, accel_polygon_sides=16)
    )
    t, e_paper = _fly(paper, ref, veh, wind, lag=False, tell_wind=False)
    _, e_still = _fly(lag, ref, veh, wind, lag=True, tell_wind=False)
    lag.reset()
    _, e_lag = _fly(lag, ref, veh, wind, lag=True, tell_wind=True)
    hover = (t > 42.0) & (t < 60.0)
    assert np.mean(e_lag**2) < np.mean(e_paper**2) / 20.0
    assert e_lag[hover].max() < 0.03  # knows the wind: no offset beyond the solver tolerance
    assert e_still[hover].min() > 0.3  # assumes still air: a steady offset
    assert e_paper[hover].min() > 0.3


def test_ground_window_is_the_central_velocity_and_holds_the_end():
    t = np.arange(5) * 0.1
    p = np.column_stack([[0.0, 1.0, 3.0, 6.0, 6.0], np.zeros(5)])
    v = np.zeros((5, 2))
    v[:-1] = np.diff(p, axis=0) / 0.1
    ref = Reference(t_s=t, p_m=p, v_mps=v)
    w = ref.ground_window(0, 6)
    assert w[:, 0] == pytest.approx([0, 1, 3, 6, 6, 6, 6])
    assert w[:, 2] == pytest.approx([10, 15, 25, 15, 0, 0, 0])
    with pytest.raises(ValueError, match="ground_window"):
        ref.ground_window(-1, 3)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("model", "kinematic"),
        ("disturbance", "wind"),
        ("drag_per_s", -0.1),
        ("velocity_gain_per_s", 0.0),
        ("demand_max_mps2", float("nan")),
    ],
)
def test_config_rejects_bad_model_fields(field, value):
    with pytest.raises(ValueError, match=field):
        MpcConfig(**{field: value})


def test_lag_controller_rejects_a_paper_sized_state():
    c = MpcController(MpcConfig(horizon=5, model="lag"))
    with pytest.raises(ValueError, match=r"x_hat.*\(6,\)"):
        c.solve(np.zeros(4), np.zeros((6, 4)))
