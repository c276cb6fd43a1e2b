"""The condensed tracking QP of eqs. (26)-(35), built once for a horizon ``N1``.

Stacked prediction (27), with the offset-free extension:
``Q = M x_hat + F dV + W d``, ``Q`` (4 N1 + 4,) = [x_{0|n}; ...; x_{N1|n}], ``dV`` (2 N1,).
Cost (31): ``(Q - Q_ref)' R1bar (Q - Q_ref) + dV' R2bar dV`` with
``R1bar = diag(R1, ..., R1, R3)`` (N1 + 1 blocks: ``R1`` on steps 0..N1-1, ``R3`` on step N1),
``R2bar = diag(R2, ..., R2)`` (N1 blocks). Substituting (27) gives (32)-(34):
``J = dV' H dV + E dV + G`` with ``H = F' R1bar F + R2bar`` and
``E' = 2 F' R1bar (M x_hat + W d - Q_ref)``.

Offset-free target: with a known drift ``d`` the velocity rows of ``Q_ref`` are shifted by
``-d`` (the command that makes the ground velocity equal the reference), so the reference is an
equilibrium of the disturbed model and a constant ``d`` leaves no steady offset. ``d = 0``
reproduces the paper.

Pure numpy; no solver here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.control.model import STATE_DIM, augmented_model, disturbance_input


@dataclass(frozen=True, kw_only=True)
class CondensedQp:
    """Matrices of the condensed QP for one (dt, N1, R1, R2, R3); all dense numpy arrays.

    ``m`` (4N1+4, 4), ``f`` (4N1+4, 2N1), ``w`` (4N1+4, 2): the drift's effect on ``Q``;
    ``s_v`` (4N1+4, 2): places ``d`` in every velocity slot (the offset-free shift);
    ``r1bar`` (4N1+4, 4N1+4), ``r2bar`` (2N1, 2N1), ``h`` (2N1, 2N1);
    ``lin_x`` (2N1, 4), ``lin_ref`` (2N1, 4N1+4), ``lin_d`` (2N1, 2): ``E' = lin_x x_hat +
    lin_d d - lin_ref Q_ref``; ``unc_gain`` (2N1, 4N1+4) = ``H^-1 F' R1bar`` so that the
    unconstrained optimum is ``-H^-1 E'/2 = unc_gain (Q_ref - M x_hat - (W + s_v) d)``.
    """

    horizon: int
    dt_s: float
    m: np.ndarray
    f: np.ndarray
    w: np.ndarray
    s_v: np.ndarray
    r1bar: np.ndarray
    r2bar: np.ndarray
    h: np.ndarray
    lin_x: np.ndarray
    lin_ref: np.ndarray
    lin_d: np.ndarray
    unc_gain: np.ndarray

    def predict(
        self, x_hat: np.ndarray, dv_plan: np.ndarray, disturbance_mps: np.ndarray | None = None
    ) -> np.ndarray:
        """Predicted states (N1 + 1, 4) of eq. (27) for the plan ``dv_plan`` (N1, 2)."""
        q = self.m @ np.asarray(x_hat, dtype=float) + self.f @ np.asarray(dv_plan).reshape(-1)
        if disturbance_mps is not None:
            q = q + self.w @ np.asarray(disturbance_mps, dtype=float)
        return q.reshape(self.horizon + 1, STATE_DIM)

    def gradient(
        self, x_hat: np.ndarray, q_ref: np.ndarray, disturbance_mps: np.ndarray | None = None
    ) -> np.ndarray:
        """``E'`` (2N1,) of eq. (34) (with the offset-free terms when ``d`` is given)."""
        g = self.lin_x @ x_hat - self.lin_ref @ np.asarray(q_ref).reshape(-1)
        if disturbance_mps is not None:
            g = g + self.lin_d @ disturbance_mps
        return g

    def unconstrained(
        self, x_hat: np.ndarray, q_ref: np.ndarray, disturbance_mps: np.ndarray | None = None
    ) -> np.ndarray:
        """Unconstrained optimum ``-H^-1 E'/2`` as a plan (N1, 2)."""
        target = np.asarray(q_ref, dtype=float).reshape(-1) - self.m @ x_hat
        if disturbance_mps is not None:
            target = target - (self.w + self.s_v) @ disturbance_mps
        return (self.unc_gain @ target).reshape(self.horizon, 2)


