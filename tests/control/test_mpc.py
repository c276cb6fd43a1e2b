"""MpcController: closed form, independent solver, statuses, fallbacks, validation."""

import casadi as ca
import numpy as np
import osqp
import pytest

from groundstation.control.model import augmented_model
from groundstation.control.mpc import (
    MpcConfig,
    MpcController,
    SolveStatus,
    map_osqp_status,
)
from groundstation.control.plant import LagVehicle
from groundstation.control.reference import resample_plan
from groundstation.control.scenarios import paper_like_plan
from tests.control.conftest import random_feasible_instance


def _cost(controller, x_hat, ref, plan, d=None):
    u = np.asarray(plan).reshape(-1)
    return float(u @ controller.qp.h @ u + controller.qp.gradient(x_hat, ref, d) @ u)


class _QpOases:
    """Independent reference: qpOASES (active set) on the DENSE condensed form, no lifting."""

    def __init__(self, controller):
        self.c = controller
        n = controller.config.horizon
        cons = controller.constraints
        self.a = cons.check_matrix
        kv, kd = cons.speed_normals.shape[0], cons.accel_normals.shape[0]
        self.b = np.concatenate(
            [np.full(n * kv, cons.vmax_imposed_mps), np.full(n * kd, cons.dv_imposed_mps)]
        )
        self.solver = ca.conic(
            "ref",
            "qpoases",
            {"h": ca.Sparsity.dense(2 * n, 2 * n), "a": ca.Sparsity.dense(*self.a.shape)},
            {"printLevel": "none", "error_on_fail": True},
        )

    def __call__(self, x_hat, ref, d=None):
        off = self.c.constraints.check_v_prev @ x_hat[2:]
        res = self.solver(
            h=2.0 * self.c.qp.h,
            g=self.c.qp.gradient(x_hat, ref, d),
            a=self.a,
            lba=-self.b - off,
            uba=self.b - off,
        )
        return np.array(res["x"]).reshape(-1, 2)


def test_unconstrained_solution_equals_the_closed_form():
    config = MpcConfig(
        horizon=15,
        vmax_mps=1e4,
        accel_max_mps2=1e5,
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=20000,
        time_limit_s=0.0,
    )
    c = MpcController(config)
    rng = np.random.default_rng(11)
    for _ in range(10):
        x_hat = np.concatenate([rng.normal(size=2) * 10, rng.normal(size=2)])
        ref = rng.normal(size=(16, 4)) * 10
        sol = c.solve(x_hat, ref)
        assert sol.status is SolveStatus.SOLVED and not sol.fallback_used
        closed = -np.linalg.solve(c.qp.h, c.qp.gradient(x_hat, ref)) / 2.0
        np.testing.assert_allclose(sol.dv_plan_mps.reshape(-1), closed, atol=1e-6)
        np.testing.assert_allclose(sol.v_cmd_mps, x_hat[2:] + closed[:2], atol=1e-6)


@pytest.mark.parametrize("horizon", [1, 5, 20])
def test_unconstrained_first_move_is_the_lqr_gain_thanks_to_r3(horizon):
    """With R3 from (24), the horizon-N1 cost-to-go is exact: dv_0 = -K e_0 for any N1."""
    c = MpcController(MpcConfig(horizon=horizon))
    a_hat, b_hat = augmented_model(0.1)
    gain = np.linalg.solve(np.eye(2) + b_hat.T @ c.r3 @ b_hat, b_hat.T @ c.r3 @ a_hat)
    rng = np.random.default_rng(horizon)
    for _ in range(5):
        hover = np.concatenate([rng.normal(size=2) * 10, np.zeros(2)])  # an equilibrium
        ref = np.tile(hover, (horizon + 1, 1))
        x_hat = hover + rng.normal(size=4)
        dv0 = c.qp.unconstrained(x_hat, ref)[0]
        np.testing.assert_allclose(dv0, -gain @ (x_hat - hover), atol=1e-9)


