"""A certified shortcut past OSQP: the exact optimum of the MPC's QP when a guessed active set
is right, proven by the KKT conditions (no tolerance on the signs, none on the inactive rows).

The QP OSQP is given every step (``mpc.MpcController``) is strictly convex::

    minimise 1/2 V' P V + q' V   subject to   l <= A V <= u,        P positive definite,

so a point that satisfies its KKT conditions is its unique optimum. Every row has two bounds;
they are handled as 2m one-sided constraints ``g_j(V) = A2_j V - c_j <= 0`` on the stacked
matrix ``A2 = [A; -A]`` with ``c = [u; -l]``: index ``j < m`` is row j at its upper bound,
``j >= m`` row ``j - m`` at its lower one. For a working set ``W`` of such bounds the
equality-constrained optimum is closed form: with ``V_u = -P^-1 q`` (the unconstrained optimum)
and ``e0 = A2 V_u - c`` (> 0 exactly on the violated bounds),

    (A2_W P^-1 A2_W') lam = e0_W,    V = V_u - P^-1 A2_W' lam,    e = A2 V - c = e0 - A2 P^-1 A2_W' lam

(``A2 P^-1`` is precomputed; one small product and one LAPACK Cholesky solve per working set).
It is the QP's optimum iff (KKT): every bound outside ``W`` holds (``e <= 0``, zero tolerance;
this includes the opposite bound of each working row), every bound of ``W`` is met to
``ACTIVE_TOL`` m/s (rounding of the small solve) and every multiplier is ``>= 0`` (zero
tolerance). Stationarity ``P V + q + A2_W' lam = 0`` holds by construction. In OSQP's
convention ``y = +lam`` on a row at its upper bound and ``-lam`` at its lower one, so
``Certified.dual`` is a valid warm start for OSQP's dual. No signs are carried: the stacked
indices make every step a gather from precomputed matrices (issue 14: the per-correction cost
is the count of numpy calls, not arithmetic).

Starting from a guess (``shifted``: the previous step's active bounds shifted by one step;
none: the unconstrained optimum first), up to ``max_corrections`` active-set corrections are
tried: drop the bound whose multiplier is the most negative (per unit row norm), add the
violated bounds (one per group of rows on the same commands). Dropping every wrong-signed bound
at once (the textbook primal-dual step) made the working set collapse and refill over several
corrections on the bench's braking stretches; adding two per group, or guessing the previous
set unshifted, or trying both guesses, took more evaluations on the bench's loop
(docs/control.md). A dependent working set (its Cholesky fails) goes back to the last
independent one, drops its wrong-signed bounds and adds only the most violated bound j; when j
depends on the kept bounds (``a_j = sum z_i a_i``) the kept bound picked by the dual ratio test
of Goldfarb & Idnani (1983), the smallest ``lam_i / z_i`` over ``z_i > 0``, makes room for it
(e.g. the first step's speed and dv facets with the same normal, or a speed facet and the dv
facets that sum to it). Nothing certified within the budget returns None: the caller runs
OSQP. Pure numpy / LAPACK; no solver state.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dposv as _dposv

ACTIVE_TOL = 1e-9  # m/s: |g_j(V)| allowed on the bounds held active (rounding)

# np.dot: for a matrix-vector product of these sizes about half the cost of the @ operator
_dot = np.dot


class Certified(NamedTuple):
    """A KKT-certified optimum: commands ``v`` (n,); ``bounds`` (k,) the stacked indices of the
    bounds held active (``j < m``: row j at u, ``j >= m``: row j - m at l; in no particular
    order) and ``lam`` (k,) their multipliers (>= 0); ``corrections`` the active-set corrections
    it took (0: the guess, or the unconstrained optimum, was right); ``m`` the number of rows."""

    v: np.ndarray
    bounds: np.ndarray
    lam: np.ndarray
    corrections: int
    m: int

    @property
    def active(self) -> int:
        """The number of active rows."""
        return int(self.bounds.size)

    @property
    def rows(self) -> np.ndarray:
        """The active rows, ascending."""
        return np.sort(self.bounds % self.m)

    def dual(self, m: int | None = None) -> np.ndarray:
        """The full multiplier vector y (m,) in OSQP's convention (+ upper, - lower)."""
        y = np.zeros(self.m if m is None else m)
        upper = self.bounds < self.m
        y[self.bounds % self.m] = np.where(upper, self.lam, -self.lam)
        return y


