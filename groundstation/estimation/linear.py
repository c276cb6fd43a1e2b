"""The unsaturated process model in closed form: transition F, input B and process noise Q.

In the unsaturated regime the horizontal dynamics per axis [p, v, d, t] are linear,
``dv/dt = a (v_cmd + d - v)`` with ``a = Kp + k_drag``, ``dd/dt = g (dw_steady/dt + dt/dt)``,
``dt/dt = -t / tau + noise``: the transition below is exact (checked against expm), and
``Q = int_0^dt Phi G Qc G^T Phi^T`` is integrated by composite Gauss-Legendre (checked against
Van Loan). Axes interleaved as in ``state``; the vertical block (rows/cols 8, 9) is the
nearly-constant-velocity model of ``vertical.ncv_block``.
"""

from __future__ import annotations

import math

import numpy as np

from .config import EkfConfig
from .state import N_STATE
from .vertical import ncv_block

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(6)
_QUAD_SEGMENT_S = 0.25  # composite Gauss-Legendre: one 6-point rule per segment of this length


def _phi_axis(s: np.ndarray, cfg: EkfConfig) -> np.ndarray:
    """Closed-form transition of one horizontal axis [p, v, d, t] over times ``s`` -> (m, 4, 4)."""
    a = cfg.response_rate_per_s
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
    a = cfg.response_rate_per_s
    one_m_ea = -math.expm1(-a * dt_s)
    return np.array([dt_s - one_m_ea / a, one_m_ea, 0.0, 0.0])


def noise_density_axis(cfg: EkfConfig) -> np.ndarray:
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


_QUADRATURES: dict[float, tuple[np.ndarray, np.ndarray]] = {}
_QUADRATURES_MAX = 4096


def _quadrature(dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the composite 6-point Gauss-Legendre rule on [0, dt_s] (read-only
    arrays, remembered by the exact dt_s: a pure function of it; a flight's intervals repeat)."""
    hit = _QUADRATURES.get(dt_s)
    if hit is None:
        if len(_QUADRATURES) >= _QUADRATURES_MAX:
            _QUADRATURES.clear()
        hit = _QUADRATURES[dt_s] = _quadrature_of(dt_s)
    return hit


def _quadrature_of(dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    n_seg = max(1, math.ceil(dt_s / _QUAD_SEGMENT_S))
    h = dt_s / n_seg
    starts = np.arange(n_seg) * h
    s = (starts[:, None] + 0.5 * h * (_GL_NODES[None, :] + 1.0)).ravel()
    w = np.tile(0.5 * h * _GL_WEIGHTS, n_seg)
    s.flags.writeable = w.flags.writeable = False
    return s, w


def _noise_integral(phi: np.ndarray, w: np.ndarray, cfg: EkfConfig) -> np.ndarray:
    """sum_m w_m Phi_m G Qc G^T Phi_m^T of one axis, from the transitions at the nodes."""
    a = (phi @ noise_density_axis(cfg)) * w[:, None, None]
    q = a.transpose(1, 0, 2).reshape(4, -1) @ phi.transpose(1, 0, 2).reshape(4, -1).T
    return 0.5 * (q + q.T)


def process_noise_axis(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Q_d = int_0^dt Phi(s) G Qc G^T Phi(s)^T ds of one horizontal axis (composite Gauss-Legendre)."""
    s, w = _quadrature(dt_s)
    return _noise_integral(_phi_axis(s, cfg), w, cfg)


def interleave(a4: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Write a per-axis (4, k) block into out[:8, :2k] for both axes: np.kron(a4, I2)."""
    k = a4.shape[1]
    out[0:8:2, 0 : 2 * k : 2] = a4
    out[1:8:2, 1 : 2 * k : 2] = a4
    return out


def transition_matrix(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Full 10x10 transition F in the unsaturated regime (axes interleaved, vertical NCV)."""
    f = interleave(transition_matrix_axis(dt_s, cfg), np.zeros((N_STATE, N_STATE)))
    ncv_block(f, None, dt_s, cfg)
    return f


def process_noise(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Full 10x10 discrete process noise Q for an interval of dt_s seconds."""
    q = interleave(process_noise_axis(dt_s, cfg), np.zeros((N_STATE, N_STATE)))
    ncv_block(None, q, dt_s, cfg)
    return q


def linear_model(dt_s: float, cfg: EkfConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, B, Q) of the unsaturated model over dt_s: transition_matrix, input_matrix and
    process_noise in one pass (one evaluation of the closed form at dt_s and the nodes)."""
    s, w = _quadrature(dt_s)
    phi = _phi_axis(np.concatenate([[dt_s], s]), cfg)
    f = interleave(phi[0], np.zeros((N_STATE, N_STATE)))
    q = interleave(_noise_integral(phi[1:], w, cfg), np.zeros((N_STATE, N_STATE)))
    ncv_block(f, q, dt_s, cfg)
    return f, input_matrix(dt_s, cfg), q


def input_matrix(dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """10x2 response of the full state to a held horizontal velocity command (unsaturated)."""
    return interleave(_input_axis(dt_s, cfg)[:, None], np.zeros((N_STATE, 2)))
