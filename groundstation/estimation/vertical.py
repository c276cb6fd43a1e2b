"""The vertical channel (state rows 8, 9: p_d, v_d): nearly-constant velocity, or the vehicle's
command-driven vertical loop when the ground station sends vertical commands."""

from __future__ import annotations

import math

import numpy as np

from .config import EkfConfig


def ncv_block(f: np.ndarray | None, q: np.ndarray | None, dt_s: float, cfg: EkfConfig) -> None:
    """Fill the vertical nearly-constant-velocity block of F and/or Q (rows/cols 8, 9)."""
    if f is not None:
        f[8, 8] = f[9, 9] = 1.0
        f[8, 9] = dt_s
    if q is not None:
        qz = cfg.process_noise_scale * cfg.vertical_accel_noise_density_mps2_rthz**2
        q[8, 8] = qz * dt_s**3 / 3.0
        q[8, 9] = q[9, 8] = qz * dt_s**2 / 2.0
        q[9, 9] = qz * dt_s


def _vertical_piece(
    p0: float, v0: float, t: float, rate: float, v_inf: float, q_a: float
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Exact solution of p' = v, v' = rate (v_inf - v) + white noise (PSD q_a) over t seconds:
    (p, v, Phi (2x2), Q (2x2))."""
    p, v, r, e, i_pp, i_pv, i_vv = _piece_terms(p0, v0, t, rate, v_inf)
    phi = np.array([[1.0, r], [0.0, e]])
    q = q_a * np.array([[i_pp, i_pv], [i_pv, i_vv]])
    return p, v, phi, q


def _piece_terms(
    p0: float, v0: float, t: float, rate: float, v_inf: float
) -> tuple[float, float, float, float, float, float, float]:
    """The scalars of one unclipped piece: (p, v, r, e, i_pp, i_pv, i_vv), Phi = [[1, r], [0, e]]
    and Q = q_a [[i_pp, i_pv], [i_pv, i_vv]]."""
    e = math.exp(-rate * t)
    one_m_e = -math.expm1(-rate * t)
    one_m_e2 = -math.expm1(-2.0 * rate * t)
    r = one_m_e / rate
    p = p0 + v_inf * t + (v0 - v_inf) * r
    v = v_inf + (v0 - v_inf) * e
    i_vv = one_m_e2 / (2.0 * rate)  # int e^{-2 rate s} ds
    i_pv = (r - i_vv) / rate  # int (1 - e^{-rate s}) / rate * e^{-rate s} ds
    i_pp = (t - 2.0 * r + i_vv) / (rate * rate)
    return p, v, r, e, i_pp, i_pv, i_vv


def _vertical_constant_accel(
    p0: float, v0: float, t: float, a: float, q_a: float
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """p' = v, v' = a + white noise (PSD q_a) over t seconds (the clipped loop without drag):
    (p, v, Phi (2x2), Q (2x2))."""
    phi = np.array([[1.0, t], [0.0, 1.0]])
    q = q_a * np.array([[t**3 / 3.0, t**2 / 2.0], [t**2 / 2.0, t]])
    return p0 + v0 * t + 0.5 * a * t * t, v0 + a * t, phi, q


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
    kz, k = cfg.vertical_velocity_gain_per_s, cfg.drag_per_s
    a_max = cfg.vertical_accel_max_mps2
    q_a = cfg.process_noise_scale * cfg.vertical_accel_noise_density_mps2_rthz**2
    c = float(v_cmd_d_mps)
    p, v, rem = float(p_d_m), float(v_d_mps), float(dt_s)
    clipped = abs(kz * (c - v)) > a_max
    if not clipped:
        rate, v_inf = kz + k, kz * c / (kz + k)
        if not kz * abs(c - v_inf) > a_max:  # one unclipped piece over the whole interval
            return _one_piece(p, v, rem, rate, v_inf, q_a)
    return _pieces(p, v, c, rem, cfg)


def _pieces(
    p: float, v: float, c: float, rem: float, cfg: EkfConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """vertical_flow piece by piece (every case; the tests' reference for ``_one_piece``)."""
    kz, k = cfg.vertical_velocity_gain_per_s, cfg.drag_per_s
    a_max = cfg.vertical_accel_max_mps2
    q_a = cfg.process_noise_scale * cfg.vertical_accel_noise_density_mps2_rthz**2
    clipped = abs(kz * (c - v)) > a_max
    phi, q = np.eye(2), np.zeros((2, 2))
    for i in range(4):  # clipped -> linear, or (|c| beyond the clipped steady state) the reverse
        if clipped:
            sign = math.copysign(1.0, c - v)
            rate, v_inf = k, (sign * a_max / k if k > 0.0 else math.inf)
            v_sw = c - sign * a_max / kz  # where |Kp_z (c - v)| = a_max
        else:
            rate, v_inf = kz + k, kz * c / (kz + k)
            v_sw = None  # |c - v| decreases monotonically towards |c - v_inf| ...
            if kz * abs(c - v_inf) > a_max:  # ... which may itself be clipped
                v_sw = c - math.copysign(1.0, c - v_inf) * a_max / kz
        t_piece = rem
        if clipped and k == 0.0:  # no drag: constant acceleration s a_max until v = v_sw
            t_sw = (v_sw - v) / (sign * a_max)
            if i < 3 and t_sw > 0.0:
                t_piece = min(rem, t_sw)
            p, v, f_p, q_p = _vertical_constant_accel(p, v, t_piece, sign * a_max, q_a)
        else:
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


def _one_piece(
    p0: float, v0: float, t: float, rate: float, v_inf: float, q_a: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """vertical_flow's result when the loop stays unclipped for the whole interval (the common
    case), on floats: the same operations as its loop's single pass. That pass computes
    ``Phi = Phi_1 @ I`` and ``Q = Phi_1 @ 0 @ Phi_1' + Q_1``, which are Phi_1 and ``+0.0 + Q_1``
    exactly (products by 1 and 0 and sums with +0 are exact; Phi_1's entries are >= 0, so the
    zero products are +0), then ``0.5 (Q + Q')``. Bit-identical (tests/estimation/test_models.py);
    1.6 us against 8.8 (~1800 calls per flight)."""
    p, v, r, e, i_pp, i_pv, i_vv = _piece_terms(p0, v0, t, rate, v_inf)
    q_pp, q_pv, q_vv = 0.0 + q_a * i_pp, 0.0 + q_a * i_pv, 0.0 + q_a * i_vv
    q_pp, q_pv, q_vv = 0.5 * (q_pp + q_pp), 0.5 * (q_pv + q_pv), 0.5 * (q_vv + q_vv)
    return (
        np.array([p, v]),
        np.array([[1.0, r], [0.0, e]]),
        np.array([[q_pp, q_pv], [q_pv, q_vv]]),
    )
