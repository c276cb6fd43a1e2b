"""State estimation: the drift EKF of the vehicle's horizontal state from noisy GPS telemetry.

The names below load with their module on first use (PEP 562's module ``__getattr__``): ``plan``
reaches ``estimation.wind`` for the drag law and so need not import filterpy and scipy.stats
(0.8-1.3 s) with the filter it never runs.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .config import EkfConfig
    from .ekf import DriftEkf, Estimate, EstimatorStatus, UpdateResult, UpdateStatus
    from .measurement import GeodeticOrigin
    from .metrics import nees, rmse
    from .state import STATE_NAMES

_MODULE_OF = {
    "EkfConfig": "config",
    "DriftEkf": "ekf",
    "Estimate": "ekf",
    "EstimatorStatus": "ekf",
    "UpdateResult": "ekf",
    "UpdateStatus": "ekf",
    "GeodeticOrigin": "measurement",
    "nees": "metrics",
    "rmse": "metrics",
    "STATE_NAMES": "state",
}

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


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{module}"), name)
