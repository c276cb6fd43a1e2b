"""Channel gains and achievable rates of the secure UAV relay (paper eqs. (1)-(6)), vectorised, pure.

Frame: the paper's horizontal frame, ``[x, y] = [north, east]`` in metres, at a fixed UAV
altitude ``H`` (metres above the ground nodes). All rates are in bps/Hz, per time slot.

- ``gamma0_per_w``: ``rho0 / sigma^2`` in 1/W (reference channel gain over noise power).
- Free-space LoS gains: ``h = rho0 / (H^2 + ||q - node||^2)``.
- ``R_au = log2(1 + p0 gamma0 / d_au^2)`` (BS -> UAV), ``R_ub``, ``R_ue`` likewise with the UAV
  power ``p_n`` towards Bob and Eve.
- Eavesdroppers known only to a region: each is a disc ``(centre_m, radius_m)`` on the ground;
  :func:`worst_case_rates_bps_hz` gives ``R_ue`` at the worst eavesdropper at its worst point.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Rates",
    "avg_secrecy_bps_hz",
    "avg_worst_case_secrecy_bps_hz",
    "gamma0_per_w",
    "rates_bps_hz",
    "secrecy_per_slot_bps_hz",
    "worst_case_rates_bps_hz",
    "worst_eve_distance2_m2",
    "worst_eve_points_m",
]


class Rates(NamedTuple):
    """Per-slot rates in bps/Hz, each of shape (N,)."""

    r_au: NDArray[np.float64]
    """BS -> UAV rate (the relay's receive rate)."""
    r_ub: NDArray[np.float64]
    """UAV -> Bob rate."""
    r_ue: NDArray[np.float64]
    """UAV -> Eve rate."""


def gamma0_per_w(ref_gain_db: float, noise_dbm: float) -> float:
    """Reference SNR per watt, ``rho0 / sigma^2`` in 1/W.

    ``ref_gain_db`` is the channel power gain at 1 m (dB, e.g. -60), ``noise_dbm`` the receiver
    noise power (dBm, e.g. -110). -60 dB and -110 dBm give 1e8 per watt.
    """
    for name, value in (("ref_gain_db", ref_gain_db), ("noise_dbm", noise_dbm)):
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name}={value!r}: expected a finite number")
    rho0 = 10.0 ** (ref_gain_db / 10.0)
    sigma2_w = 10.0 ** ((noise_dbm - 30.0) / 10.0)
    return rho0 / sigma2_w


def _points(q_ne_m: ArrayLike) -> NDArray[np.float64]:
    q = np.asarray(q_ne_m, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2:
        raise ValueError(f"q_ne_m: shape {q.shape}: expected (N, 2) [north, east] metres")
    if not np.all(np.isfinite(q)):
        raise ValueError("q_ne_m: contains non-finite values: expected finite metres")
    return q


def _node(name: str, node_m: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(node_m, dtype=float)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name}={node_m!r}: expected a finite (north, east) pair in metres")
    return p


def _check_positive(name: str, value: float) -> None:
    if not isinstance(value, (int, float, np.floating)) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r}: expected a finite number > 0")


def rates_bps_hz(
    q_ne_m: ArrayLike,
    *,
    power_w: ArrayLike,
    bs_power_w: float,
    gamma0_per_w: float,
    altitude_m: float,
    bs_m: ArrayLike,
    bob_m: ArrayLike,
    eve_m: ArrayLike,
) -> Rates:
    """Rates of eqs. (4)-(6) per slot, in bps/Hz.

    ``q_ne_m`` is (N, 2) [north, east] m; ``power_w`` the UAV transmit power per slot, (N,) or a
    scalar (W, >= 0); ``bs_power_w`` the BS power (W, same every slot); ``altitude_m`` the UAV
    height H (m, > 0); ``bs_m``, ``bob_m``, ``eve_m`` ground positions (north, east) m.
    """
    q = _points(q_ne_m)
    _check_positive("bs_power_w", bs_power_w)
    _check_positive("gamma0_per_w", gamma0_per_w)
    _check_positive("altitude_m", altitude_m)
    p = np.broadcast_to(np.asarray(power_w, dtype=float), (q.shape[0],))
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("power_w: expected finite values >= 0 W, one per slot or a scalar")
    bs = _node("bs_m", bs_m)
    bob = _node("bob_m", bob_m)
    eve = _node("eve_m", eve_m)
    h2 = altitude_m * altitude_m
    d_au = h2 + np.sum((q - bs) ** 2, axis=1)
    d_ub = h2 + np.sum((q - bob) ** 2, axis=1)
    d_ue = h2 + np.sum((q - eve) ** 2, axis=1)
    return Rates(
        r_au=np.log2(1.0 + bs_power_w * gamma0_per_w / d_au),
        r_ub=np.log2(1.0 + p * gamma0_per_w / d_ub),
        r_ue=np.log2(1.0 + p * gamma0_per_w / d_ue),
    )


