"""Process and measurement models of the drift EKF: f, F, Q, h, H, R as pure functions.

State (n = 10), local NED frame at the mission origin, SI units::

    0 p_n, 1 p_e      horizontal position [m]
    2 v_n, 3 v_e      horizontal ground velocity [m/s]
    4 d_n, 5 d_e      wind-induced drift [m/s]: d = g (w - v_cmd), g = k_drag / (Kp + k_drag)
    6 t_n, 7 t_e      turbulent part of the wind (Dryden, first-order Gauss-Markov) [m/s]
    8 p_d             down position [m]
    9 v_d             down velocity [m/s]

``d`` is the steady-state velocity error the onboard loop (no integrator) leaves: with the
command held, ``v -> v_cmd + d``. In the unsaturated regime the horizontal dynamics per axis are
linear, ``dv/dt = a (v_cmd + d - v)`` with ``a = Kp + k_drag``, and the closed-form transition
below is exact; when ``|Kp (v_cmd - v)|`` exceeds ``a_max`` the norm-clipped loop is integrated
with RK4 and its exact tangent (the derivative of the RK4 map).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d
from pymap3d.ellipsoid import Ellipsoid

from .config import EkfConfig

N_STATE = 10
STATE_NAMES = ("p_n", "p_e", "v_n", "v_e", "d_n", "d_e", "t_n", "t_e", "p_d", "v_d")
IDX_P = np.array([0, 1])
IDX_V = np.array([2, 3])
IDX_D = np.array([4, 5])
IDX_T = np.array([6, 7])
IDX_PD = 8
IDX_VD = 9

_WGS84 = Ellipsoid.from_name("wgs84")
_A_M = float(_WGS84.semimajor_axis)
_B_M = float(_WGS84.semiminor_axis)
_E2 = 1.0 - (_B_M / _A_M) ** 2
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(6)
_QUAD_SEGMENT_S = 0.25
_I2 = np.eye(2)


# ----------------------------------------------------------------------------- process model


def _phi_axis(s: np.ndarray, cfg: EkfConfig) -> np.ndarray:
    """Closed-form transition of one horizontal axis [p, v, d, t] over times ``s`` -> (m, 4, 4)."""
    a = cfg.response_rate_1ps
    g = cfg.drift_gain
    b = 1.0 / cfg.turbulence_time_constant_s
    s = np.atleast_1d(np.asarray(s, float))
    one_m_ea = -np.expm1(-a * s)  # 1 - e^{-a s}
    one_m_eb = -np.expm1(-b * s)
    ea = 1.0 - one_m_ea
    eb = 1.0 - one_m_eb
    ramp = s - one_m_ea / a  # integral of (1 - e^{-a s})
    c = a * g / (a - b)
    phi = np.zeros((s.size, 4, 4))
    phi[:, 0, 0] = 1.0
    phi[:, 0, 1] = one_m_ea / a
    phi[:, 1, 1] = ea
    phi[:, 0, 2] = ramp
    phi[:, 1, 2] = one_m_ea
    phi[:, 2, 2] = 1.0
    phi[:, 0, 3] = -g * ramp + c * (one_m_eb / b - one_m_ea / a)
    phi[:, 1, 3] = -g * one_m_ea + c * (eb - ea)
    phi[:, 2, 3] = -g * one_m_eb
    phi[:, 3, 3] = eb
    return phi


def _input_axis(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Response of one axis [p, v, d, t] to a unit velocity command held for dt_s."""
    a = cfg.response_rate_1ps
    one_m_ea = -math.expm1(-a * dt_s)
    return np.array([dt_s - one_m_ea / a, one_m_ea, 0.0, 0.0])


