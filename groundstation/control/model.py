"""The paper's planar tracking model, eqs. (7)-(12), and its terminal weight, eq. (24).

State ``x_hat = [q; v_prev]`` in R^4 (paper frame, [north, east]): ``q`` is the horizontal
position in metres and ``v_prev`` the velocity command of the previous control period in m/s.
Input ``dv`` in R^2 (m/s): the increment of the velocity command, ``v_n = v_{n-1} + dv_n``.
With a known constant ground-velocity disturbance ``d`` (m/s, offset-free variant) the position
equation becomes ``q_{n+1} = q_n + dt (v_n + d)``; ``d = 0`` is the paper's model exactly.

Pure functions of numpy arrays; no state, no I/O.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

STATE_DIM = 4
INPUT_DIM = 2


def augmented_model(dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(A_hat (4, 4), B_hat (4, 2))`` of eq. (12) for the sample time ``dt_s`` (s).

    ``A = C = I2`` and ``B = dt I2`` (eq. 9), so ``A_hat = [[I, dt I], [0, I]]`` and
    ``B_hat = [[dt I], [I]]``.
    """
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s: got {dt_s!r}, expected a finite positive sample time in s")
    eye = np.eye(2)
    a_hat = np.block([[eye, dt_s * eye], [np.zeros((2, 2)), eye]])
    b_hat = np.vstack([dt_s * eye, eye])
    return a_hat, b_hat


def disturbance_input(dt_s: float, disturbance_mps: np.ndarray) -> np.ndarray:
    """Per-step affine term ``w = [dt d; 0]`` (4,) that a constant drift ``d`` (m/s) adds to (10)."""
    d = np.asarray(disturbance_mps, dtype=float).reshape(2)
    return np.concatenate([dt_s * d, np.zeros(2)])


def step(
    x_hat: np.ndarray,
    dv_mps: np.ndarray,
    dt_s: float,
    disturbance_mps: np.ndarray | None = None,
) -> np.ndarray:
    """One step of eq. (10), ``x_{n+1} = A_hat x_n + B_hat dv_n (+ [dt d; 0])``, written out.

    Written element-wise (not through ``augmented_model``) so that tests can use it as an
    independent check of the condensed prediction (27).
    """
    x = np.asarray(x_hat, dtype=float).reshape(4)
    dv = np.asarray(dv_mps, dtype=float).reshape(2)
    v_new = x[2:] + dv
    q_new = x[:2] + dt_s * v_new
    if disturbance_mps is not None:
        q_new = q_new + dt_s * np.asarray(disturbance_mps, dtype=float).reshape(2)
    return np.concatenate([q_new, v_new])


def terminal_weight(a_hat: np.ndarray, b_hat: np.ndarray, r1: np.ndarray, r2: np.ndarray):
    """Terminal weight ``R3`` (4, 4): the stabilising solution of the discrete Riccati eq. (24).

    ``R3 = R1 + A' R3 A - A' R3 B (R2 + B' R3 B)^-1 B' R3 A``, solved by
    ``scipy.linalg.solve_discrete_are`` and symmetrised. Raises ValueError if no stabilising
    solution exists for these weights.
    """
    try:
        r3 = solve_discrete_are(a_hat, b_hat, r1, r2)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            f"r1/r2: the Riccati equation (24) has no stabilising solution for r1={r1.tolist()} "
            f"and r2={r2.tolist()} ({exc}); expected r1 PSD with (A_hat, r1) detectable, r2 PD"
        ) from exc
    return 0.5 * (r3 + r3.T)


def riccati_residual(
    r3: np.ndarray, a_hat: np.ndarray, b_hat: np.ndarray, r1: np.ndarray, r2: np.ndarray
) -> np.ndarray:
    """Right-hand side of (24) minus ``R3`` (4, 4); zero for an exact solution."""
    gain_term = (
        a_hat.T @ r3 @ b_hat @ np.linalg.solve(r2 + b_hat.T @ r3 @ b_hat, b_hat.T @ r3 @ a_hat)
    )
    return r1 + a_hat.T @ r3 @ a_hat - gain_term - r3