def build_condensed_qp(
    *, dt_s: float, horizon: int, r1: np.ndarray, r2: np.ndarray, r3: np.ndarray
) -> CondensedQp:
    """Build M, F (29), W, R1bar, R2bar (31), H (33) and the maps of E (34) for horizon N1."""
    if horizon < 1:
        raise ValueError(f"horizon: got {horizon!r}, expected an integer >= 1")
    a_hat, b_hat = augmented_model(dt_s)
    n = horizon
    nx, nu = STATE_DIM, 2
    powers = [np.eye(nx)]
    for _ in range(n):
        powers.append(a_hat @ powers[-1])
    m = np.vstack(powers)
    f = np.zeros(((n + 1) * nx, n * nu))
    for i in range(1, n + 1):  # block row i holds A^{i-1-j} B for j < i
        for j in range(i):
            f[i * nx : (i + 1) * nx, j * nu : (j + 1) * nu] = powers[i - 1 - j] @ b_hat
    w_unit = np.zeros(((n + 1) * nx, 2))
    for axis in range(2):
        e = np.zeros(2)
        e[axis] = 1.0
        w_step = disturbance_input(dt_s, e)
        acc = np.zeros(nx)
        for i in range(1, n + 1):
            acc = a_hat @ acc + w_step
            w_unit[i * nx : (i + 1) * nx, axis] = acc
    s_v = np.zeros(((n + 1) * nx, 2))
    for i in range(n + 1):
        s_v[i * nx + 2 : i * nx + 4, :] = np.eye(2)
    r1bar = np.zeros(((n + 1) * nx, (n + 1) * nx))
    for i in range(n):
        r1bar[i * nx : (i + 1) * nx, i * nx : (i + 1) * nx] = r1
    r1bar[n * nx :, n * nx :] = r3
    r2bar = np.kron(np.eye(n), r2)
    ft_r1 = f.T @ r1bar
    h = ft_r1 @ f + r2bar
    h = 0.5 * (h + h.T)
    lin_ref = 2.0 * ft_r1
    unc_gain = np.linalg.solve(h, ft_r1)
    return CondensedQp(
        horizon=n,
        dt_s=dt_s,
        m=m,
        f=f,
        w=w_unit,
        s_v=s_v,
        r1bar=r1bar,
        r2bar=r2bar,
        h=h,
        lin_x=lin_ref @ m,
        lin_ref=lin_ref,
        lin_d=lin_ref @ (w_unit + s_v),
        unc_gain=unc_gain,
    )


@dataclass(frozen=True, kw_only=True)
class CommandForm:
    """The condensed QP written in the commanded velocities ``V`` (2N1,) instead of ``dV``.

    ``dV = D V - E0 v_prev`` (``D``: block difference, ``E0``: v_prev into the first block), so
    ``J = V' (D' H D) V + (D' E' - 2 D' H E0 v_prev)' V + const``. The Hessian ``D' H D`` is far
    better conditioned than ``H`` (about 4 against 500 for N1 = 20, R1 = R2 = I), which is what
    a first-order solver needs; the optimum is the same point of the paper's QP.

    ``hessian`` (2N1, 2N1) = ``D' H D``; ``lin_x`` (2N1, 4), ``lin_ref`` (2N1, 4N1+4),
    ``lin_d`` (2N1, 2): the linear term is ``lin_x x_hat - lin_ref Q_ref + lin_d d``.
    """

    horizon: int
    difference: np.ndarray
    hessian: np.ndarray
    lin_x: np.ndarray
    lin_ref: np.ndarray
    lin_d: np.ndarray

    def gradient(
        self, x_hat: np.ndarray, q_ref: np.ndarray, disturbance_mps: np.ndarray | None = None
    ) -> np.ndarray:
        """Linear term (2N1,) of the cost in V (the counterpart of ``E'``)."""
        g = self.lin_x @ x_hat - self.lin_ref @ np.asarray(q_ref).reshape(-1)
        if disturbance_mps is not None:
            g = g + self.lin_d @ disturbance_mps
        return g

    def increments(self, commands: np.ndarray, v_prev_mps: np.ndarray) -> np.ndarray:
        """``dV`` as a plan (N1, 2) from the commands ``V`` (2N1,) and ``v_prev`` (2,)."""
        v = np.asarray(commands, dtype=float).reshape(self.horizon, 2)
        dv = v.copy()
        dv[0] -= v_prev_mps
        dv[1:] -= v[:-1]
        return dv


def command_form(qp: CondensedQp) -> CommandForm:
    """Rewrite ``qp`` in the commanded velocities (see ``CommandForm``)."""
    n2 = 2 * qp.horizon
    diff = np.eye(n2) - np.eye(n2, k=-2)
    e0_v = np.zeros((n2, STATE_DIM))  # E0 v_prev = e0_v x_hat
    e0_v[0:2, 2:4] = np.eye(2)
    dt = diff.T
    hessian = dt @ qp.h @ diff
    return CommandForm(
        horizon=qp.horizon,
        difference=diff,
        hessian=0.5 * (hessian + hessian.T),
        lin_x=dt @ qp.lin_x - 2.0 * dt @ qp.h @ e0_v,
        lin_ref=dt @ qp.lin_ref,
        lin_d=dt @ qp.lin_d,
    )
