"""The process model of the drift EKF: f and F over an interval with the command held (Q:
``propagate``, or ``linear.process_noise`` in the unsaturated regime).

``propagate`` picks the closed form (``linear``) when the horizontal loop is unsaturated at both
ends of the interval, else the clipped flow (``clipped``); the vertical channel is ``vertical``'s.
"""

from __future__ import annotations

import math

import numpy as np

from .clipped import clipped_flow
from .config import EkfConfig
from .linear import linear_model
from .vertical import vertical_flow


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
    # the clip at either end: |Kp (v_cmd - v)| > a_max at the start and at the linear end
    c_n, c_e = c.tolist()
    kp, a_max = cfg.velocity_gain_per_s, cfg.accel_max_mps2
    clipped = (
        kp * math.hypot(c_n - x.item(2), c_e - x.item(3)) > a_max
        or kp * math.hypot(c_n - x_lin.item(2), c_e - x_lin.item(3)) > a_max
    )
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


def f(x: np.ndarray, v_cmd_ne_mps: np.ndarray, dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """The process model: state after dt_s seconds with the command held."""
    return propagate(x, v_cmd_ne_mps, dt_s, cfg)[0]


def F(x: np.ndarray, v_cmd_ne_mps: np.ndarray, dt_s: float, cfg: EkfConfig) -> np.ndarray:
    """Jacobian of f with respect to the state."""
    return propagate(x, v_cmd_ne_mps, dt_s, cfg)[1]
