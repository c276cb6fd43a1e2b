"""State estimation: the drift EKF of the vehicle's horizontal state from noisy GPS telemetry."""

from .config import EkfConfig
from .ekf import DriftEkf, Estimate, EstimatorStatus, UpdateResult, UpdateStatus
from .measurement import GeodeticOrigin
from .metrics import nees, rmse
from .state import STATE_NAMES

__all__ = [
    "STATE_NAMES",
    "DriftEkf",
    "EkfConfig",
    "Estimate",
    "EstimatorStatus",
    "GeodeticOrigin",
    "UpdateResult",
    "UpdateStatus",
    "nees",
    "rmse",
]
