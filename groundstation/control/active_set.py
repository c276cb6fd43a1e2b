"""A certified shortcut past OSQP: the exact optimum of the MPC's QP when a guessed active set
is right, proven by the KKT conditions (no tolerance on the signs, none on the inactive rows).

The QP OSQP is given every step (``mpc.MpcController``) is strictly convex::

    minimise 1/2 V' P V + q' V   subject to   l <= A V <= u,        P positive definite,

so a point that satisfies its KKT conditions is its unique optimum. Every row has two bounds;
they are handled as 2m one-sided constraints ``g_j(V) = A2_j V - c_j <= 0`` on the stacked
matrix ``A2 = [-A; A]`` with ``c = [-l; u]``: index ``j < m`` is row j at its lower bound,
``j >= m`` row ``j - m`` at its upper one. For a working set ``W`` of such bounds the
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
    bounds held active (``j < m``: row j at l, ``j >= m``: row j - m at u; in no particular
    order) and ``lam`` (k,) their multipliers (>= 0); ``corrections`` the active-set corrections
    it took (0: the guess, or the unconstrained optimum, was right); ``m`` the number of rows;
    ``full`` the shortcut's whole vector at the optimum (its ``v_slice``, ``out_slice``)."""

    v: np.ndarray
    bounds: np.ndarray
    lam: np.ndarray
    corrections: int
    m: int
    full: np.ndarray | None = None  # [e (2m); v (n); outputs (r)] (ActiveSetShortcut.solve)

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
        upper = self.bounds >= self.m
        y[self.bounds % self.m] = np.where(upper, self.lam, -self.lam)
        return y


_NO_BOUNDS = np.zeros(0, dtype=np.intp)


