"""The drift EKF's state vector: its layout, and the drift re-expressed when the command changes.

State (n = 10), local NED frame at the mission origin, SI units::

    0 p_n, 1 p_e      horizontal position [m]
    2 v_n, 3 v_e      horizontal ground velocity [m/s]
    4 d_n, 5 d_e      wind-induced drift [m/s]: d = g (w - v_cmd), g = k_drag / (Kp + k_drag)
    6 t_n, 7 t_e      turbulent part of the wind (Dryden, first-order Gauss-Markov) [m/s]
    8 p_d             down position [m]
    9 v_d             down velocity [m/s]

``d`` is the steady-state velocity error the onboard loop (no integrator) leaves: with the
command held, ``v -> v_cmd + d``. The horizontal axes are interleaved (north, east) so that a
per-axis block ``A`` of [p, v, d, t] is ``np.kron(A, I2)`` in rows/columns 0..7.
"""

from __future__ import annotations

import numpy as np

from .config import EkfConfig

N_STATE = 10
STATE_NAMES = ("p_n", "p_e", "v_n", "v_e", "d_n", "d_e", "t_n", "t_e", "p_d", "v_d")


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
    """Total horizontal wind w = d / g + v_cmd [m/s, NED, velocity of the air]; NaN when g = 0
    (no drag: the wind leaves no drift to observe it by)."""
    g = cfg.drift_gain
    if g == 0.0:
        return np.full(2, np.nan)
    return x[4:6] / g + np.asarray(v_cmd_ne_mps, float)[:2]