def secrecy_per_slot_bps_hz(rates: Rates, *, relay_limited: bool) -> NDArray[np.float64]:
    """Per-slot secrecy rate ``max(R_ub - R_ue, 0)`` (or ``max(min(R_ub, R_au) - R_ue, 0)``)."""
    r_b = np.minimum(rates.r_ub, rates.r_au) if relay_limited else rates.r_ub
    return np.maximum(r_b - rates.r_ue, 0.0)


def avg_secrecy_bps_hz(
    q_ne_m: ArrayLike, power_w: ArrayLike, *, relay_limited: bool, **scene: ArrayLike
) -> float:
    """Average secrecy rate over the slots, bps/Hz; ``scene`` holds the keyword arguments of
    :func:`rates_bps_hz` (``bs_power_w``, ``gamma0_per_w``, ``altitude_m``, ``bs_m``, ``bob_m``,
    ``eve_m``).

    ``relay_limited=False``: mean of ``max(R_ub - R_ue, 0)`` (the planner's objective as
    reported; the plan itself satisfies ``R_ub <= R_au``). ``relay_limited=True``: mean of
    ``max(min(R_ub, R_au) - R_ue, 0)``, what a flown trajectory actually delivers.
    """
    r = rates_bps_hz(q_ne_m, power_w=power_w, **scene)
    return float(np.mean(secrecy_per_slot_bps_hz(r, relay_limited=relay_limited)))


Disc = tuple[ArrayLike, float]
"""An eavesdropper known to a disc on the ground: ``(centre (north, east) m, radius m >= 0)``."""


def disc_list(eves: object) -> list[tuple[tuple[float, float], float]]:
    """``eves`` as ``((north, east) m, radius m)`` floats, possibly none; ValueError naming the
    item that is not a disc with a finite centre and a finite radius >= 0."""
    try:
        items = list(eves)  # type: ignore[call-overload]
    except TypeError:
        raise ValueError(f"eves={eves!r}: expected a list of (centre_m, radius_m) discs") from None
    discs = []
    for i, item in enumerate(items):
        try:
            c, r = item
            r = float(r)
        except (TypeError, ValueError):
            raise ValueError(f"eves[{i}]={item!r}: expected a (centre_m, radius_m) pair") from None
        north, east = _node(f"eves[{i}].centre_m", c)
        if not (math.isfinite(r) and r >= 0):
            raise ValueError(f"eves[{i}].radius_m={r!r}: expected a finite radius >= 0 m")
        discs.append(((float(north), float(east)), r))
    return discs


