"""How a plan fares against eavesdroppers known only to discs: the worst case (closed form,
``secrecy.worst_eve_distance2_m2``) and a Monte-Carlo of eavesdroppers drawn in their discs.

The Monte-Carlo model: in each draw EVERY suspect is an eavesdropper, each at a point drawn
uniformly (by area) in its disc, fixed over the mission; the draw's value is the plan's average
secrecy against the worst of them per slot, ``mean_n max(R_ub,n - max_k R_ue,n,k, 0)``. Pure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundstation.planning.evaluate import avg_secrecy, plan_rates
from groundstation.planning.problem import PlanProblem

__all__ = ["Robustness", "draw_eves_m", "monte_carlo_secrecy_bps_hz", "robustness"]


def draw_eves_m(problem: PlanProblem, draws: int, rng: np.random.Generator) -> NDArray:
    """``draws`` placements of every suspect, (draws, K, 2) [north, east] m, uniform by area in
    each disc of ``problem.eves`` (radius ``r sqrt(u)``, angle uniform)."""
    centres = np.array([c for c, _ in problem.eves], dtype=float)
    radii = np.array([r for _, r in problem.eves], dtype=float)
    k = len(radii)
    rho = radii[None, :] * np.sqrt(rng.uniform(size=(draws, k)))
    phi = rng.uniform(0.0, 2.0 * np.pi, size=(draws, k))
    return centres[None] + np.stack([rho * np.cos(phi), rho * np.sin(phi)], axis=-1)


def monte_carlo_secrecy_bps_hz(
    problem: PlanProblem, q_m: NDArray, power_w: NDArray, eves_m: NDArray
) -> NDArray[np.float64]:
    """The plan's average secrecy rate for each placement ``eves_m`` (draws, K, 2), bps/Hz."""
    q = np.asarray(q_m, dtype=float)
    out = np.empty(len(eves_m))
    for i, placement in enumerate(eves_m):
        discs = tuple((tuple(pt), 0.0) for pt in placement)
        r = plan_rates(problem, q, power_w, discs=discs)
        out[i] = float(np.mean(np.maximum(r.r_ub - r.r_ue, 0.0)))
    return out


@dataclass(frozen=True)
class Robustness:
    """A plan's average secrecy (bps/Hz): against the centres, the worst case of the discs, and
    the Monte-Carlo draws' mean and 5th percentile."""

    nominal_bps_hz: float
    worst_case_bps_hz: float
    mc_mean_bps_hz: float
    mc_p5_bps_hz: float


def robustness(problem: PlanProblem, q_m: NDArray, power_w: NDArray, eves_m: NDArray) -> Robustness:
    """The figures of :class:`Robustness` for one plan and the placements ``eves_m``."""
    centres = tuple((c, 0.0) for c, _ in problem.eves)
    mc = monte_carlo_secrecy_bps_hz(problem, q_m, power_w, eves_m)
    return Robustness(
        nominal_bps_hz=avg_secrecy(problem, q_m, power_w, discs=centres),
        worst_case_bps_hz=avg_secrecy(problem, q_m, power_w, discs=problem.eves),
        mc_mean_bps_hz=float(np.mean(mc)),
        mc_p5_bps_hz=float(np.quantile(mc, 0.05)),
    )
