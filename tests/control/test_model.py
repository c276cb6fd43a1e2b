"""Model (10)-(12) and terminal weight (24)."""

import numpy as np
import pytest

from groundstation.control.model import (
    augmented_model,
    riccati_residual,
    step,
    terminal_weight,
)


def test_augmented_model_matches_eq_12():
    dt = 0.1
    a_hat, b_hat = augmented_model(dt)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.normal(size=4)
        u = rng.normal(size=2)
        # (10) written out: v_n = v_{n-1} + dv_n, q_{n+1} = q_n + dt v_n
        np.testing.assert_allclose(a_hat @ x + b_hat @ u, step(x, u, dt), rtol=0, atol=1e-14)


def test_step_adds_the_drift_to_the_position_only():
    x = np.array([1.0, 2.0, 3.0, -1.0])
    out = step(x, np.zeros(2), 0.5, disturbance_mps=np.array([0.2, -0.4]))
    np.testing.assert_allclose(out, [1.0 + 0.5 * 3.2, 2.0 + 0.5 * -1.4, 3.0, -1.0])


@pytest.mark.parametrize("dt_s", [0.05, 0.1, 0.5])
@pytest.mark.parametrize("weights", ["identity", "random"])
def test_terminal_weight_satisfies_riccati_24(dt_s, weights):
    a_hat, b_hat = augmented_model(dt_s)
    if weights == "identity":
        r1, r2 = np.eye(4), np.eye(2)
    else:
        rng = np.random.default_rng(7)
        g = rng.normal(size=(4, 4))
        r1 = g @ g.T + 0.1 * np.eye(4)
        h = rng.normal(size=(2, 2))
        r2 = h @ h.T + 0.1 * np.eye(2)
    r3 = terminal_weight(a_hat, b_hat, r1, r2)
    residual = riccati_residual(r3, a_hat, b_hat, r1, r2)
    assert np.abs(residual).max() <= 1e-9 * max(1.0, np.abs(r3).max())
    np.testing.assert_allclose(r3, r3.T, atol=0)
    assert np.linalg.eigvalsh(r3).min() > 0.0
    # stabilising: the closed loop A - B K has spectral radius < 1
    k = np.linalg.solve(r2 + b_hat.T @ r3 @ b_hat, b_hat.T @ r3 @ a_hat)
    assert np.abs(np.linalg.eigvals(a_hat - b_hat @ k)).max() < 1.0


def test_terminal_weight_is_the_limit_of_the_riccati_recursion():
    """Independent check: iterate (24) as a recursion from R1 until it converges."""
    a_hat, b_hat = augmented_model(0.1)
    r1, r2 = np.eye(4), np.eye(2)
    p = r1.copy()
    for _ in range(20000):
        k = np.linalg.solve(r2 + b_hat.T @ p @ b_hat, b_hat.T @ p @ a_hat)
        p_next = r1 + a_hat.T @ p @ a_hat - a_hat.T @ p @ b_hat @ k
        if np.abs(p_next - p).max() < 1e-12:
            break
        p = p_next
    np.testing.assert_allclose(terminal_weight(a_hat, b_hat, r1, r2), p, rtol=1e-8)


def test_bad_dt_is_rejected_with_the_field_name():
    with pytest.raises(ValueError, match="dt_s"):
        augmented_model(0.0)
