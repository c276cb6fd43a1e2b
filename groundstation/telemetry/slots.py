"""Display geometry of the recording, pure (no rerun): the covariance ellipse on the map.

Frames: mission NED, horizontal ``[north, east]`` metres. (The per-slot secrecy series are
:func:`groundstation.metrics.slot_secrecy_bps_hz`.)
"""

from __future__ import annotations

import numpy as np


def covariance_ellipse_ne(p_ne_m, cov_ne_m2, *, n_sigma: float = 2.0, n_points: int = 33):
    """Closed ``n_sigma`` ellipse of a 2x2 horizontal covariance (m^2) around ``p_ne_m``, (n_points, 2).

    None when the covariance is not finite or not positive definite.
    """
    c = np.asarray(cov_ne_m2, float)
    if c.shape != (2, 2) or not np.all(np.isfinite(c)):
        return None
    w, v = np.linalg.eigh(0.5 * (c + c.T))
    if w[0] <= 0:
        return None
    a = np.linspace(0.0, 2 * np.pi, n_points)
    unit = np.column_stack([np.cos(a), np.sin(a)])
    return np.asarray(p_ne_m, float)[:2] + n_sigma * (unit * np.sqrt(w)) @ v.T