@pytest.mark.parametrize("with_drift", [False, True])
def test_constrained_solution_matches_qpoases_on_random_feasible_instances(with_drift):
    config = MpcConfig(
        horizon=10,
        vmax_mps=3.0,
        accel_max_mps2=2.0,
        eps_abs=1e-8,
        eps_rel=1e-8,
        max_iter=100000,
        time_limit_s=0.0,
    )
    c = MpcController(config)
    reference = _QpOases(c)
    rng = np.random.default_rng(2024 + with_drift)
    active = 0
    for _ in range(40):
        x_hat, ref = random_feasible_instance(rng, c)
        d = rng.normal(size=2) if with_drift else None
        c.reset()
        sol = c.solve(x_hat, ref, d)
        assert sol.status is SolveStatus.SOLVED and not sol.fallback_used
        plan_ref = reference(x_hat, ref, d)
        j_ref = _cost(c, x_hat, ref, plan_ref, d)
        np.testing.assert_allclose(sol.dv_plan_mps, plan_ref, atol=1e-5)
        assert abs(_cost(c, x_hat, ref, sol.dv_plan_mps, d) - j_ref) <= 1e-6 * max(1.0, abs(j_ref))
        unconstrained = c.qp.unconstrained(x_hat, ref, d)
        active += np.abs(unconstrained - plan_ref).max() > 1e-3
    assert active >= 30  # the instances really exercise the constraints


def test_default_tolerances_are_close_to_the_exact_optimum():
    c = MpcController(MpcConfig(horizon=20, vmax_mps=3.0, accel_max_mps2=2.0))
    reference = _QpOases(c)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x_hat, ref = random_feasible_instance(rng, c)
        c.reset()
        sol = c.solve(x_hat, ref)
        if sol.fallback_used:  # a cold start may hit the iteration limit; covered elsewhere
            continue
        plan_ref = reference(x_hat, ref)
        j_ref = _cost(c, x_hat, ref, plan_ref)
        assert _cost(c, x_hat, ref, sol.dv_plan_mps) <= j_ref + 1e-2 * max(1.0, abs(j_ref))
        np.testing.assert_allclose(sol.dv_mps, plan_ref[0], atol=0.05)


def test_two_controllers_fed_the_same_steps_give_the_same_answers_and_counts():
    """Lockstep determinism: no wall-clock limit, a fixed rho-adaptation interval, so the same
    inputs give the same OSQP iterates; every step is an OSQP solve, counted."""
    config = MpcConfig(horizon=10, vmax_mps=4.0, accel_max_mps2=3.0, time_limit_s=0.0)
    a_ctl, b_ctl = MpcController(config), MpcController(config)
    rng = np.random.default_rng(9)
    for _ in range(15):
        x_hat, ref = random_feasible_instance(rng, a_ctl)
        a, b = a_ctl.solve(x_hat, ref), b_ctl.solve(x_hat, ref)
        assert a.status is b.status and a.iterations == b.iterations > 0
        np.testing.assert_array_equal(a.dv_plan_mps, b.dv_plan_mps)
    assert a_ctl.steps == a_ctl.osqp_solves == 15
    assert a_ctl.fallbacks == b_ctl.fallbacks


