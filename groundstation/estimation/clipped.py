"""The horizontal loop while its acceleration command is norm-clipped: ``clipped_flow``.

When ``|Kp (v_cmd - v)|`` exceeds ``a_max`` the loop is no longer linear. The interval is cut
where the clip starts or ends; clipped pieces are integrated with RK4 and the exact tangent of
the RK4 map (so F is the derivative of f), the unclipped remainder with the closed form of
``linear``. Checked in tests/estimation/test_clipped.py against DOP853 and finite differences.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .config import EkfConfig
from .linear import interleave, linear_model, noise_density_axis

CLIP_STEP_S = 0.1  # RK4 step on clipped pieces [s]; error bound tested in test_clipped.py
SWITCH_TOL_MPS2 = 1e-9  # the clip boundary is located to this margin [m/s^2]
_SWITCH_MAX_ITER = 60
_MAX_PIECES = 100_000
_I2 = np.eye(2)
_I8 = np.eye(8)


def accel_command_mps2(
    v_ne_mps: np.ndarray, v_cmd_ne_mps: np.ndarray, cfg: EkfConfig
) -> np.ndarray:
    """The onboard loop's horizontal acceleration command Kp (v_cmd - v), norm-clipped to a_max."""
    u = cfg.velocity_gain_per_s * (v_cmd_ne_mps - v_ne_mps)
    norm = math.hypot(u[0], u[1])
    if norm > cfg.accel_max_mps2:
        u = u * (cfg.accel_max_mps2 / norm)
    return u


@dataclass(frozen=True)
class _ClipModel:
    """Constants of the clipped horizontal loop for one config (see clipped_flow)."""

    velocity_gain_per_s: float  # Kp
    drag_per_s: float  # k_drag
    accel_max_mps2: float  # a_max
    a0: np.ndarray  # (8, 8) d(rate)/dx without the loop term Kp sat(.) (v-v block -k_drag I)
    gq: np.ndarray  # (8, 8) G Qc G^T, axes interleaved


@functools.lru_cache(maxsize=1024)
def _clip_model(cfg: EkfConfig) -> _ClipModel:
    """The constants for ``cfg`` (cached: one per airspeed bucket of the EKF). ``gq`` is
    ``np.kron(G Qc G^T, I2)`` written by ``linear.interleave`` (the same entries: kron's products
    by 1 and by 0 of non-negative densities are exact, +0 included; 25 us less per config)."""
    a = cfg.response_rate_per_s
    b = 1.0 / cfg.turbulence_time_constant_s
    a0 = np.zeros((8, 8))
    a0[0:2, 2:4] = _I2
    a0[2:4, 2:4] = -cfg.drag_per_s * _I2
    a0[2:4, 4:6] = a * _I2
    a0[4:6, 6:8] = -cfg.drift_gain * b * _I2
    a0[6:8, 6:8] = -b * _I2
    return _ClipModel(
        velocity_gain_per_s=cfg.velocity_gain_per_s,
        drag_per_s=cfg.drag_per_s,
        accel_max_mps2=cfg.accel_max_mps2,
        a0=a0,
        gq=interleave(noise_density_axis(cfg), np.zeros((8, 8))),
    )


def _clip_margin(x8: np.ndarray, c: np.ndarray, m: _ClipModel) -> float:
    """|Kp (c - v)| - a_max [m/s^2]: > 0 while the loop is clipped."""
    return m.velocity_gain_per_s * math.hypot(c[0] - x8[2], c[1] - x8[3]) - m.accel_max_mps2


def _clip_rate(x8: np.ndarray, c: np.ndarray, m: _ClipModel, clipped: bool) -> np.ndarray:
    """d/dt of the horizontal state [p, v, d, t] (interleaved) in one regime of the loop.

    ``clipped`` selects the branch (|a_cmd| = a_max, or the linear loop) whatever the state:
    each piece of clipped_flow integrates one smooth vector field, extended past the boundary.
    """
    u0 = m.velocity_gain_per_s * (c[0] - x8[2])
    u1 = m.velocity_gain_per_s * (c[1] - x8[3])
    if clipped:
        norm = math.hypot(u0, u1)
        s = m.accel_max_mps2 / norm
        u0 *= s
        u1 *= s
    dx = m.a0 @ x8
    dx[2] += u0 + m.drag_per_s * c[0]
    dx[3] += u1 + m.drag_per_s * c[1]
    return dx


