"""A thin OSQP workspace for a QP that is set up once and re-solved every control period.

OSQP's Python wrapper (osqp 1.x) spends about 20 us per step outside the solver (clipping the
bounds against OSQP_INFTY, copying every info field into a namespace). The hot path here calls
the wrapper's compiled solver object directly when it exposes the expected methods, and the
public API otherwise (``fast=False`` forces it; a test checks both give the same iterates).
Bounds passed in must already lie within +-OSQP_INFTY (1e30).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import osqp

_FAST_METHODS = ("update_data_vec", "solve", "warm_start", "info", "solution")


class OsqpResult(NamedTuple):
    """One solve: OSQP status value, iterations, OSQP's own run time (s), primal and dual.

    A NamedTuple (immutable, and cheaper to build than a frozen dataclass in the hot path).
    """

    status_val: int
    iterations: int
    run_time_s: float
    x: np.ndarray
    y: np.ndarray


class OsqpWorkspace:
    """OSQP set up once; ``update`` changes only vectors, so the factorisation is reused."""

    def __init__(self, p, q, a, l, u, settings: dict, *, fast: bool = True) -> None:
        self._public = osqp.OSQP()
        self._public.setup(p, q, a, l, u, **settings)
        raw = getattr(self._public, "_solver", None)
        self.fast = bool(fast and raw is not None and all(hasattr(raw, m) for m in _FAST_METHODS))
        self._raw = raw if self.fast else None

    def update(self, *, q=None, l=None, u=None) -> None:
        """Replace the linear term and/or the bounds (full vectors)."""
        if self._raw is not None:
            self._raw.update_data_vec(q=q, l=l, u=u)
        else:
            kwargs = {k: v for k, v in (("q", q), ("l", l), ("u", u)) if v is not None}
            self._public.update(**kwargs)

    def warm_start(self, *, x=None, y=None) -> None:
        """Set the starting primal and/or dual iterate of the next solve."""
        if self._raw is not None:
            self._raw.warm_start(x=x, y=y)
        else:
            self._public.warm_start(x=x, y=y)

    def solve(self) -> OsqpResult:
        """Solve from the current warm start; never raises for a failed solve."""
        if self._raw is not None:
            self._raw.solve()
            info = self._raw.info
            sol = self._raw.solution
            return OsqpResult(
                status_val=int(info.status_val),
                iterations=int(info.iter),
                run_time_s=float(info.run_time),
                x=sol.x,
                y=sol.y,
            )
        res = self._public.solve(raise_error=False)
        return OsqpResult(
            status_val=int(res.info.status_val),
            iterations=int(res.info.iter),
            run_time_s=float(res.info.run_time),
            x=np.asarray(res.x),
            y=np.asarray(res.y),
        )
