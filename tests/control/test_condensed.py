"""Condensed QP (26)-(35): prediction, cost, closed-form unconstrained optimum."""

import numpy as np
import pytest

from groundstation.control.condensed import build_condensed_qp
from groundstation.control.model import augmented_model, step, terminal_weight


def _qp(horizon, dt_s=0.1):
    a_hat, b_hat = augmented_model(dt_s)
    r1, r2 = np.eye(4), np.eye(2)
    r3 = terminal_weight(a_hat, b_hat, r1, r2)
    return build_condensed_qp(dt_s=dt_s, horizon=horizon, r1=r1, r2=r2, r3=r3), r3


def _rollout(x0, plan, dt_s, d=None):
    xs = [np.asarray(x0, dtype=float)]
    for dv in plan:
        xs.append(step(xs[-1], dv, dt_s, d))
    return np.array(xs)


def _direct_cost(x0, plan, ref, r3, dt_s, d=None):
    """J of (23) summed term by term along the stepped trajectory (no matrices of (29))."""
    xs = _rollout(x0, plan, dt_s, d)
    ref = np.array(ref, dtype=float)
    if d is not None:
        ref[:, 2:] -= d  # the offset-free target of the docs
    n = len(plan)
    cost = sum((xs[i] - ref[i]) @ (xs[i] - ref[i]) + plan[i] @ plan[i] for i in range(n))
    return cost + (xs[n] - ref[n]) @ r3 @ (xs[n] - ref[n])


@pytest.mark.parametrize("horizon", [1, 5, 20])
@pytest.mark.parametrize("with_drift", [False, True])
def test_prediction_27_equals_stepping_10(horizon, with_drift):
    qp, _ = _qp(horizon)
    rng = np.random.default_rng(horizon)
    for _ in range(10):
        x0 = rng.normal(size=4) * 10
        plan = rng.normal(size=(horizon, 2))
        d = rng.normal(size=2) if with_drift else None
        np.testing.assert_allclose(
            qp.predict(x0, plan, d), _rollout(x0, plan, 0.1, d), rtol=1e-12, atol=1e-10
        )


@pytest.mark.parametrize("with_drift", [False, True])
def test_quadratic_form_32_equals_the_direct_cost(with_drift):
    horizon = 8
    qp, r3 = _qp(horizon)
    rng = np.random.default_rng(3)
    x0 = rng.normal(size=4) * 5
    ref = rng.normal(size=(horizon + 1, 4)) * 5
    d = rng.normal(size=2) if with_drift else None
    g_zero = _direct_cost(x0, np.zeros((horizon, 2)), ref, r3, 0.1, d)
    e = qp.gradient(x0, ref, d)
    for _ in range(5):
        plan = rng.normal(size=(horizon, 2))
        u = plan.reshape(-1)
        quad = u @ qp.h @ u + e @ u + g_zero
        assert quad == pytest.approx(_direct_cost(x0, plan, ref, r3, 0.1, d), rel=1e-10)


@pytest.mark.parametrize("with_drift", [False, True])
def test_unconstrained_optimum_is_the_least_squares_solution(with_drift):
    """-H^-1 E'/2 against an independent stacked least-squares solve of (31)."""
    horizon = 10
    dt = 0.1
    qp, r3 = _qp(horizon, dt)
    rng = np.random.default_rng(5)
    x0 = rng.normal(size=4) * 5
    ref = rng.normal(size=(horizon + 1, 4)) * 5
    d = rng.normal(size=2) if with_drift else None

    # Build rows of the residuals r_i = W_i^(1/2) (x_i - ref_i) as affine maps of U by probing
    # the rollout with unit inputs (finite "differences" are exact for an affine map).
    def residuals(u):
        plan = u.reshape(horizon, 2)
        xs = _rollout(x0, plan, dt, d)
        tgt = ref.copy()
        if d is not None:
            tgt[:, 2:] -= d
        rows = [xs[i] - tgt[i] for i in range(horizon)]
        rows.append(np.linalg.cholesky(r3).T @ (xs[horizon] - tgt[horizon]))
        return np.concatenate(rows + [u])

    base = residuals(np.zeros(2 * horizon))
    jac = np.column_stack([residuals(np.eye(2 * horizon)[j]) - base for j in range(2 * horizon)])
    u_ls = np.linalg.lstsq(jac, -base, rcond=None)[0]
    e = qp.gradient(x0, ref, d)
    u_closed = -np.linalg.solve(qp.h, e) / 2.0
    np.testing.assert_allclose(u_closed, u_ls, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(qp.unconstrained(x0, ref, d).reshape(-1), u_ls, atol=1e-9)


def test_h_is_33_and_positive_definite():
    qp, _ = _qp(6)
    np.testing.assert_allclose(qp.h, qp.f.T @ qp.r1bar @ qp.f + qp.r2bar, atol=1e-12)
    assert np.linalg.eigvalsh(qp.h).min() > 0.0
    assert qp.m.shape == (28, 4) and qp.f.shape == (28, 12)
    # first block row of F is zero: x_{0|n} = x_hat does not depend on the inputs
    assert not qp.f[:4].any()