_NO_BOUNDS = np.zeros(0, dtype=np.intp)


class ActiveSetShortcut:
    """Precomputed maps of one QP (P, A fixed; q, l, u change every step).

    ``p`` (n, n) positive definite (OSQP's P, full, not the upper triangle), ``a`` (m, n) dense,
    ``gain`` (n, k): ``q = gain @ b`` for the step's input vector ``b`` (k,), so that the
    unconstrained optimum is ``V_u = -(P^-1 gain) b``, one product. ``row_shift`` (m,): the
    row of the previous step each row's guess comes from (``shifted``; the identity if None).
    """

    def __init__(
        self,
        p: np.ndarray,
        a: np.ndarray,
        gain: np.ndarray,
        max_corrections: int,
        row_shift: np.ndarray | None = None,
    ):
        p = np.asarray(p, dtype=float)
        a = np.ascontiguousarray(a, dtype=float)
        factor = sla.cho_factor(p, lower=True)
        p_inv = sla.cho_solve(factor, np.eye(p.shape[0]))
        p_inv = 0.5 * (p_inv + p_inv.T)
        self.n, self.m = p.shape[0], a.shape[0]
        m = self.m
        self.a = a
        self.a2 = np.ascontiguousarray(np.vstack([a, -a]))
        self.a2_p_inv = np.ascontiguousarray(self.a2 @ p_inv)  # S A P^-1 (2m, n)
        self.unconstrained_gain = np.ascontiguousarray(-p_inv @ np.asarray(gain, dtype=float))
        self.max_corrections = int(max_corrections)
        self._empty = np.zeros(0)
        norms = np.linalg.norm(a, axis=1)
        inv = 1.0 / np.where(norms > 0.0, norms, 1.0)
        self.inv_norms2 = np.concatenate([inv, inv])
        self.opposite = np.concatenate([np.arange(m, 2 * m), np.arange(m)]).astype(np.intp)
        groups = _block_support_groups(a)
        self.groups2 = np.concatenate([groups, groups])
        shift = np.arange(m) if row_shift is None else np.asarray(row_shift, dtype=np.intp)
        if shift.shape != (m,):
            raise ValueError(f"row_shift: got shape {shift.shape}, expected ({m},)")
        self.bound_shift = np.concatenate([shift, shift + m])
        self._held = np.zeros(2 * m, dtype=bool)
        self.evaluations = 0  # working sets evaluated (load-insensitive counters for the bench)
        self.dependent = 0  # of which dependent (Cholesky failed)

    def unconstrained(self, b: np.ndarray) -> np.ndarray:
        """``V_u = -P^-1 q`` for the input vector ``b`` (a new array)."""
        return _dot(self.unconstrained_gain, b)

    def shifted(self, bounds: np.ndarray) -> np.ndarray | None:
        """The next step's guess from this step's active bounds: each row takes the state of
        its ``row_shift`` row (the warm start's shift); None when no bound is active."""
        if bounds.size == 0:
            return None
        held = self._held
        held[bounds] = True
        guess = held[self.bound_shift].nonzero()[0]
        held[bounds] = False
        return guess if guess.size else None

    def guess_from_dual(self, y: np.ndarray, tol: float) -> np.ndarray | None:
        """The next step's guess from an OSQP dual y (m,): rows with ``|y| > tol``, shifted."""
        ys = y[self.bound_shift[: self.m]]
        guess = np.concatenate(((ys > tol).nonzero()[0], (ys < -tol).nonzero()[0] + self.m))
        return guess if guess.size else None

    def solve(
        self, v_u: np.ndarray, l: np.ndarray, u: np.ndarray, guess: np.ndarray | None
    ) -> Certified | None:
        """The certified optimum from ``V_u`` and the bounds, or None (run the solver).

        ``guess``: stacked bound indices (k,) (see ``Certified.bounds``), or None (the
        unconstrained optimum first); it is not modified.
        """
        av_u = _dot(self.a, v_u)
        e0 = np.concatenate((av_u - u, l - av_u))  # > 0 exactly where a bound is violated
        corrections = 0
        if guess is None or guess.size == 0:
            if e0.max() <= 0.0:  # zero tolerance
                return Certified(v_u, _NO_BOUNDS, self._empty, 0, self.m)
            if self.max_corrections == 0:
                return None
            work = self._violated(e0)
            corrections = 1
            from_guess = False
        else:
            work, from_guess = guess, True
        a2, a2_p_inv, opposite = self.a2, self.a2_p_inv, self.opposite
        previous = None  # the last independent working set: (work, lam, ap_w, e, violated)
        while True:
            self.evaluations += 1
            ap_w = a2_p_inv[work]  # A2_W P^-1 (k, n)
            # (A2_W P^-1 A2_W')' in C order is the matrix itself in Fortran order: no copy
            ms = _dot(a2[work], ap_w.T)
            _, lam, info = _dposv(ms.T, e0[work])
            if info != 0:  # dependent working bounds
                self.dependent += 1
                work = None if previous is None else self._replace_dependent(*previous)
                previous = None  # a second dependent set in a row: give up
                if work is None:
                    return self.solve(v_u, l, u, None) if from_guess else None
                continue
            shift = _dot(lam, ap_w)  # P^-1 A2_W' lam (n,): V = V_u - shift
            e = e0 - _dot(a2, shift)
            residual = e[work]
            e[work] = -1.0  # the working bounds: checked against ACTIVE_TOL below
            e[opposite[work]] = -1.0  # their rows' other bounds: the margins (mm/s) >> 1e-9
            if e.max() <= 0.0 and lam.min() >= 0.0:
                if abs(residual).max() > ACTIVE_TOL:  # ill-conditioned working set
                    return None
                return Certified(v_u - shift, work, lam, corrections, self.m)
            if corrections >= self.max_corrections:
                return None
            corrections += 1
            add = self._violated(e)
            previous = (work, lam, ap_w, e, add)
            i = int(np.argmin(lam * self.inv_norms2[work]))
            if lam[i] < 0.0:  # drop the most wrong-signed bound only (per unit norm)
                work = np.concatenate((work[:i], work[i + 1 :], add))
            else:
                work = np.concatenate((work, add))
            if work.size == 0:  # every bound dropped: the unconstrained optimum again
                return self.solve(v_u, l, u, None) if from_guess else None

    def _violated(self, e: np.ndarray) -> np.ndarray:
        """The violated bounds (``e > 0``), at most one per group of rows on the same commands
        (the most violated per unit row norm): a 2-vector command can hold at most two facets,
        and the unconstrained optimum far outside a 16-gon violates several at once, which
        would make the working set dependent."""
        cand = (e > 0.0).nonzero()[0]
        if cand.size <= 1:
            return cand
        groups = self.groups2[cand]
        order = np.lexsort((-(e[cand] * self.inv_norms2[cand]), groups))
        ordered = groups[order]
        first = np.empty(ordered.size, dtype=bool)
        first[0] = True
        np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
        return cand[order[first]]

    def _replace_dependent(self, work, lam, ap_w, e, add) -> np.ndarray | None:
        """A working set after a dependent one: from the last independent ``work`` (multipliers
        ``lam``) drop the wrong-signed bounds, add only the most violated bound j of ``add``,
        and if j depends on the kept bounds drop the one the dual ratio test picks."""
        if add.size == 0:
            return None
        j = int(add[int(np.argmax(e[add] * self.inv_norms2[add]))])
        kept_mask = lam >= 0.0
        kept, lam_k, ap_k = work[kept_mask], lam[kept_mask], ap_w[kept_mask]
        if kept.size == 0:
            return np.array([j], dtype=np.intp)
        a2 = self.a2
        a2_k = a2[kept]
        _, z, info = _dposv(_dot(a2_k, ap_k.T).T, _dot(ap_k, a2[j]))  # a_j's coordinates
        if info != 0:
            return None
        if np.abs(a2[j] - _dot(z, a2_k)).max() > 1e-9 * np.abs(a2[j]).max():
            return np.append(kept, j)  # independent of the kept bounds: just add it
        positive = z > 1e-12
        if not positive.any():  # a_j is a non-positive combination: no bound to exchange
            return None
        ratio = np.where(positive, lam_k / np.where(positive, z, 1.0), np.inf)
        i = int(np.argmin(ratio))
        return np.append(np.delete(kept, i), j)


def _block_support_groups(a: np.ndarray) -> np.ndarray:
    """A group id per row of ``a``: rows touching the same 2-column blocks (the same commands
    v_i) share one."""
    touched = np.abs(a) > 0.0
    blocks = touched.reshape(a.shape[0], -1, 2).any(axis=2)
    _, groups = np.unique(blocks, axis=0, return_inverse=True)
    return groups.reshape(-1).astype(np.intp)