def _clip_rate_jacobian(
    x8: np.ndarray, c: np.ndarray, m: _ClipModel, clipped: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(_clip_rate, its 8x8 Jacobian) in one regime: only the v-v block depends on the state."""
    u0 = m.velocity_gain_per_s * (c[0] - x8[2])
    u1 = m.velocity_gain_per_s * (c[1] - x8[3])
    jac = m.a0.copy()
    if clipped:
        norm = math.hypot(u0, u1)
        s = m.accel_max_mps2 / norm
        e0, e1 = u0 / norm, u1 / norm
        ks = m.velocity_gain_per_s * s
        jac[2, 2] -= ks * (1.0 - e0 * e0)
        jac[2, 3] += ks * e0 * e1
        jac[3, 2] += ks * e0 * e1
        jac[3, 3] -= ks * (1.0 - e1 * e1)
        u0 *= s
        u1 *= s
    else:
        jac[2, 2] -= m.velocity_gain_per_s
        jac[3, 3] -= m.velocity_gain_per_s
    dx = m.a0 @ x8
    dx[2] += u0 + m.drag_per_s * c[0]
    dx[3] += u1 + m.drag_per_s * c[1]
    return dx, jac


def _rk4_state(x8: np.ndarray, c: np.ndarray, h: float, m: _ClipModel, clipped: bool) -> np.ndarray:
    """One RK4 step of the loop in one regime (state only)."""
    k1 = _clip_rate(x8, c, m, clipped)
    k2 = _clip_rate(x8 + (0.5 * h) * k1, c, m, clipped)
    k3 = _clip_rate(x8 + (0.5 * h) * k2, c, m, clipped)
    k4 = _clip_rate(x8 + h * k3, c, m, clipped)
    return x8 + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def _rk4_tangent(
    x8: np.ndarray, c: np.ndarray, h: float, m: _ClipModel, clipped: bool, with_dh: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """One RK4 step in one regime: (end state, its exact tangent (the RK4 map's derivative, by
    stage), the rate Jacobian at the start, and if ``with_dh`` d(end state)/d(step length))."""
    k1, j1 = _clip_rate_jacobian(x8, c, m, clipped)
    k2, j2 = _clip_rate_jacobian(x8 + (0.5 * h) * k1, c, m, clipped)
    k3, j3 = _clip_rate_jacobian(x8 + (0.5 * h) * k2, c, m, clipped)
    k4, j4 = _clip_rate_jacobian(x8 + h * k3, c, m, clipped)
    d2 = j2 + (0.5 * h) * (j2 @ j1)
    d3 = j3 + (0.5 * h) * (j3 @ d2)
    d4 = j4 + h * (j4 @ d3)
    step = _I8 + (h / 6.0) * (j1 + 2.0 * (d2 + d3) + d4)
    ksum = k1 + 2.0 * (k2 + k3) + k4
    x1 = x8 + (h / 6.0) * ksum
    if not with_dh:
        return x1, step, j1, None
    dk2 = j2 @ (0.5 * k1)
    dk3 = j3 @ (0.5 * k2 + (0.5 * h) * dk2)
    dk4 = j4 @ (k3 + h * dk3)
    return x1, step, j1, ksum / 6.0 + (h / 6.0) * (2.0 * (dk2 + dk3) + dk4)


def _switch_step(
    x8: np.ndarray, c: np.ndarray, h: float, r0: float, r1: float, m: _ClipModel, clipped: bool
) -> float:
    """Length in (0, h] of the RK4 step from x8 that ends on the clipping boundary.

    Illinois (modified regula falsi) on the margin of the RK4 end state, which changes sign
    from r0 (at 0) to r1 (at h); to SWITCH_TOL_MPS2.
    """
    lo, r_lo, hi, r_hi = 0.0, r0, h, r1
    side = 0
    for _ in range(_SWITCH_MAX_ITER):
        hm = lo + (hi - lo) * r_lo / (r_lo - r_hi)
        rm = _clip_margin(_rk4_state(x8, c, hm, m, clipped), c, m)
        if abs(rm) <= SWITCH_TOL_MPS2 or hi - lo <= 1e-12:
            return hm
        if (rm > 0.0) == (r_lo > 0.0):
            lo, r_lo = hm, rm
            if side == -1:
                r_hi *= 0.5
            side = -1
        else:
            hi, r_hi = hm, rm
            if side == 1:
                r_lo *= 0.5
            side = 1
    return hm


def _rk4_accumulate(
    x8: np.ndarray,
    c: np.ndarray,
    h: float,
    m: _ClipModel,
    clipped: bool,
    phi: np.ndarray,
    q: np.ndarray,
    switch: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance (x, Phi, Q) by one RK4 step of length h.

    Q of the step, int_0^h g(s) ds with g(s) = Phi(h, s) G Qc G^T Phi(h, s)^T: the trapezoidal
    rule with its Euler-Maclaurin end correction - h^2/12 (g'(h) - g'(0)), where
    g'(s) = -(J(s) g(s) + g(s) J(s)^T) (J the rate Jacobian): fourth order, O(h^5) per step.

    ``switch``: the step ends on the clipping boundary, h = h(x8) (see _switch_step). Its
    sensitivity adds (dx1/dh - f_next(x1)) dh/dx8 to the tangent (the discrete saltation term:
    the next piece starts at x1 with the other regime's field f_next and runs for the rest of
    the interval), where dh/dx8 = -(grad r . step) / (grad r . dx1/dh) keeps the margin r = 0.
    The vector field is continuous there, so the term is small, but F stays the exact
    derivative of f.
    """
    x1, step, j0, dx_dh = _rk4_tangent(x8, c, h, m, clipped, with_dh=switch)
    j1 = _clip_rate_jacobian(x1, c, m, clipped)[1]
    if switch:
        du = c - x1[2:4]
        grad = np.zeros(8)
        grad[2:4] = -m.velocity_gain_per_s * du / math.hypot(du[0], du[1])  # d|Kp (c - v)| / dv
        dh_dx = -(grad @ step) / (grad @ dx_dh)
        step = step + np.outer(dx_dh - _clip_rate(x1, c, m, not clipped), dh_dx)
    hq = 0.5 * h * m.gq
    k = h * h / 12.0
    m0 = j0 @ m.gq
    m1 = j1 @ m.gq
    q1 = step @ (q + hq - k * (m0 + m0.T)) @ step.T + hq + k * (m1 + m1.T)
    return x1, step @ phi, q1


def clipped_flow(
    x8: np.ndarray,
    v_cmd_ne_mps: np.ndarray,
    dt_s: float,
    cfg: EkfConfig,
    step_s: float = CLIP_STEP_S,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, Phi, Q) of the horizontal state x8 (state rows 0..7) over dt_s with the command
    c = v_cmd_ne_mps held and the norm-clipped loop.

    The interval is cut where |Kp (c - v)| crosses a_max (found to SWITCH_TOL_MPS2 on the RK4
    map): clipped pieces are integrated by RK4 (steps <= step_s) with the exact tangent of the
    RK4 map, and the unclipped remainder uses the exact closed form. Because the vector field
    is continuous across the boundary, the switching time's own sensitivity cancels and Phi is
    the product of the pieces' tangents. Q = int Phi(t, s) G Qc G^T Phi(t, s)^T ds: trapezoidal
    on each RK4 step, closed form (Gauss-Legendre) on the unclipped remainder.
    """
    c = v_cmd_ne_mps
    m = _clip_model(cfg)
    x = np.array(x8, dtype=float)
    phi = _I8
    q = np.zeros((8, 8))
    rem = float(dt_s)
    margin = _clip_margin(x, c, m)
    clipped = margin > 0.0
    for _ in range(_MAX_PIECES):
        if rem <= 1e-12:
            break
        if not clipped:
            f_r, b_r, q_r = linear_model(rem, cfg)
            f_r = f_r[:8, :8]
            x_r = f_r @ x + b_r[:8] @ c
            if _clip_margin(x_r, c, m) <= 0.0:
                x, phi, q = x_r, f_r @ phi, f_r @ q @ f_r.T + q_r[:8, :8]
                break
        h = rem / max(1, math.ceil(rem / step_s - 1e-9))  # equal steps <= step_s
        x1 = _rk4_state(x, c, h, m, clipped)
        r1 = _clip_margin(x1, c, m)
        switch = (r1 > 0.0) != clipped
        if switch:
            h = _switch_step(x, c, h, margin, r1, m, clipped)
        x, phi, q = _rk4_accumulate(x, c, h, m, clipped, phi, q, switch)
        clipped ^= switch
        rem -= h
        margin = _clip_margin(x, c, m)
    return x, phi, 0.5 * (q + q.T)