class ActiveSetShortcut:
    """Precomputed maps of one QP (P, A fixed; q, l, u affine in the step's input vector b).

    ``p`` (n, n) positive definite (OSQP's P, full, not the upper triangle), ``a`` (m, n) dense,
    ``gain`` (n, k): ``q = gain @ b``. The bounds and the extra outputs depend only on the
    first ``lead`` entries of b (``b_lead``): ``l0``, ``u0`` (m,) and ``center`` (m, lead) give
    ``l = l0 + center b_lead``, ``u = u0 + center b_lead`` (every row's width ``u - l`` is
    fixed); ``one`` < lead is the entry of b that is always 1 (the constant terms ride on it);
    ``output`` (r, n) and ``output_b`` (r, lead): extra outputs ``output V + output_b b_lead``
    (the plan and the prediction), computed with the certificate. ``row_shift`` (m,): the row of
    the previous step each row's guess comes from (``shifted``; the identity if None).

    Issue 14 (a step's cost is its count of numpy calls and the data it reads): two products
    give ``f = [e0 (2m); V_u (n); outputs (r)]``, the bounds' values at the unconstrained
    optimum, the optimum and its outputs (``V_u = G b``, then one product of ``[V_u; b_lead]``;
    the lower bounds' values are ``-e0_upper - (u - l)``). A working set W changes f by
    ``-Z_W' lam`` with ``Z = A2 P^-1 [A2' | I | output']`` precomputed, so an evaluation reads
    only the k rows ``Z_W``; its matrix ``A2_W P^-1 A2_W'`` is ``Z_W[:, W]``.
    """

    def __init__(
        self,
        p: np.ndarray,
        a: np.ndarray,
        gain: np.ndarray,
        max_corrections: int,
        row_shift: np.ndarray | None = None,
        *,
        l0: np.ndarray,
        u0: np.ndarray,
        center: np.ndarray,
        one: int,
        output: np.ndarray | None = None,
        output_b: np.ndarray | None = None,
    ):
        p = np.asarray(p, dtype=float)
        a = np.ascontiguousarray(a, dtype=float)
        gain = np.asarray(gain, dtype=float)
        factor = sla.cho_factor(p, lower=True)
        p_inv = sla.cho_solve(factor, np.eye(p.shape[0]))
        p_inv = 0.5 * (p_inv + p_inv.T)
        self.n, self.m = p.shape[0], a.shape[0]
        n, m = self.n, self.m
        center = np.asarray(center, dtype=float)
        lead = center.shape[1]
        if not 0 <= one < lead:
            raise ValueError(f"one: got {one!r}, expected an index below lead = {lead}")
        if output is None:
            output, output_b = np.zeros((0, n)), np.zeros((0, lead))
        l0, u0 = np.asarray(l0, dtype=float), np.asarray(u0, dtype=float)
        width = u0 - l0
        if np.any(width < 0.0):
            raise ValueError("bounds: expected l0 <= u0 on every row")
        self.a = a
        self.a2 = np.ascontiguousarray(np.vstack([-a, a]))  # [lower bounds; upper bounds]
        self.a2_p_inv = np.ascontiguousarray(self.a2 @ p_inv)  # A2 P^-1 (2m, n)
        self.unconstrained_gain = np.ascontiguousarray(-p_inv @ gain)  # V_u = G b
        self.lead = lead
        # [e0 upper (m); V_u (n); outputs (r)] = K [V_u; b_lead]; e0 upper = A V_u - u
        up = np.hstack([a, -center])
        up[:, n + one] -= u0
        self._k = np.ascontiguousarray(
            np.vstack(
                [
                    up,
                    np.hstack([np.eye(n), np.zeros((n, lead))]),
                    np.hstack([np.asarray(output, float), np.asarray(output_b, float)]),
                ]
            )
        )
        self._width = width  # e0 lower = l - A V_u = -(e0 upper) - (u - l)
        # a working set's effect on f: -Z_W' lam; Z's first 2m columns are A2 P^-1 A2'
        self._z = np.ascontiguousarray(
            self.a2_p_inv @ np.hstack([self.a2.T, np.eye(n), np.asarray(output, float).T])
        )
        self._z_flat = self._z.reshape(-1)
        self._v2 = np.zeros(n + lead)  # [V_u; b_lead]
        self._size = 2 * m + n + output.shape[0]
        self.v_slice = slice(2 * m, 2 * m + n)
        self.out_slice = slice(2 * m + n, self._size)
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
        held.put(bounds, True)
        guess = held.take(self.bound_shift).nonzero()[0]
        held.put(bounds, False)
        return guess if guess.size else None

    def guess_from_dual(self, y: np.ndarray, tol: float) -> np.ndarray | None:
        """The next step's guess from an OSQP dual y (m,): rows with ``|y| > tol``, shifted."""
        ys = y[self.bound_shift[: self.m]]
        guess = np.concatenate(((ys < -tol).nonzero()[0], (ys > tol).nonzero()[0] + self.m))
        return guess if guess.size else None

    def values(self, b: np.ndarray) -> np.ndarray:
        """``f = [e0 (2m); V_u (n); outputs (r)]`` at the unconstrained optimum (a new array)."""
        m, n = self.m, self.n
        v2 = self._v2
        np.dot(self.unconstrained_gain, b, out=v2[:n])
        v2[n:] = b[: self.lead]
        f0 = np.empty(self._size)
        np.dot(self._k, v2, out=f0[m:])
        low = f0[:m]
        np.negative(f0[m : 2 * m], out=low)
        np.subtract(low, self._width, out=low)
        return f0

    def solve(self, b: np.ndarray, guess: np.ndarray | None) -> Certified | None:
        """The certified optimum for the input vector ``b``, or None (run the solver).

        ``guess``: stacked bound indices (k,) (see ``Certified.bounds``), or None (the
        unconstrained optimum first); it is not modified.
        """
        return self._solve(self.values(b), guess)

    def _solve(self, f0: np.ndarray, guess: np.ndarray | None) -> Certified | None:
        m2 = 2 * self.m
        corrections = 0
        if guess is None or guess.size == 0:
            e0 = f0[:m2]
            if e0.max() <= 0.0:  # zero tolerance: > 0 exactly where a bound is violated
                return Certified(f0[self.v_slice], _NO_BOUNDS, self._empty, 0, self.m, f0)
            if self.max_corrections == 0:
                return None
            work = self._violated(e0)
            corrections = 1
            from_guess = False
        else:
            work, from_guess = guess, True
        z = self._z
        previous = None  # the last independent working set: (work, lam, e, violated)
        while True:
            self.evaluations += 1
            z_w = z.take(work, 0)  # (k, 2m + n + r): the working rows' effect on f
            # A2_W P^-1 A2_W' = Z_W[:, W] (symmetric: its transpose is the Fortran view)
            _, lam, info = _dposv(z_w.take(work, 1).T, f0.take(work))
            if info != 0:  # dependent working bounds
                self.dependent += 1
                work = None if previous is None else self._replace_dependent(*previous)
                previous = None  # a second dependent set in a row: give up
                if work is None:
                    return self._solve(f0, None) if from_guess else None
                continue
            f = f0 - _dot(lam, z_w)
            e = f[:m2]
            residual = e.take(work).tolist()
            e.put(work, -1.0)  # the working bounds: checked against ACTIVE_TOL below; their
            # rows' other bounds are at minus the row's width (the margins, mm/s, >> 1e-9)
            if e.max() <= 0.0 and min(lam.tolist()) >= 0.0:
                if max(map(abs, residual)) > ACTIVE_TOL:  # ill-conditioned working set
                    return None
                return Certified(f[self.v_slice], work, lam, corrections, self.m, f)
            if corrections >= self.max_corrections:
                return None
            corrections += 1
            e.put(self.opposite.take(work), -1.0)  # not candidates to add
            add = self._violated(e)
            previous = (work, lam, e, add)
            i = int((lam * self.inv_norms2.take(work)).argmin())
            if lam[i] < 0.0:  # drop the most wrong-signed bound only (per unit norm)
                work = np.concatenate((work[:i], work[i + 1 :], add))
            else:
                work = np.concatenate((work, add))
            if work.size == 0:  # every bound dropped: the unconstrained optimum again
                return self._solve(f0, None) if from_guess else None

    def _violated(self, e: np.ndarray) -> np.ndarray:
        """The violated bounds (``e > 0``), at most one per group of rows on the same commands
        (the most violated per unit row norm; ties: the lowest index), ordered by group: a
        2-vector command can hold at most two facets, and the unconstrained optimum far outside
        a 16-gon violates several at once, which would make the working set dependent."""
        cand = (e > 0.0).nonzero()[0]
        if cand.size <= 1:
            return cand
        if cand.size > 32:  # vectorised (a far-off unconstrained optimum)
            groups = self.groups2[cand]
            order = np.lexsort((-(e[cand] * self.inv_norms2[cand]), groups))
            ordered = groups[order]
            first = np.empty(ordered.size, dtype=bool)
            first[0] = True
            np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
            return cand[order[first]]
        best: dict[int, tuple[float, int]] = {}  # group -> (score, bound): a few candidates
        scores = (e.take(cand) * self.inv_norms2.take(cand)).tolist()
        for j, g, sc in zip(cand.tolist(), self.groups2.take(cand).tolist(), scores, strict=True):
            held = best.get(g)
            if held is None or sc > held[0]:
                best[g] = (sc, j)
        return np.array([best[g][1] for g in sorted(best)], dtype=np.intp)

    def _replace_dependent(self, work, lam, e, add) -> np.ndarray | None:
        """A working set after a dependent one: from the last independent ``work`` (multipliers
        ``lam``) drop the wrong-signed bounds, add only the most violated bound j of ``add``,
        and if j depends on the kept bounds drop the one the dual ratio test picks."""
        if add.size == 0:
            return None
        j = int(add[int(np.argmax(e[add] * self.inv_norms2[add]))])
        kept_mask = lam >= 0.0
        kept, lam_k = work[kept_mask], lam[kept_mask]
        if kept.size == 0:
            return np.array([j], dtype=np.intp)
        a2, width = self.a2, self._z.shape[1]
        a2_k = a2[kept]
        # a_j's coordinates z in the kept bounds: (A2_k P^-1 A2_k') z = A2_k P^-1 a_j
        zf = self._z_flat
        _, coef, info = _dposv(zf.take(np.add.outer(kept * width, kept)), zf.take(kept * width + j))
        if info != 0:
            return None
        if np.abs(a2[j] - _dot(coef, a2_k)).max() > 1e-9 * np.abs(a2[j]).max():
            return np.append(kept, j)  # independent of the kept bounds: just add it
        positive = coef > 1e-12
        if not positive.any():  # a_j is a non-positive combination: no bound to exchange
            return None
        ratio = np.where(positive, lam_k / np.where(positive, coef, 1.0), np.inf)
        i = int(np.argmin(ratio))
        return np.append(np.delete(kept, i), j)


def _block_support_groups(a: np.ndarray) -> np.ndarray:
    """A group id per row of ``a``: rows touching the same 2-column blocks (the same commands
    v_i) share one."""
    touched = np.abs(a) > 0.0
    blocks = touched.reshape(a.shape[0], -1, 2).any(axis=2)
    _, groups = np.unique(blocks, axis=0, return_inverse=True)
    return groups.reshape(-1).astype(np.intp)