def test_predicted_trajectory_is_the_plan_stepped_forward():
    c = MpcController(MpcConfig(horizon=8, vmax_mps=3.0))
    rng = np.random.default_rng(1)
    x_hat, ref = random_feasible_instance(rng, c)
    d = np.array([0.3, -0.2])
    sol = c.solve(x_hat, ref, d)
    x = x_hat.copy()
    np.testing.assert_array_equal(sol.predicted[0], x_hat)
    for i, dv in enumerate(sol.dv_plan_mps):
        v = x[2:] + dv
        x = np.concatenate([x[:2] + 0.1 * (v + d), v])
        np.testing.assert_allclose(sol.predicted[i + 1], x, atol=1e-10)


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ({"max_iter": 1}, SolveStatus.MAX_ITER),
        ({"time_limit_s": 1e-9}, SolveStatus.TIME_LIMIT),
    ],
)
def test_iteration_and_time_limits_fall_back_to_the_clipped_unconstrained_step(overrides, expected):
    config = MpcConfig(
        horizon=10,
        vmax_mps=3.0,
        accel_max_mps2=2.0,
        check_termination=1,
        accept_feasible_iterate=False,
        **overrides,
    )
    c = MpcController(config)
    rng = np.random.default_rng(3)
    x_hat, ref = random_feasible_instance(rng, c)
    sol = c.solve(x_hat, ref)
    assert sol.status is expected and sol.fallback_used
    radius_dv = c.constraints.dv_imposed_mps
    radius_v = c.constraints.vmax_imposed_mps
    # independent recomputation of the documented fallback
    dv = -np.linalg.solve(c.qp.h, c.qp.gradient(x_hat, ref))[:2] / 2.0
    dv = dv * min(1.0, radius_dv / np.linalg.norm(dv))
    v = x_hat[2:] + dv
    v = v * min(1.0, radius_v / np.linalg.norm(v))
    dv = v - x_hat[2:]
    dv = dv * min(1.0, radius_dv / np.linalg.norm(dv))
    np.testing.assert_allclose(sol.dv_mps, dv, atol=1e-12)
    np.testing.assert_array_equal(sol.dv_plan_mps[1:], 0.0)
    assert c.constraints.violation(sol.dv_plan_mps, x_hat[2:]) == 0.0


def test_a_feasible_early_iterate_is_used_and_flagged():
    """A closed loop with a tight iteration budget: early iterates are used, all plans feasible."""
    config = MpcConfig(horizon=10, max_iter=30, check_termination=1, time_limit_s=0.0)
    c = MpcController(config)
    t_plan, p_plan = paper_like_plan(duration_s=20.0, hover_fraction=0.0, end_m=(300.0, 100.0))
    ref = resample_plan(t_plan, p_plan, 0.1)
    vehicle = LagVehicle()
    p, v, v_cmd = ref.p_m[0].copy(), np.zeros(2), np.zeros(2)
    used = 0
    for k in range(ref.n_samples - 1):
        sol = c.solve(np.concatenate([p, v_cmd]), ref.window(k, 10))
        assert c.constraints.violation(sol.dv_plan_mps, v_cmd) == 0.0
        if sol.status is SolveStatus.MAX_ITER:
            assert sol.fallback_used
            used += bool(np.any(sol.dv_plan_mps[1:] != 0.0))  # the iterate, not the fallback
        v_cmd = sol.v_cmd_mps
        p, v = vehicle.step(p, v, v_cmd, np.zeros(2), 0.1)
    assert used >= 5


def test_feasible_scaling_is_the_largest_feasible_shrink():
    c = MpcController(MpcConfig(horizon=6, vmax_mps=3.0, accel_max_mps2=2.0))
    cons = c.constraints
    rng = np.random.default_rng(4)
    for _ in range(50):
        x_hat, _ = random_feasible_instance(rng, c)
        plan = rng.normal(size=(6, 2)) * 0.5
        lam = cons.feasible_scaling(plan, x_hat[2:])
        assert 0.0 <= lam <= 1.0
        assert cons.violation(lam * (1 - 1e-12) * plan, x_hat[2:]) == 0.0
        if lam < 1.0:
            assert cons.violation(lam * (1 + 1e-9) * plan, x_hat[2:]) > 0.0
    assert cons.feasible_scaling(np.zeros((6, 2)), np.array([10.0, 0.0])) == -1.0


