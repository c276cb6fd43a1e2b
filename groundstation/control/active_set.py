"""A certified shortcut past OSQP: the exact optimum of the MPC's QP when a guessed active set
is right, proven by the KKT conditions (no tolerance on the signs, none on the inactive rows).

The QP OSQP is given every step (``mpc.MpcController``) is strictly convex::

    minimise 1/2 V' P V + q' V   subject to   l <= A V <= u,        P positive definite,

so a point that satisfies its KKT conditions is its unique optimum. For a working set ``W``
of rows held at one of their bounds (``b_W``: ``u`` for rows with sign +1, ``l`` for -1) the
equality-constrained optimum is closed form: with ``V_u = -P^-1 q`` (the unconstrained optimum)
and ``M = A P^-1 A'`` (its rows W formed per step from ``A P^-1``, precomputed once),

    lambda_W = M_WW^-1 (A_W V_u - b_W),    V = V_u - P^-1 A_W' lambda_W,    A V = A V_u - M_:W lambda_W.

It is the QP's optimum iff (KKT): every row outside ``W`` lies within ``[l, u]`` (checked with
zero tolerance), every row of ``W`` is at its bound (to ``ACTIVE_TOL`` m/s: rounding of the
small linear solve), and every multiplier has its row's sign (``lambda_i s_i >= 0``, zero
tolerance). Stationarity ``P V + q + A_W' lambda_W = 0`` holds by construction. OSQP's
multiplier convention is the same (``y > 0`` at an upper bound, ``< 0`` at a lower one), so
``y`` is a valid warm start for OSQP's dual.

Starting from a guess (the previous step's active set shifted by one step; empty: the
unconstrained optimum first), up to ``max_corrections`` active-set corrections are tried:
drop the row whose multiplier is the most wrong-signed (per unit row norm), add the rows the
candidate violates (with the violated side, one per group of rows on the same commands).
Dropping every wrong-signed row at once (the textbook primal-dual step) made the working set
collapse and refill over several corrections on the bench's braking stretches: measured on
its loop, 9 steps needed 4 or more corrections or OSQP that way, 3 this way (none OSQP).
Nothing certified within the budget returns None: the caller runs OSQP. Pure numpy / LAPACK;
no solver state.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dposv as _dposv

ACTIVE_TOL = 1e-9  # m/s: |A_W V - b_W| allowed on the rows held at their bound (rounding)


class Certified(NamedTuple):
    """A KKT-certified optimum: commands ``v`` (n,); ``rows`` the active rows and ``lam`` their
    multipliers in OSQP's convention (``y[rows] = lam``, zero elsewhere); ``sign`` (m,) int8,
    +1 / -1 on the rows held at their upper / lower bound, 0 elsewhere; ``corrections`` the
    active-set corrections it took (0: the guess, or the unconstrained optimum, was right)."""

    v: np.ndarray
    rows: np.ndarray
    lam: np.ndarray
    sign: np.ndarray
    corrections: int

    @property
    def active(self) -> int:
        """The number of active rows."""
        return int(self.rows.size)

    def dual(self, m: int) -> np.ndarray:
        """The full multiplier vector y (m,)."""
        y = np.zeros(m)
        y[self.rows] = self.lam
        return y


_NO_ROWS = np.zeros(0, dtype=np.intp)


class ActiveSetShortcut:
    """Precomputed maps of one QP (P, A fixed; q, l, u change every step).

    ``p`` (n, n) positive definite (OSQP's P, full, not the upper triangle), ``a`` (m, n) dense,
    ``gain`` (n, k): ``q = gain @ b`` for the step's input vector ``b`` (k,), so that the
    unconstrained optimum is ``V_u = -(P^-1 gain) b``, one product.
    """

    def __init__(self, p: np.ndarray, a: np.ndarray, gain: np.ndarray, max_corrections: int):
        p = np.asarray(p, dtype=float)
        a = np.ascontiguousarray(a, dtype=float)
        factor = sla.cho_factor(p, lower=True)
        p_inv = sla.cho_solve(factor, np.eye(p.shape[0]))
        p_inv = 0.5 * (p_inv + p_inv.T)
        self.n, self.m = p.shape[0], a.shape[0]
        self.a = a
        self.unconstrained_gain = np.ascontiguousarray(-p_inv @ np.asarray(gain, dtype=float))
        self.a_p_inv = np.ascontiguousarray(a @ p_inv)  # A P^-1 (m, n): V = V_u - lam @ rows
        self.max_corrections = int(max_corrections)
        self._empty = np.zeros(0)
        self.row_norms = np.linalg.norm(a, axis=1)
        self.inv_row_norms = 1.0 / np.where(self.row_norms > 0.0, self.row_norms, 1.0)
        self.parallel_pairs = _parallel_pairs(a, self.row_norms)
        self.row_groups = _block_support_groups(a)

    def unconstrained(self, b: np.ndarray) -> np.ndarray:
        """``V_u = -P^-1 q`` for the input vector ``b`` (a new array)."""
        return self.unconstrained_gain @ b

    def solve(
        self, v_u: np.ndarray, l: np.ndarray, u: np.ndarray, guess: np.ndarray | None
    ) -> Certified | None:
        """The certified optimum from ``V_u`` and the bounds, or None (run the solver).

        ``guess`` (m,) int8 of 0 / +1 (upper bound active) / -1 (lower), or None (the
        unconstrained optimum first); it is not modified.
        """
        av_u = self.a @ v_u
        corrections = 0
        if guess is None:
            excess = np.maximum(av_u - u, l - av_u)  # > 0 exactly where a row is violated
            if excess.max() <= 0.0:  # zero tolerance
                return Certified(v_u, _NO_ROWS, self._empty, np.zeros(self.m, np.int8), 0)
            if self.max_corrections == 0:
                return None
            sign = np.zeros(self.m, dtype=np.int8)
            self._add_violated(sign, av_u, u, excess)
            corrections = 1
            owned = True
        else:
            sign, owned = guess, False  # copied before the first change
        a_p_inv, a_mat = self.a_p_inv, self.a
        previous = None  # (rows, signs, lam * s, av) of the last non-singular working set
        while True:
            rows = np.flatnonzero(sign)
            if rows.size == 0:  # every guessed row dropped: the unconstrained optimum again
                return self.solve(v_u, l, u, None) if guess is not None else None
            s = sign[rows]
            ap_w = a_p_inv[
                rows
            ]  # A_W P^-1 (k, n): M_WW = A_W P^-1 A_W', M_:W lam = A P^-1 A_W' lam
            b_w = np.where(s > 0, u[rows], l[rows])
            _, lam, info = _dposv(ap_w @ a_mat[rows].T, av_u[rows] - b_w)
            if info != 0:  # dependent working rows
                if previous is None:  # the guess itself: start from the unconstrained optimum
                    return self.solve(v_u, l, u, None) if guess is not None else None
                rows_p, s_p, lam_s_p, av_p = previous
                sign = np.zeros(self.m, dtype=np.int8)
                sign[rows_p] = s_p
                sign = self._add_one(sign, rows_p, lam_s_p, av_p, l, u)
                previous = None  # a second dependent set in a row: give up
                if sign is None:
                    return None
                continue
            shift = lam @ ap_w  # P^-1 A_W' lam (n,): V = V_u - shift
            av = av_u - a_mat @ shift
            excess = np.maximum(av - u, l - av)
            excess[rows] = -1.0  # the working rows: checked against their bound below
            lam_s = lam * s  # >= 0 for the right sign
            if excess.max() <= 0.0 and lam_s.min() >= 0.0:
                if np.abs(av[rows] - b_w).max() > ACTIVE_TOL:  # ill-conditioned working set
                    return None
                return Certified(v_u - shift, rows, lam, sign, corrections)
            if corrections >= self.max_corrections:
                return None
            corrections += 1
            if not owned:
                sign, owned = sign.copy(), True
            previous = (rows, s, lam_s, av)
            i_wrong = int(np.argmin(lam_s / self.row_norms[rows]))
            if lam_s[i_wrong] < 0.0:  # drop the most wrong-signed row only (per unit norm)
                sign[rows[i_wrong]] = 0
            self._add_violated(sign, av, u, excess)

    def _add_violated(self, sign, av, u, excess) -> None:
        """Add the violated rows (``excess > 0``) to the working set, at most one per group of
        rows on the same commands (the most violated per unit row norm): a 2-vector command can
        hold at most two facets, and the unconstrained optimum far outside a 16-gon violates
        several at once, which would make the working set dependent."""
        cand = np.flatnonzero(excess > 0.0)
        if cand.size > 1:
            per_norm = (excess[cand] * self.inv_row_norms[cand]).tolist()
            groups = self.row_groups[cand].tolist()
            best: dict[int, tuple[float, int]] = {}
            for r, e, g in zip(cand.tolist(), per_norm, groups, strict=True):
                if g not in best or e > best[g][0]:
                    best[g] = (e, r)
            cand = np.array([r for _, r in best.values()], dtype=np.intp)
        sign[cand] = np.where(av[cand] > u[cand], 1, -1)

    def _add_one(self, sign, rows, lam_s, av, l, u) -> np.ndarray | None:
        """The cautious correction after a dependent working set: from the last independent
        one, drop the wrong-signed rows and add only the most violated row (per unit row norm),
        replacing any row parallel to it (parallel rows are one constraint with two bounds, e.g.
        the first step's speed and dv facets with the same normal: only the tighter can hold)."""
        excess = np.maximum(av - u, l - av) / self.row_norms
        excess[rows] = -np.inf
        r = int(np.argmax(excess))
        if not excess[r] > 0.0:
            return None
        sign[rows[lam_s < 0.0]] = 0
        pairs = self.parallel_pairs
        if pairs.shape[0]:
            twins = np.concatenate([pairs[pairs[:, 0] == r, 1], pairs[pairs[:, 1] == r, 0]])
            sign[twins] = 0
        sign[r] = 1 if av[r] > u[r] else -1
        return sign


def _parallel_pairs(a: np.ndarray, norms: np.ndarray) -> np.ndarray:
    """Index pairs (k, 2) of rows of ``a`` that are parallel (equal or opposite directions)."""
    unit = a / np.where(norms > 0.0, norms, 1.0)[:, None]
    cos = np.abs(unit @ unit.T)
    i, j = np.nonzero(np.triu(cos > 1.0 - 1e-12, k=1))
    return np.column_stack([i, j]).astype(np.intp)


def _block_support_groups(a: np.ndarray) -> np.ndarray:
    """A group id per row of ``a``: rows touching the same 2-column blocks (the same commands
    v_i) share one."""
    touched = np.abs(a) > 0.0
    blocks = touched.reshape(a.shape[0], -1, 2).any(axis=2)
    _, groups = np.unique(blocks, axis=0, return_inverse=True)
    return groups.reshape(-1).astype(np.intp)
