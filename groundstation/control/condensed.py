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

from groundstation.control.model import PredictionModel, paper_prediction_model


@dataclass(frozen=True, kw_only=True)
class CondensedQp:
    """Matrices of the condensed QP for one (model, dt, N1, R1, R2, R3); dense numpy arrays.

    With ``nx`` the model's state size (4 for the paper's eq. (12), 6 for the lag model):
    ``m`` (nx(N1+1), nx), ``f`` (nx(N1+1), 2N1), ``w`` (nx(N1+1), 2): the disturbance's effect
    on ``Q``; ``s_v`` (nx(N1+1), 2): the offset-free shift (``Q_ref - s_v d``; the paper's model
    places ``d`` in every velocity slot); ``ref_embed`` (nx(N1+1), 4(N1+1)) places the 4-wide
    reference rows ``[p_ref; v_ref]`` into the state vector (identity for the paper's model);
    ``r1bar``, ``r2bar`` (2N1, 2N1), ``h`` (2N1, 2N1); ``lin_x`` (2N1, nx), ``lin_ref``
    (2N1, 4N1+4), ``lin_d`` (2N1, 2): ``E' = lin_x x_hat + lin_d d - lin_ref ref``;
    ``unc_gain`` (2N1, nx(N1+1)) = ``H^-1 F' R1bar`` so that the unconstrained optimum is
    ``-H^-1 E'/2 = unc_gain (ref_embed ref - M x_hat - (W + s_v) d)``.
    """

    horizon: int
    dt_s: float
    state_dim: int
    command_start: int
    m: np.ndarray
    f: np.ndarray
    w: np.ndarray
    s_v: np.ndarray
    ref_embed: np.ndarray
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
        """Predicted states (N1 + 1, nx) of eq. (27) for the plan ``dv_plan`` (N1, 2)."""
        q = self.m @ np.asarray(x_hat, dtype=float) + self.f @ np.asarray(dv_plan).reshape(-1)
        if disturbance_mps is not None:
            q = q + self.w @ np.asarray(disturbance_mps, dtype=float)
        return q.reshape(self.horizon + 1, self.state_dim)

    def gradient(
        self, x_hat: np.ndarray, q_ref: np.ndarray, disturbance_mps: np.ndarray | None = None
    ) -> np.ndarray:
        """``E'`` (2N1,) of eq. (34) (with the offset-free terms when ``d`` is given)."""
        return _linear_term(self, x_hat, q_ref, disturbance_mps)

    def unconstrained(
        self, x_hat: np.ndarray, q_ref: np.ndarray, disturbance_mps: np.ndarray | None = None
    ) -> np.ndarray:
        """Unconstrained optimum ``-H^-1 E'/2`` as a plan (N1, 2)."""
        target = self.ref_embed @ np.asarray(q_ref, dtype=float).reshape(-1) - self.m @ x_hat
        if disturbance_mps is not None:
            target = target - (self.w + self.s_v) @ disturbance_mps
        return (self.unc_gain @ target).reshape(self.horizon, 2)


def build_condensed_qp(
    *,
    dt_s: float,
    horizon: int,
    r1: np.ndarray,
    r2: np.ndarray,
    r3: np.ndarray,
    model: PredictionModel | None = None,
) -> CondensedQp:
    """Build M, F (29), W, R1bar, R2bar (31), H (33) and the maps of E (34) for horizon N1.

    ``model`` defaults to the paper's eq. (12) (``paper_prediction_model(dt_s)``). ``r1`` is the
    (4, 4) weight on ``[p - p_ref; v - v_ref]`` (zero-padded to ``nx``), ``r3`` (nx, nx).
    """
    if horizon < 1:
        raise ValueError(f"horizon: got {horizon!r}, expected an integer >= 1")
    if model is None:
        model = paper_prediction_model(dt_s)
    a_hat, b_hat = model.a, model.b
    n = horizon
    nx, nu = model.state_dim, 2
    r1_full = np.zeros((nx, nx))
    r1_full[:4, :4] = r1
    powers = [np.eye(nx)]
    for _ in range(n):
        powers.append(a_hat @ powers[-1])
    m = np.vstack(powers)
    f = np.zeros(((n + 1) * nx, n * nu))
    for i in range(1, n + 1):  # block row i holds A^{i-1-j} B for j < i
        for j in range(i):
            f[i * nx : (i + 1) * nx, j * nu : (j + 1) * nu] = powers[i - 1 - j] @ b_hat
    w_unit = np.zeros(((n + 1) * nx, 2))
    acc = np.zeros((nx, 2))
    for i in range(1, n + 1):
        acc = a_hat @ acc + model.g
        w_unit[i * nx : (i + 1) * nx] = acc
    s_v = np.tile(-model.ref_shift, (n + 1, 1))
    ref_embed = np.kron(np.eye(n + 1), np.eye(nx, 4))
    r1bar = np.zeros(((n + 1) * nx, (n + 1) * nx))
    for i in range(n):
        r1bar[i * nx : (i + 1) * nx, i * nx : (i + 1) * nx] = r1_full
    r1bar[n * nx :, n * nx :] = r3
    r2bar = np.kron(np.eye(n), r2)
    ft_r1 = f.T @ r1bar
    h = ft_r1 @ f + r2bar
    h = 0.5 * (h + h.T)
    lin_full = 2.0 * ft_r1
    unc_gain = np.linalg.solve(h, ft_r1)
    return CondensedQp(
        horizon=n,
        dt_s=dt_s,
        state_dim=nx,
        command_start=model.command_start,
        m=m,
        f=f,
        w=w_unit,
        s_v=s_v,
        ref_embed=ref_embed,
        r1bar=r1bar,
        r2bar=r2bar,
        h=h,
        lin_x=lin_full @ m,
        lin_ref=lin_full @ ref_embed,
        lin_d=lin_full @ (w_unit + s_v),
        unc_gain=unc_gain,
    )


@dataclass(frozen=True, kw_only=True)
class CommandForm:
    """The condensed QP written in the commanded velocities ``V`` (2N1,) instead of ``dV``.

    ``dV = D V - E0 v_prev`` (``D``: block difference, ``E0``: v_prev into the first block), so
    ``J = V' (D' H D) V + (D' E' - 2 D' H E0 v_prev)' V + const``. The Hessian ``D' H D`` is far
    better conditioned than ``H`` (about 4 against 500 for N1 = 20, R1 = R2 = I), which is what
    a first-order solver needs; the optimum is the same point of the paper's QP.

    ``hessian`` (2N1, 2N1) = ``D' H D``; ``lin_x`` (2N1, nx), ``lin_ref`` (2N1, 4N1+4),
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
        return _linear_term(self, x_hat, q_ref, disturbance_mps)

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
    c0 = qp.command_start
    e0_v = np.zeros((n2, qp.state_dim))  # E0 v_prev = e0_v x_hat
    e0_v[0:2, c0 : c0 + 2] = np.eye(2)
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


def _linear_term(form, x_hat: np.ndarray, q_ref: np.ndarray, disturbance_mps) -> np.ndarray:
    """The cost's linear term ``lin_x x_hat - lin_ref q_ref (+ lin_d d)`` of a condensed form."""
    g = form.lin_x @ x_hat - form.lin_ref @ np.asarray(q_ref).reshape(-1)
    if disturbance_mps is not None:
        g = g + form.lin_d @ disturbance_mps
    return g
