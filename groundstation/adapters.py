"""Adapters from the numerical cores to the flight loop's seams (``flight.Estimator``/``Controller``).

The cores (``estimation``, ``control``) know nothing of MAVLink records or of the flight loop; these
thin classes feed them the decoded telemetry and turn their results into ``StateEstimate`` and
``ControlOutput``.
"""

from __future__ import annotations

import numpy as np

from .flight import ControlOutput, StateEstimate
from .frames import LocalFrame
from .link import codec


class GpsPassthrough:
    """No filtering: the latest reported position and velocity (GLOBAL_POSITION_INT).

    The baseline estimator, and the fallback used with ``--estimator raw``.
    """

    def __init__(self, frame: LocalFrame, *, stale_after_s: float = 1.0):
        self.frame = frame
        self.stale_after_s = stale_after_s
        self._last: codec.GlobalPosition | None = None
        self._p: np.ndarray | None = None

    def on_record(self, rec) -> None:
        if isinstance(rec, codec.GlobalPosition):
            if self._last is None or rec.t_s >= self._last.t_s:
                self._last = rec
                self._p = self.frame.to_ned(rec.lat_deg, rec.lon_deg, rec.alt_msl_m)

    def on_command(self, t_s: float, v_ned_mps) -> None:
        pass

    def estimate(self, t_s: float) -> StateEstimate | None:
        if self._last is None or self._p is None:
            return None
        stale = t_s - self._last.t_s > self.stale_after_s
        return StateEstimate(
            t_s=self._last.t_s,
            p_ned_m=self._p[:2].copy(),
            v_ned_mps=self._last.v_ned_mps[:2].copy(),
            drift_ned_mps=np.zeros(2),
            down_m=float(self._p[2]),
            status="degraded" if stale else "ok",
        )


class ProportionalTracker:
    """Velocity feed-forward plus proportional position feedback: v = v_ref + kp (p_ref - p)."""

    def __init__(self, reference, *, kp_per_s: float):
        self.reference = reference
        self.kp_per_s = kp_per_s

    def command(self, k: int, est: StateEstimate) -> ControlOutput:
        i = min(k, self.reference.n_samples - 1)
        p_ref, v_ref = self.reference.p_m[i], self.reference.v_mps[i]
        v = v_ref + self.kp_per_s * (p_ref - est.p_ned_m)
        return ControlOutput(v_ned_mps=v)
