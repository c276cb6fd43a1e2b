"""Pure metrics of an estimate against the truth: NEES and RMSE (for tests and flight summaries)."""

from __future__ import annotations

import numpy as np


def nees(err, P) -> np.ndarray | float:
    """Normalised estimation error squared e^T P^-1 e.

    ``err`` (..., n) and ``P`` (..., n, n) broadcast over leading axes; a scalar for one pair.
    Uses a Cholesky solve, so P must be symmetric positive definite (else LinAlgError).
    """
    e = np.asarray(err, float)
    p = np.asarray(P, float)
    if e.ndim < 1 or p.shape[-2:] != (e.shape[-1], e.shape[-1]):
        raise ValueError(
            f"err shape {e.shape} and P shape {p.shape}: expected (..., n) and (..., n, n)"
        )
    chol = np.linalg.cholesky(p)
    w = np.linalg.solve(chol, e[..., None])[..., 0]
    out = np.sum(w * w, axis=-1)
    return float(out) if out.ndim == 0 else out


def rmse(err) -> float:
    """Root-mean-square of the error norm: sqrt(mean_k ||e_k||^2) over the leading axes.

    ``err`` (k, n): one error vector per row (e.g. horizontal position error, metres); a 1-D
    input is treated as k scalar errors.
    """
    e = np.asarray(err, float)
    if e.size == 0:
        raise ValueError("err is empty: expected at least one error sample")
    if e.ndim == 1:
        e = e[:, None]
    return float(np.sqrt(np.mean(np.sum(e * e, axis=-1))))