def test_an_infeasible_start_is_reported_and_never_raises():
    c = MpcController(
        MpcConfig(horizon=10, vmax_mps=3.0, accel_max_mps2=2.0, max_iter=4000, time_limit_s=0.0)
    )
    ref = np.zeros((11, 4))
    x_hat = np.array([0.0, 0.0, 10.0, 0.0])  # 10 m/s, limit 3, only 0.2 m/s per step to shed
    sol = c.solve(x_hat, ref)
    assert sol.fallback_used
    assert sol.status in (SolveStatus.PRIMAL_INFEASIBLE, SolveStatus.MAX_ITER)
    assert np.linalg.norm(sol.dv_mps) <= c.config.dv_max_mps + 1e-12
    assert np.linalg.norm(sol.v_cmd_mps) < 10.0  # it brakes
    # the controller recovers on a feasible instance afterwards
    good = c.solve(np.zeros(4), ref + np.array([1.0, 0, 0, 0]))
    assert good.status is SolveStatus.SOLVED and not good.fallback_used


@pytest.mark.parametrize("bad", ["q", "v_prev", "ref", "d"])
def test_non_finite_input_brakes(bad):
    c = MpcController(MpcConfig(horizon=5))
    x_hat = np.array([1.0, 2.0, 3.0, 0.0])
    ref = np.zeros((6, 4))
    d = np.zeros(2)
    if bad == "q":
        x_hat[0] = np.nan
    elif bad == "v_prev":
        x_hat[2] = np.inf
    elif bad == "ref":
        ref[3, 1] = np.nan
    else:
        d[0] = np.nan
    sol = c.solve(x_hat, ref, d)
    assert sol.status is SolveStatus.NON_FINITE_INPUT and sol.fallback_used
    assert np.all(np.isfinite(sol.v_cmd_mps))
    if bad == "v_prev":
        np.testing.assert_array_equal(sol.v_cmd_mps, [0.0, 0.0])
    else:  # decelerate from 3 m/s at the dv limit
        assert np.linalg.norm(sol.v_cmd_mps) == pytest.approx(3.0 - c.constraints.dv_imposed_mps)


def test_wrong_shapes_are_caller_bugs_named_by_field():
    c = MpcController(MpcConfig(horizon=5))
    with pytest.raises(ValueError, match="x_hat"):
        c.solve(np.zeros(3), np.zeros((6, 4)))
    with pytest.raises(ValueError, match="ref_window"):
        c.solve(np.zeros(4), np.zeros((5, 4)))
    with pytest.raises(ValueError, match="disturbance_mps"):
        c.solve(np.zeros(4), np.zeros((6, 4)), np.zeros(3))


def test_every_osqp_status_maps_to_a_solve_status():
    usable = set()
    for status in osqp.SolverStatus:
        mapped = map_osqp_status(status.value)
        assert isinstance(mapped, SolveStatus)
        if mapped.usable:
            usable.add(status.name)
    assert usable == {"OSQP_SOLVED", "OSQP_SOLVED_INACCURATE"}
    assert map_osqp_status(12345) is SolveStatus.SOLVER_ERROR


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("dt_s", 0.0),
        ("dt_s", float("nan")),
        ("horizon", 0),
        ("horizon", 2.5),
        ("r1", [[1, 0], [0, 1]]),
        ("r1", np.diag([1.0, 1.0, -1.0, 1.0])),
        ("r2", np.zeros((2, 2))),
        ("r2", [[1.0, 0.5], [0.0, 1.0]]),
        ("accel_max_mps2", -1.0),
        ("vmax_mps", 0.0),
        ("speed_polygon_sides", 7),
        ("accel_polygon_sides", 2),
        ("time_limit_s", -1.0),
        ("max_iter", 0),
        ("eps_abs", 0.0),
        ("warm_start_shift", 1),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        MpcConfig(**{field: value})


def test_config_is_frozen_and_keeps_weights_as_tuples():
    config = MpcConfig(r1=np.diag([2.0, 2.0, 0.5, 0.5]))
    assert config.r1[0][0] == 2.0 and isinstance(config.r1, tuple)
    with pytest.raises(AttributeError):
        config.horizon = 3  # type: ignore[misc]
    np.testing.assert_array_equal(config.r2_matrix, np.eye(2))
