"""Power sub-problem (paper (14)-(17)) for a fixed trajectory.

Per slot the objective ``f_n(p) = log2(1 + a_n p) - log2(1 + e_n p)`` is concave and increasing
in ``p >= 0`` when ``a_n > e_n`` (Bob's SNR per watt above Eve's) and non-positive otherwise, so
the sub-problem is in fact convex once slots with ``a_n <= e_n`` get zero power. Its KKT
conditions give a water-filling: ``f_n'(p_n) = lambda`` clipped to ``[0, cap_n]``, with one
multiplier ``lambda`` for the budget, found by bisection. ``power_sca_w`` is the paper's SCA
solve (15)-(17) with IPOPT, kept as an independent check.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["power_at_multiplier_w", "power_sca_w", "water_fill_w"]

_LN2 = math.log(2.0)


def power_at_multiplier_w(
    a: NDArray, e: NDArray, cap_w: NDArray, lam: float
) -> NDArray[np.float64]:
    """Power per slot (W) maximising ``f_n(p) - lam p`` on ``[0, cap_n]``.

    ``f_n'(p) = (a - e) / (ln2 (1 + a p)(1 + e p))``; solving ``f_n'(p) = lam`` gives the
    positive root of ``a e p^2 + (a + e) p + 1 - (a - e) / (lam ln2) = 0``.
    """
    a = np.asarray(a, dtype=float)
    e = np.asarray(e, dtype=float)
    good = a > e
    if lam <= 0:
        return np.where(good, cap_w, 0.0)
    k = np.where(good, (a - e) / (lam * _LN2), 0.0)
    c = 1.0 - k
    b = a + e
    qa = a * e
    disc = np.maximum(b * b - 4.0 * qa * c, 0.0)
    # stable positive root of qa p^2 + b p + c = 0 when c < 0: p = -2c / (b + sqrt(disc))
    p = np.where(c < 0, -2.0 * c / (b + np.sqrt(disc)), 0.0)
    return np.clip(np.where(good, p, 0.0), 0.0, cap_w)


def water_fill_w(
    a: NDArray, e: NDArray, cap_w: NDArray, budget_w: float, *, tol: float = 1e-13
) -> NDArray[np.float64]:
    """Exact optimum of the power sub-problem: ``max sum f_n(p_n)`` s.t. ``sum p_n <= budget_w``,
    ``0 <= p_n <= cap_n`` (cap from causality and the peak). Powers in W."""
    a = np.asarray(a, dtype=float)
    e = np.asarray(e, dtype=float)
    cap_w = np.asarray(cap_w, dtype=float)
    full = power_at_multiplier_w(a, e, cap_w, 0.0)
    if np.sum(full) <= budget_w:
        return full
    lo, hi = 0.0, float(np.max(np.where(a > e, (a - e) / _LN2, 0.0)))  # f'(0) <= hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.sum(power_at_multiplier_w(a, e, cap_w, mid)) > budget_w:
            lo = mid
        else:
            hi = mid
        if hi - lo <= tol * hi:
            break
    p = power_at_multiplier_w(a, e, cap_w, hi)  # feasible side
    s = np.sum(p)
    if s > budget_w:
        p = p * (budget_w / s)
    return p


def power_sca_w(
    a: NDArray,
    e: NDArray,
    cap_w: NDArray,
    budget_w: float,
    *,
    p0_w: NDArray | None = None,
    iterations: int = 200,
    tol: float = 1e-10,
) -> NDArray[np.float64]:
    """The paper's SCA (15)-(17): linearise ``-log2(1 + e p)`` at the current power and solve the
    concave surrogate with IPOPT, repeatedly. Slow; used to check ``water_fill_w``."""
    import casadi as ca

    a = np.asarray(a, dtype=float)
    e = np.asarray(e, dtype=float)
    cap = np.asarray(cap_w, dtype=float)
    n = a.size
    scale = max(float(np.max(cap[np.isfinite(cap)], initial=1.0)), budget_w / n)
    ub = np.where(np.isfinite(cap), cap, budget_w) / scale
    x = ca.SX.sym("x", n)
    pk = ca.SX.sym("pk", n)
    pa = ca.SX.sym("a", n)
    pe = ca.SX.sym("e", n)
    lin = (ca.log(1 + pe * pk * scale) + pe * scale * (x - pk) / (1 + pe * pk * scale)) / _LN2
    f = -ca.sum1(ca.log(1 + pa * x * scale) / _LN2 - lin)
    g = ca.sum1(x) * scale / budget_w
    solver = ca.nlpsol(
        "power_sca",
        "ipopt",
        {"x": x, "p": ca.vertcat(pk, pa, pe), "f": f, "g": g},
        {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12},
    )
    p = np.zeros(n) if p0_w is None else np.asarray(p0_w, dtype=float)
    prev = -math.inf
    for _ in range(iterations):
        sol = solver(
            x0=p / scale, lbx=0, ubx=ub, lbg=-np.inf, ubg=1.0, p=np.concatenate([p / scale, a, e])
        )
        p = np.clip(np.asarray(sol["x"]).ravel() * scale, 0.0, ub * scale)
        val = float(np.sum(np.log2(1 + a * p) - np.log2(1 + e * p)))
        if val - prev <= tol * max(1.0, abs(val)):
            break
        prev = val
    return p
