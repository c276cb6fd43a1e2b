"""The paper's planar tracking model, eqs. (7)-(12), and its terminal weight, eq. (24).

State ``x_hat = [q; v_prev]`` in R^4 (paper frame, [north, east]): ``q`` is the horizontal
position in metres and ``v_prev`` the velocity command of the previous control period in m/s.
Input ``dv`` in R^2 (m/s): the increment of the velocity command, ``v_n = v_{n-1} + dv_n``.
With a known constant ground-velocity disturbance ``d`` (m/s, offset-free variant) the position
equation becomes ``q_{n+1} = q_n + dt (v_n + d)``; ``d = 0`` is the paper's model exactly.

Pure functions of numpy arrays; no state, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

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


# ------------------------------------------------------------------- beyond the paper: lag model
LAG_STATE_DIM = 6


def lag_model(
    dt_s: float, velocity_gain_per_s: float, drag_per_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Prediction model with the vehicle's first-order velocity response (not in the paper).

    Per horizontal axis the onboard velocity loop (gain ``Kp``, 1/s) and linear drag (``k``, 1/s)
    give ``dp/dt = v``, ``dv/dt = Kp (u - v) - k (v - w)`` for the command ``u`` (m/s) and the
    wind (air velocity) ``w`` (m/s), i.e. the simulator's law without the tilt saturation. It is
    discretised exactly with ``u`` and ``w`` held over ``dt_s`` (zero-order hold, matrix
    exponential). State ``z = [p (2,); v (2,); u_prev (2,)]`` ([north, east] m, ground velocity
    m/s, previous command m/s), input ``du`` with ``u = u_prev + du`` as in eq. (12):
    ``z_{n+1} = A z_n + B du_n + G w``. Returns ``(A (6, 6), B (6, 2), G (6, 2))``.
    """
    from scipy.linalg import expm

    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s: got {dt_s!r}, expected a finite positive sample time in s")
    if not (np.isfinite(velocity_gain_per_s) and velocity_gain_per_s > 0.0):
        raise ValueError(
            f"velocity_gain_per_s: got {velocity_gain_per_s!r}, expected a finite gain > 0 (1/s)"
        )
    if not (np.isfinite(drag_per_s) and drag_per_s >= 0.0):
        raise ValueError(f"drag_per_s: got {drag_per_s!r}, expected a finite drag >= 0 (1/s)")
    kp, k = float(velocity_gain_per_s), float(drag_per_s)
    cont = np.zeros((4, 4))  # [p, v, u, w] of one axis; u and w held
    cont[0, 1] = 1.0
    cont[1, 1:] = (-(kp + k), kp, k)
    phi = expm(cont * dt_s)
    eye = np.eye(2)
    ad, bu, bw = np.kron(phi[:2, :2], eye), np.kron(phi[:2, 2:3], eye), np.kron(phi[:2, 3:4], eye)
    a = np.block([[ad, bu], [np.zeros((2, 4)), eye]])
    b = np.vstack([bu, eye])
    g = np.vstack([bw, np.zeros((2, 2))])
    return a, b, g


def lag_steady_velocity(u_mps, wind_mps, velocity_gain_per_s: float, drag_per_s: float):
    """Ground velocity (m/s) the lag model settles to with ``u`` and ``w`` held:
    ``(Kp u + k w) / (Kp + k)``."""
    kp, k = velocity_gain_per_s, drag_per_s
    return (kp * np.asarray(u_mps, float) + k * np.asarray(wind_mps, float)) / (kp + k)


@dataclass(frozen=True, kw_only=True)
class PredictionModel:
    """A linear prediction model ``x_{n+1} = a x_n + b du_n + g d`` for the condensed QP.

    ``a`` (nx, nx), ``b`` (nx, 2), ``g`` (nx, 2): the effect of the known disturbance ``d`` per
    step. ``command_start``: index of ``u_prev`` (2,) in the state. ``ref_shift`` (nx, 2): how
    the reference state moves per unit ``d`` (the offset-free target). The reference rows given
    to the MPC are 4 wide, ``[p_ref (2,); v_ref (2,)]``, and cover the first 4 state entries; the
    remaining entries (``u_prev`` of the lag model) have no reference and no weight.
    """

    name: str
    a: np.ndarray
    b: np.ndarray
    g: np.ndarray
    command_start: int
    ref_shift: np.ndarray

    @property
    def state_dim(self) -> int:
        return int(self.a.shape[0])


def paper_prediction_model(dt_s: float) -> PredictionModel:
    """Eq. (12) with the drift ``d`` (m/s) added to the ground velocity; the reference's velocity
    rows (the previous command) shift by ``-d``."""
    a, b = augmented_model(dt_s)
    g = np.vstack([dt_s * np.eye(2), np.zeros((2, 2))])
    shift = np.vstack([np.zeros((2, 2)), -np.eye(2)])
    return PredictionModel(name="paper", a=a, b=b, g=g, command_start=2, ref_shift=shift)


def lag_prediction_model(
    dt_s: float, velocity_gain_per_s: float, drag_per_s: float
) -> PredictionModel:
    """``lag_model`` with the wind ``w`` (m/s) as the known disturbance; the reference (position
    and ground velocity) does not move with it."""
    a, b, g = lag_model(dt_s, velocity_gain_per_s, drag_per_s)
    return PredictionModel(
        name="lag", a=a, b=b, g=g, command_start=4, ref_shift=np.zeros((LAG_STATE_DIM, 2))
    )