def _discs(eves: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    discs = disc_list(eves)
    if not discs:
        raise ValueError("eves=[]: expected at least one (centre_m, radius_m) disc")
    return np.array([c for c, _ in discs]), np.array([r for _, r in discs])


def worst_eve_distance2_m2(q_ne_m: ArrayLike, eves: object) -> NDArray[np.float64]:
    """Squared horizontal distance (m^2) from each UAV position to the worst point of each disc,
    shape (N, K): ``max(||q - c_k|| - r_k, 0)^2``.

    **Why the nearest point is the worst.** With the line-of-sight gain ``rho0 / (H^2 + d^2)``
    Eve's rate ``log2(1 + p gamma0 / (H^2 + d^2))`` is strictly decreasing in her horizontal
    distance ``d`` to the UAV's ground projection ``q`` (for any power ``p > 0``; for ``p = 0``
    every point gives 0), so the worst point of a disc is the one that minimises ``d``. For a
    point ``e = c + rho u`` of the disc (``0 <= rho <= r``, ``|u| = 1``) the triangle inequality
    gives ``|q - e| >= |q - c| - rho >= |q - c| - r``, with equality at ``u = (q - c) / |q - c|``
    and ``rho = r``: the disc's point on the segment from its centre towards ``q``, at distance
    ``|q - c| - r``. When ``q`` is over the disc (``|q - c| <= r``) ``e = q`` itself is in the disc
    and ``d = 0``. Hence ``d_min = max(|q - c| - r, 0)``; the worst point does not depend on the
    power, so the same point is worst for every ``p`` (and the worst of several discs is the one
    with the smallest ``d_min``). A radius of 0 is the known point, computed as
    ``||q - c||^2`` exactly (the nominal rates to the bit).
    """
    q = _points(q_ne_m)
    centres, radii = _discs(eves)
    out = np.empty((q.shape[0], len(radii)))
    for k, (c, r) in enumerate(zip(centres, radii, strict=True)):
        s2 = np.sum((q - c) ** 2, axis=1)
        out[:, k] = s2 if r == 0.0 else np.maximum(np.sqrt(s2) - r, 0.0) ** 2
    return out


def worst_eve_points_m(q_ne_m: ArrayLike, eves: object) -> NDArray[np.float64]:
    """The worst point of each disc for each UAV position, (N, K, 2) [north, east] m: the disc
    point nearest ``q`` (``q`` itself when it is over the disc; derivation in
    :func:`worst_eve_distance2_m2`)."""
    q = _points(q_ne_m)
    centres, radii = _discs(eves)
    out = np.empty((q.shape[0], len(radii), 2))
    for k, (c, r) in enumerate(zip(centres, radii, strict=True)):
        v = q - c
        s = np.linalg.norm(v, axis=1)
        scale = np.where(s > r, r / np.where(s > 0, s, 1.0), 1.0)
        out[:, k] = c + v * scale[:, None]
    return out


def worst_case_rates_bps_hz(
    q_ne_m: ArrayLike,
    *,
    power_w: ArrayLike,
    bs_power_w: float,
    gamma0_per_w: float,
    altitude_m: float,
    bs_m: ArrayLike,
    bob_m: ArrayLike,
    eves: object,
) -> Rates:
    """Rates of eqs. (4)-(6) per slot with ``r_ue`` the WORST eavesdropper's at its WORST point:
    ``R_ue,n = max_k log2(1 + p_n gamma0 / (H^2 + max(||q_n - c_k|| - r_k, 0)^2))``.

    ``eves`` is a non-empty list of ``(centre (north, east) m, radius m >= 0)`` discs; the other
    arguments are those of :func:`rates_bps_hz`. With one disc of radius 0 this equals
    :func:`rates_bps_hz` with ``eve_m`` its centre, to the bit. The per-slot worst-case secrecy
    is :func:`secrecy_per_slot_bps_hz` of these rates (``relay_limited`` as there).
    """
    r = rates_bps_hz(
        q_ne_m,
        power_w=power_w,
        bs_power_w=bs_power_w,
        gamma0_per_w=gamma0_per_w,
        altitude_m=altitude_m,
        bs_m=bs_m,
        bob_m=bob_m,
        eve_m=bob_m,  # replaced below
    )
    d2 = worst_eve_distance2_m2(q_ne_m, eves)
    p = np.broadcast_to(np.asarray(power_w, dtype=float), (d2.shape[0],))
    d_ue = altitude_m * altitude_m + np.min(d2, axis=1)
    return Rates(r_au=r.r_au, r_ub=r.r_ub, r_ue=np.log2(1.0 + p * gamma0_per_w / d_ue))


def avg_worst_case_secrecy_bps_hz(
    q_ne_m: ArrayLike, power_w: ArrayLike, *, relay_limited: bool, **scene: object
) -> float:
    """Average over the slots of the worst-case secrecy rate, bps/Hz: ``scene`` holds the keyword
    arguments of :func:`worst_case_rates_bps_hz` (``eves`` instead of ``eve_m``)."""
    r = worst_case_rates_bps_hz(q_ne_m, power_w=power_w, **scene)  # type: ignore[arg-type]
    return float(np.mean(secrecy_per_slot_bps_hz(r, relay_limited=relay_limited)))