def _noise_density_axis(cfg: EkfConfig) -> np.ndarray:
    """G Qc G^T of one horizontal axis [p, v, d, t] [SI per second]."""
    g = cfg.drift_gain
    k = cfg.process_noise_scale
    q_a = k * cfg.accel_noise_density_mps2_rthz**2
    q_s = k * cfg.steady_wind_walk_mps_rts**2
    q_t = (
        k
        * cfg.turbulence_psd_factor
        * 2.0
        * cfg.turbulence_sigma_mps**2
        / cfg.turbulence_time_constant_s
    )
    gq = np.zeros((4, 4))
    gq[1, 1] = q_a
    gq[2, 2] = g * g * (q_s + q_t)
    gq[2, 3] = gq[3, 2] = g * q_t
    gq[3, 3] = q_t
    return gq


def transition_matrix_axis(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Exact 4x4 transition of one horizontal axis [p, v, d, t] in the unsaturated regime."""
    return _phi_axis(np.array([dt_s]), cfg)[0]


def _quadrature(dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the composite 6-point Gauss-Legendre rule on [0, dt_s]."""
    n_seg = max(1, math.ceil(dt_s / _QUAD_SEGMENT_S))
    h = dt_s / n_seg
    starts = np.arange(n_seg) * h
    s = (starts[:, None] + 0.5 * h * (_GL_NODES[None, :] + 1.0)).ravel()
    return s, np.tile(0.5 * h * _GL_WEIGHTS, n_seg)


def _noise_integral(phi: np.ndarray, w: np.ndarray, cfg: EkfConfig) -> np.ndarray:
    """sum_m w_m Phi_m G Qc G^T Phi_m^T of one axis, from the transitions at the nodes."""
    a = (phi @ _noise_density_axis(cfg)) * w[:, None, None]
    q = a.transpose(1, 0, 2).reshape(4, -1) @ phi.transpose(1, 0, 2).reshape(4, -1).T
    return 0.5 * (q + q.T)


def process_noise_axis(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Q_d = int_0^dt Phi(s) G Qc G^T Phi(s)^T ds of one horizontal axis (composite Gauss-Legendre)."""
    s, w = _quadrature(dt_s)
    return _noise_integral(_phi_axis(s, cfg), w, cfg)


def _interleave(a4: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Write a per-axis (4, k) block into out[:8, :2k] for both axes: np.kron(a4, I2)."""
    k = a4.shape[1]
    out[0:8:2, 0 : 2 * k : 2] = a4
    out[1:8:2, 1 : 2 * k : 2] = a4
    return out


def _vertical(f: np.ndarray | None, q: np.ndarray | None, dt_s: float, cfg: EkfConfig) -> None:
    """Fill the vertical nearly-constant-velocity block of F and/or Q (rows/cols 8, 9)."""
    if f is not None:
        f[8, 8] = f[9, 9] = 1.0
        f[8, 9] = dt_s
    if q is not None:
        qz = cfg.process_noise_scale * cfg.vertical_accel_noise_density_mps2_rthz**2
        q[8, 8] = qz * dt_s**3 / 3.0
        q[8, 9] = q[9, 8] = qz * dt_s**2 / 2.0
        q[9, 9] = qz * dt_s


def transition_matrix(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Full 10x10 transition F in the unsaturated regime (axes interleaved, vertical NCV)."""
    f = _interleave(transition_matrix_axis(dt_s, cfg), np.zeros((N_STATE, N_STATE)))
    _vertical(f, None, dt_s, cfg)
    return f


def process_noise(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Full 10x10 discrete process noise Q for an interval of dt_s seconds."""
    q = _interleave(process_noise_axis(dt_s, cfg), np.zeros((N_STATE, N_STATE)))
    _vertical(None, q, dt_s, cfg)
    return q


def linear_model(dt_s: float, cfg: EkfConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, B, Q) of the unsaturated model over dt_s: transition_matrix, input_matrix and
    process_noise in one pass (one evaluation of the closed form at dt_s and the nodes)."""
    s, w = _quadrature(dt_s)
    phi = _phi_axis(np.concatenate([[dt_s], s]), cfg)
    f = _interleave(phi[0], np.zeros((N_STATE, N_STATE)))
    q = _interleave(_noise_integral(phi[1:], w, cfg), np.zeros((N_STATE, N_STATE)))
    _vertical(f, q, dt_s, cfg)
    return f, input_matrix(dt_s, cfg), q


def accel_command_mps2(
    v_ne_mps: np.ndarray, v_cmd_ne_mps: np.ndarray, cfg: EkfConfig
) -> np.ndarray:
    """The onboard loop's horizontal acceleration command Kp (v_cmd - v), norm-clipped to a_max."""
    u = cfg.velocity_loop_gain_1ps * (v_cmd_ne_mps - v_ne_mps)
    norm = math.hypot(u[0], u[1])
    if norm > cfg.accel_max_mps2:
        u = u * (cfg.accel_max_mps2 / norm)
    return u


def _is_saturated(v_ne_mps: np.ndarray, v_cmd_ne_mps: np.ndarray, cfg: EkfConfig) -> bool:
    du = v_cmd_ne_mps - v_ne_mps
    return cfg.velocity_loop_gain_1ps * math.hypot(du[0], du[1]) > cfg.accel_max_mps2


@dataclass(frozen=True)
class _ClipModel:
    """Constants of the clipped horizontal loop for one config (see clipped_flow)."""

    kp: float  # velocity loop gain [1/s]
    k_drag: float  # [1/s]
    a_max: float  # [m/s^2]
    a0: np.ndarray  # (8, 8) d(rate)/dx without the loop term Kp sat(.) (v-v block -k_drag I)
    gq: np.ndarray  # (8, 8) G Qc G^T, axes interleaved


@functools.lru_cache(maxsize=1024)
def _clip_model(cfg: EkfConfig) -> _ClipModel:
    a = cfg.response_rate_1ps
    b = 1.0 / cfg.turbulence_time_constant_s
    a0 = np.zeros((8, 8))
    a0[0:2, 2:4] = _I2
    a0[2:4, 2:4] = -cfg.drag_coefficient_1ps * _I2
    a0[2:4, 4:6] = a * _I2
    a0[4:6, 6:8] = -cfg.drift_gain * b * _I2
    a0[6:8, 6:8] = -b * _I2
    return _ClipModel(
        kp=cfg.velocity_loop_gain_1ps,
        k_drag=cfg.drag_coefficient_1ps,
        a_max=cfg.accel_max_mps2,
        a0=a0,
        gq=np.kron(_noise_density_axis(cfg), _I2),
    )


def _clip_margin(x8: np.ndarray, c: np.ndarray, m: _ClipModel) -> float:
    """|Kp (c - v)| - a_max [m/s^2]: > 0 while the loop is clipped."""
    return m.kp * math.hypot(c[0] - x8[2], c[1] - x8[3]) - m.a_max


def _clip_rate(x8: np.ndarray, c: np.ndarray, m: _ClipModel, clipped: bool) -> np.ndarray:
    """d/dt of the horizontal state [p, v, d, t] (interleaved) in one regime of the loop.

    ``clipped`` selects the branch (|a_cmd| = a_max, or the linear loop) whatever the state:
    each piece of clipped_flow integrates one smooth vector field, extended past the boundary.
    """
    u0 = m.kp * (c[0] - x8[2])
    u1 = m.kp * (c[1] - x8[3])
    if clipped:
        norm = math.hypot(u0, u1)
        s = m.a_max / norm
        u0 *= s
        u1 *= s
    dx = m.a0 @ x8
    dx[2] += u0 + m.k_drag * c[0]
    dx[3] += u1 + m.k_drag * c[1]
    return dx


def _clip_rate_jacobian(
    x8: np.ndarray, c: np.ndarray, m: _ClipModel, clipped: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(_clip_rate, its 8x8 Jacobian) in one regime: only the v-v block depends on the state."""
    u0 = m.kp * (c[0] - x8[2])
    u1 = m.kp * (c[1] - x8[3])
    jac = m.a0.copy()
    if clipped:
        norm = math.hypot(u0, u1)
        s = m.a_max / norm
        e0, e1 = u0 / norm, u1 / norm
        ks = m.kp * s
        jac[2, 2] -= ks * (1.0 - e0 * e0)
        jac[2, 3] += ks * e0 * e1
        jac[3, 2] += ks * e0 * e1
        jac[3, 3] -= ks * (1.0 - e1 * e1)
        u0 *= s
        u1 *= s
    else:
        jac[2, 2] -= m.kp
        jac[3, 3] -= m.kp
    dx = m.a0 @ x8
    dx[2] += u0 + m.k_drag * c[0]
    dx[3] += u1 + m.k_drag * c[1]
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
        grad[2:4] = -m.kp * du / math.hypot(du[0], du[1])  # d|Kp (c - v)| / dv
        dh_dx = -(grad @ step) / (grad @ dx_dh)
        step = step + np.outer(dx_dh - _clip_rate(x1, c, m, not clipped), dh_dx)
    hq = 0.5 * h * m.gq
    k = h * h / 12.0
    m0 = j0 @ m.gq
    m1 = j1 @ m.gq
    q1 = step @ (q + hq - k * (m0 + m0.T)) @ step.T + hq + k * (m1 + m1.T)
    return x1, step @ phi, q1


CLIP_STEP_S = 0.1  # RK4 step on clipped pieces [s]; error bound tested in test_clipped.py
SWITCH_TOL_MPS2 = 1e-9
_SWITCH_MAX_ITER = 60
_I8 = np.eye(8)


def clipped_flow(
    x8: np.ndarray, c: np.ndarray, dt_s: float, cfg: EkfConfig, step_s: float = CLIP_STEP_S
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, Phi, Q) of the horizontal state over dt_s with the norm-clipped loop.

    The interval is cut where |Kp (c - v)| crosses a_max (found to SWITCH_TOL_MPS2 on the RK4
    map): clipped pieces are integrated by RK4 (steps <= step_s) with the exact tangent of the
    RK4 map, and the unclipped remainder uses the exact closed form. Because the vector field
    is continuous across the boundary, the switching time's own sensitivity cancels and Phi is
    the product of the pieces' tangents. Q = int Phi(t, s) G Qc G^T Phi(t, s)^T ds: trapezoidal
    on each RK4 step, closed form (Gauss-Legendre) on the unclipped remainder.
    """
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


_MAX_PIECES = 100_000


def propagate(
    x: np.ndarray,
    v_cmd_ne_mps: np.ndarray,
    dt_s: float,
    cfg: EkfConfig,
    linear: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    v_cmd_d_mps: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f, F, Q): the state after dt_s with the command held, its Jacobian and the process noise.

    ``v_cmd_d_mps``: the vertical velocity command, if the ground station sends one; then the
    vertical channel is the command-driven loop of vertical_flow, else nearly-constant velocity.

    ``linear`` optionally passes the precomputed (F, B, Q) of the unsaturated regime (a cache).
    The closed form is used when the loop is unsaturated at both ends of the interval (the
    velocity error moves monotonically between them); otherwise the clipped loop is integrated
    by RK4 and Q is integrated along that trajectory (weaker damping while clipped: more noise).
    """
    c = np.asarray(v_cmd_ne_mps, float)[:2]
    if linear is None:
        linear = linear_model(dt_s, cfg)
    f_lin, b_lin, q_lin = linear
    x_lin = f_lin @ x + b_lin @ c
    clipped = _is_saturated(x[2:4], c, cfg) or _is_saturated(x_lin[2:4], c, cfg)
    if not clipped and v_cmd_d_mps is None:
        return x_lin, f_lin, q_lin
    f_full, q_full = f_lin.copy(), q_lin.copy()
    if clipped:
        x8, f_full[:8, :8], q_full[:8, :8] = clipped_flow(x[:8], c, dt_s, cfg)
        x_lin[:8] = x8
    if v_cmd_d_mps is not None:
        x_lin[8:10], f_full[8:10, 8:10], q_full[8:10, 8:10] = vertical_flow(
            x[8], x[9], v_cmd_d_mps, dt_s, cfg
        )
    return x_lin, f_full, q_full


def input_matrix(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """10x2 response of the full state to a held horizontal velocity command (unsaturated)."""
    return _interleave(_input_axis(dt_s, cfg)[:, None], np.zeros((N_STATE, 2)))


def f(x: np.ndarray, v_cmd_ne_mps: np.ndarray, dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """The process model: state after dt_s seconds with the command held."""
    return propagate(x, v_cmd_ne_mps, dt_s, cfg)[0]


def F(x: np.ndarray, v_cmd_ne_mps: np.ndarray, dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Jacobian of f with respect to the state."""
    return propagate(x, v_cmd_ne_mps, dt_s, cfg)[1]


def Q(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Discrete process noise over dt_s (see process_noise)."""
    return process_noise(dt_s, cfg)


def change_command(
    x: np.ndarray, v_cmd_old_ne_mps: np.ndarray, v_cmd_new_ne_mps: np.ndarray, cfg: EkfConfig
) -> np.ndarray:
    """Re-express the drift for a new command: d = g (w - v_cmd) jumps by -g (new - old).

    The map is a translation, so the covariance is unchanged.
    """
    x = x.copy()
    x[4:6] -= cfg.drift_gain * (np.asarray(v_cmd_new_ne_mps)[:2] - np.asarray(v_cmd_old_ne_mps)[:2])
    return x


def wind_from_state(x: np.ndarray, v_cmd_ne_mps: np.ndarray, cfg: EkfConfig) -> np.ndarray:
    """Total horizontal wind w = d / g + v_cmd [m/s, NED, velocity of the air]."""
    return x[4:6] / cfg.drift_gain + np.asarray(v_cmd_ne_mps, float)[:2]


# ---------------------------------------------------------------- vertical, command-driven


def _vertical_piece(
    p0: float, v0: float, t: float, rate: float, v_inf: float, q_a: float
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Exact solution of p' = v, v' = rate (v_inf - v) + white noise (PSD q_a) over t seconds:
    (p, v, Phi (2x2), Q (2x2))."""
    e = math.exp(-rate * t)
    one_m_e = -math.expm1(-rate * t)
    one_m_e2 = -math.expm1(-2.0 * rate * t)
    r = one_m_e / rate
    p = p0 + v_inf * t + (v0 - v_inf) * r
    v = v_inf + (v0 - v_inf) * e
    phi = np.array([[1.0, r], [0.0, e]])
    i_vv = one_m_e2 / (2.0 * rate)  # int e^{-2 rate s} ds
    i_pv = (r - i_vv) / rate  # int (1 - e^{-rate s}) / rate * e^{-rate s} ds
    i_pp = (t - 2.0 * r + i_vv) / (rate * rate)
    q = q_a * np.array([[i_pp, i_pv], [i_pv, i_vv]])
    return p, v, phi, q


def vertical_flow(
    p_d_m: float, v_d_mps: float, v_cmd_d_mps: float, dt_s: float, cfg: EkfConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """([p_d, v_d], Phi, Q) of the vertical loop a_z = clip(Kp_z (c - v), +-a_z_max) - k v.

    Both regimes are linear with a constant input, so each piece is solved exactly: clipped,
    v' = s a_z_max - k v; unclipped, v' = Kp_z c - (Kp_z + k) v. The switch times (where
    |Kp_z (c - v)| = a_z_max) are solved in closed form, and the vector field is continuous
    there, so Phi is the product of the pieces' transitions. Q: white acceleration noise
    (vertical_accel_noise_density_mps2_rthz), exact per piece. Vertical wind is not modelled.
    """
    kz, k = cfg.vertical_loop_gain_1ps, cfg.drag_coefficient_1ps
    a_max = cfg.vertical_accel_max_mps2
    q_a = cfg.process_noise_scale * cfg.vertical_accel_noise_density_mps2_rthz**2
    c = float(v_cmd_d_mps)
    p, v, rem = float(p_d_m), float(v_d_mps), float(dt_s)
    phi, q = np.eye(2), np.zeros((2, 2))
    clipped = abs(kz * (c - v)) > a_max
    for i in range(4):  # clipped -> linear, or (|c| beyond the clipped steady state) the reverse
        if clipped:
            sign = math.copysign(1.0, c - v)
            rate, v_inf = k, sign * a_max / k
            v_sw = c - sign * a_max / kz  # where |Kp_z (c - v)| = a_max
        else:
            rate, v_inf = kz + k, kz * c / (kz + k)
            v_sw = None  # |c - v| decreases monotonically towards |c - v_inf| ...
            if kz * abs(c - v_inf) > a_max:  # ... which may itself be clipped
                v_sw = c - math.copysign(1.0, c - v_inf) * a_max / kz
        t_piece = rem
        if v_sw is not None and i < 3 and v != v_inf:
            ratio = (v_sw - v_inf) / (v - v_inf)
            if 0.0 < ratio < 1.0:
                t_piece = min(rem, -math.log(ratio) / rate)
        p, v, f_p, q_p = _vertical_piece(p, v, t_piece, rate, v_inf, q_a)
        phi = f_p @ phi
        q = f_p @ q @ f_p.T + q_p
        rem -= t_piece
        if rem <= 1e-12:
            break
        clipped = not clipped
    return np.array([p, v]), phi, 0.5 * (q + q.T)


# ------------------------------------------------------------------------- measurement model


def _radii(lat_rad: float) -> tuple[float, float]:
    """Meridian (M) and prime-vertical (N) radii of curvature of WGS84 at a latitude [m]."""
    s2 = math.sin(lat_rad) ** 2
    w = math.sqrt(1.0 - _E2 * s2)
    return _A_M * (1.0 - _E2) / w**3, _A_M / w


@dataclass(frozen=True, kw_only=True)
class GeodeticOrigin:
    """The mission origin: a WGS84 point, origin of the local NED frame.

    GPS measurements are expressed as ``z = [(lat - lat0) s_lat, wrap(lon - lon0) s_lon, alt]``
    with constant scales ``s_lat = M0 + h0`` and ``s_lon = (N0 + h0) cos(lat0)`` [m/rad], so
    that the measurement is well conditioned; the model z = h(x) stays the exact, non-linear
    NED -> geodetic conversion of pymap3d.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    lat_rad: float = field(init=False, repr=False)
    lon_rad: float = field(init=False, repr=False)
    scale_lat_m_per_rad: float = field(init=False, repr=False)
    scale_lon_m_per_rad: float = field(init=False, repr=False)
    ecef_from_ned: np.ndarray = field(init=False, repr=False, compare=False)
    ecef_m: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, lo, hi in (("lat_deg", -89.0, 89.0), ("lon_deg", -180.0, 180.0)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"origin {name} = {v!r}: expected a finite number in [{lo}, {hi}]")
        if not (isinstance(self.alt_m, int | float) and math.isfinite(self.alt_m)):
            raise ValueError(f"origin alt_m = {self.alt_m!r}: expected a finite number")
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        m, n = _radii(lat)
        set_ = object.__setattr__
        set_(self, "lat_rad", lat)
        set_(self, "lon_rad", lon)
        set_(self, "scale_lat_m_per_rad", m + self.alt_m)
        set_(self, "scale_lon_m_per_rad", (n + self.alt_m) * math.cos(lat))
        set_(self, "ecef_from_ned", _ned_axes_in_ecef(lat, lon))
        xyz = pymap3d.geodetic2ecef(lat, lon, self.alt_m, _WGS84, deg=False)
        set_(self, "ecef_m", np.array(xyz, dtype=float))


def _ned_axes_in_ecef(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Columns: the north, east and down unit vectors at a geodetic point, in ECEF."""
    sp, cp = math.sin(lat_rad), math.cos(lat_rad)
    sl, cl = math.sin(lon_rad), math.cos(lon_rad)
    return np.array(
        [
            [-sp * cl, -sl, -cp * cl],
            [-sp * sl, cl, -cp * sl],
            [cp, 0.0, -sp],
        ]
    )


def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def geodetic_to_z(
    lat_rad: float, lon_rad: float, alt_m: float, origin: GeodeticOrigin
) -> np.ndarray:
    """Scaled geodetic measurement vector [m, m, m] (see GeodeticOrigin); radians in."""
    return np.array(
        [
            (lat_rad - origin.lat_rad) * origin.scale_lat_m_per_rad,
            _wrap_pi(lon_rad - origin.lon_rad) * origin.scale_lon_m_per_rad,
            alt_m,
        ]
    )


def h_position(
    x: np.ndarray,
    origin: GeodeticOrigin,
    seed_geo: tuple[float, float, float] | None = None,
) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Predicted scaled geodetic fix of state x, and the geodetic point (lat_rad, lon_rad, alt_m).

    Without ``seed_geo``: pymap3d.ned2geodetic (exact, ~85 us: pymap3d's ECEF -> geodetic is
    written for arrays). With ``seed_geo`` (a nearby geodetic point, e.g. the measured fix):
    Newton inversion of pymap3d.geodetic2ned (fast, closed form) with the analytic Jacobian,
    iterated until the NED residual is below NEWTON_TOL_M; quadratic convergence makes this one
    or two steps from a fix within kilometres. Both give the same point to well under 1 mm.
    """
    p = np.array([float(x[0]), float(x[1]), float(x[IDX_PD])])
    if seed_geo is None:
        lat, lon, alt = pymap3d.ned2geodetic(
            p[0], p[1], p[2], origin.lat_rad, origin.lon_rad, origin.alt_m, _WGS84, deg=False
        )
        geo = (float(lat), float(lon), float(alt))
    else:
        geo = _newton_ned2geodetic(p, origin, seed_geo)
    return geodetic_to_z(*geo, origin), geo


NEWTON_TOL_M = 1e-4
_NEWTON_MAX_ITER = 8


def geodetic2ecef(lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
    """WGS84 geodetic -> ECEF [m]: pymap3d.geodetic2ecef's formula on floats (no array
    handling: ~1 us instead of ~5 us; a test checks both agree)."""
    cl, sl = math.cos(lat_rad), math.sin(lat_rad)
    n = _A_M * _A_M / math.hypot(_A_M * cl, _B_M * sl)
    r = (n + alt_m) * cl
    return r * math.cos(lon_rad), r * math.sin(lon_rad), (n * (_B_M / _A_M) ** 2 + alt_m) * sl


def _newton_ned2geodetic(
    p_ned_m: np.ndarray, origin: GeodeticOrigin, seed_geo: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Solve ned(lat, lon, alt) = p_ned_m for (lat_rad, lon_rad, alt_m) by Newton.

    ned() is geodetic2ecef (pymap3d's formula) followed by the fixed rotation into the origin's NED axes
    (what pymap3d.geodetic2ned computes, without recomputing the origin every call).
    """
    lat, lon, alt = seed_geo
    rot = origin.ecef_from_ned.T
    for _ in range(_NEWTON_MAX_ITER):
        r = p_ned_m - rot @ (np.array(geodetic2ecef(lat, lon, alt)) - origin.ecef_m)
        if r @ r < NEWTON_TOL_M * NEWTON_TOL_M:
            return lat, lon, alt
        step = _geodetic_per_ned(lat, lon, alt, origin) @ r
        lat, lon, alt = lat + float(step[0]), lon + float(step[1]), alt + float(step[2])
    raise ArithmeticError(f"ned2geodetic Newton did not converge for p_ned_m = {p_ned_m!r}")


def _geodetic_per_ned(lat: float, lon: float, alt: float, origin: GeodeticOrigin) -> np.ndarray:
    """d(lat_rad, lon_rad, alt_m) / d(p_ned at the origin's frame) at a geodetic point.

    Rows: north / (M + h), east / ((N + h) cos lat) and up at the point (ECEF), times the
    origin's NED axes.
    """
    sp, cp = math.sin(lat), math.cos(lat)
    sl, cl = math.sin(lon), math.cos(lon)
    w = math.sqrt(1.0 - _E2 * sp * sp)
    n = _A_M / w
    m = n * (1.0 - _E2) / (w * w)
    kn = 1.0 / (m + alt)
    ke = 1.0 / ((n + alt) * cp)
    rows = np.array(
        [
            [-sp * cl * kn, -sp * sl * kn, cp * kn],
            [-sl * ke, cl * ke, 0.0],
            [cp * cl, cp * sl, sp],
        ]
    )
    return rows @ origin.ecef_from_ned


def H_position(geo: tuple[float, float, float], origin: GeodeticOrigin) -> np.ndarray:
    """3x10 Jacobian of h_position at the geodetic point ``geo`` = h's own (lat, lon, alt).

    d(lat) = north . dX / (M + h), d(lon) = east . dX / ((N + h) cos lat), d(alt) = up . dX,
    with dX = [north0, east0, down0] d(p_ned) the ECEF displacement; rows scaled as z.
    """
    jac = _geodetic_per_ned(*geo, origin)
    jac[0] *= origin.scale_lat_m_per_rad
    jac[1] *= origin.scale_lon_m_per_rad
    h = np.zeros((3, N_STATE))
    h[:, 0] = jac[:, 0]
    h[:, 1] = jac[:, 1]
    h[:, IDX_PD] = jac[:, 2]
    return h


def h(x: np.ndarray, origin: GeodeticOrigin, n_velocity: int = 0) -> np.ndarray:
    """Measurement model: scaled geodetic fix, then 0, 2 (n, e) or 3 (n, e, d) velocity terms."""
    z_pos, _ = h_position(x, origin)
    return np.concatenate([z_pos, velocity_rows(n_velocity) @ x])


def H(x: np.ndarray, origin: GeodeticOrigin, n_velocity: int = 0) -> np.ndarray:
    """Jacobian of h with respect to the state."""
    _, geo = h_position(x, origin)
    return np.vstack([H_position(geo, origin), velocity_rows(n_velocity)])


def velocity_rows(n_velocity: int) -> np.ndarray:
    """Rows of H for a GPS velocity of 0, 2 (north, east) or 3 (north, east, down) components."""
    if n_velocity not in (0, 2, 3):
        raise ValueError(f"n_velocity = {n_velocity!r}: expected 0, 2 or 3")
    rows = np.zeros((n_velocity, N_STATE))
    for i, col in enumerate((2, 3, IDX_VD)[:n_velocity]):
        rows[i, col] = 1.0
    return rows


def R(
    sigma_horizontal_m: float, sigma_vertical_m: float, sigma_velocity_mps: float, n_velocity: int
) -> np.ndarray:
    """Measurement noise of a fix: position (scaled geodetic ~ NED metres), then velocity."""
    diag = [sigma_horizontal_m**2, sigma_horizontal_m**2, sigma_vertical_m**2]
    diag += [sigma_velocity_mps**2] * n_velocity
    return np.diag(diag)
