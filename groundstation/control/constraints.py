"""Constraints of the tracking QP: acceleration (|dv| per step) and speed (||v|| <= Vmax).

Each disc is replaced by the regular polygon with an even number of vertices ON the circle, an
inner approximation: a point satisfies ``|a_j' x| <= r cos(pi / sides)`` for the ``sides / 2``
facet-normal pairs ``a_j = [cos(2 pi j / sides), sin(2 pi j / sides)]`` iff it lies in that
polygon, and the polygon lies inside the disc of radius ``r``. Every point of the disc of radius
``r cos(pi / sides)`` is inside the polygon. Speed and dv polygons may have different sides.

The solver's variables are the commanded velocities ``V = [v_0; ...; v_{N1-1}]`` (2 N1,), an
invertible change of variables of the condensed inputs: ``dV = D V - E0 v_prev`` with ``D`` the
block difference operator and ``E0`` placing ``v_prev`` in the first block (see
``condensed.CommandForm``). Every constraint row then touches one or two blocks:

1. ``N1 speed_sides / 2`` speed rows ``|a_j' v_i| <= vmax_imposed`` (constant bounds).
2. ``N1 accel_sides / 2`` dv rows ``|a_j' (v_i - v_{i-1})| <= dv_imposed``; only the rows of
   ``i = 0`` depend on the step: ``|a_j' v_0 - a_j' v_prev| <= dv_imposed``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


def polygon_normals(sides: int) -> np.ndarray:
    """Facet normals (sides / 2, 2) of the inner regular polygon; opposite facets share a row."""
    if sides < 4 or sides % 2:
        raise ValueError(f"polygon_sides: got {sides!r}, expected an even integer >= 4")
    angles = 2.0 * np.pi * np.arange(sides // 2) / sides
    return np.column_stack([np.cos(angles), np.sin(angles)])


def inner_radius(radius: float, sides: int) -> float:
    """Facet distance ``radius cos(pi / sides)`` of the polygon inscribed in the disc."""
    return float(radius * np.cos(np.pi / sides))


@dataclass(frozen=True, kw_only=True)
class CommandConstraints:
    """``l <= A V <= u`` on the commands ``V``; ``l``/``u`` are the templates for v_prev = 0."""

    a: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    speed_normals: np.ndarray
    accel_normals: np.ndarray
    vmax_facet_mps: float
    dv_facet_mps: float
    vmax_imposed_mps: float
    dv_imposed_mps: float
    horizon: int
    check_matrix: np.ndarray
    check_v_prev: np.ndarray
    check_bound: np.ndarray

    @property
    def first_dv_rows(self) -> slice:
        """Rows whose bounds move with v_prev: the dv facets of the first step."""
        start = self.horizon * self.speed_normals.shape[0]
        return slice(start, start + self.accel_normals.shape[0])

    def bounds(self, v_prev_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (l, u) (fresh copies) for the current previous command ``v_prev_mps`` (2,)."""
        l = self.l.copy()
        u = self.u.copy()
        self.shift_bounds(l, u, v_prev_mps)
        return l, u

    def shift_bounds(self, l: np.ndarray, u: np.ndarray, v_prev_mps: np.ndarray) -> None:
        """Write the v_prev-dependent entries of (l, u) in place (the rest is left as is)."""
        rows = self.first_dv_rows
        offset = self.accel_normals @ v_prev_mps
        l[rows] = offset - self.dv_imposed_mps
        u[rows] = offset + self.dv_imposed_mps

    def violation(self, dv_plan: np.ndarray, v_prev_mps: np.ndarray) -> float:
        """Largest excess (m/s, >= 0) of a plan (N1, 2) over the polygons (without margins).

        The commands are recomputed from the plan alone, ``v_i = v_prev + sum_{j <= i} dv_j``
        (one dense product: ``check_matrix`` maps dV to the facet values [a_j' v_i; a_j' dv_i]
        without v_prev, ``check_v_prev`` adds v_prev's part).
        """
        dv = np.asarray(dv_plan, dtype=float).reshape(-1)
        values = self.check_matrix @ dv + self.check_v_prev @ v_prev_mps
        return float(max((np.abs(values) - self.check_bound).max(), 0.0))

    def feasible_scaling(self, dv_plan: np.ndarray, v_prev_mps: np.ndarray) -> float:
        """Largest ``lam`` in [0, 1] such that the plan ``lam * dv_plan`` satisfies the polygons.

        Scaling the increments keeps every dv inside its polygon (0 is inside) and moves every
        command ``v_i`` along the segment towards ``v_prev`` (inside when ``v_prev`` is), so for
        a feasible ``v_prev`` the result is feasible. Returns -1.0 when ``v_prev`` itself is
        outside the speed polygon (no scaling helps). Used to remove the tiny excess that a
        solution within the solver's tolerance may have.
        """
        dv = np.asarray(dv_plan, dtype=float).reshape(-1)
        offset = self.check_v_prev @ v_prev_mps
        slope = self.check_matrix @ dv
        if np.any(np.abs(offset) > self.check_bound):
            return -1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            upper = np.where(slope > 0.0, (self.check_bound - offset) / slope, np.inf)
            lower = np.where(slope < 0.0, (-self.check_bound - offset) / slope, np.inf)
        return float(min(1.0, upper.min(), lower.min()))


def build_command_constraints(
    *,
    horizon: int,
    speed_sides: int,
    accel_sides: int,
    vmax_mps: float,
    dv_max_mps: float,
    vmax_margin_mps: float = 0.0,
    dv_margin_mps: float = 0.0,
) -> CommandConstraints:
    """Build the sparse constraint matrix of the module docstring for horizon N1.

    ``vmax_mps`` and ``dv_max_mps`` are the disc radii; the polygons' facet distances are
    ``inner_radius(radius, sides)``, and the bounds given to the solver are tightened further
    by the margins (m/s), so that a solution within the solver's primal tolerance still lies
    inside the polygons.
    """
    vmax_facet = inner_radius(vmax_mps, speed_sides)
    dv_facet = inner_radius(dv_max_mps, accel_sides)
    vmax_bound_mps = vmax_facet - vmax_margin_mps
    dv_bound_mps = dv_facet - dv_margin_mps
    if vmax_bound_mps <= 0.0 or dv_bound_mps <= 0.0:
        raise ValueError(
            f"constraint margins: speed facet {vmax_facet} m/s - margin {vmax_margin_mps} m/s and "
            f"dv facet {dv_facet} m/s - margin {dv_margin_mps} m/s, expected both positive"
        )
    n = horizon
    normals_v = polygon_normals(speed_sides)
    normals_d = polygon_normals(accel_sides)
    kv, kd = normals_v.shape[0], normals_d.shape[0]
    difference = sp.identity(2 * n, format="csc") - sp.eye(2 * n, k=-2, format="csc")
    speed = sp.kron(sp.identity(n), sp.csc_matrix(normals_v), format="csc")
    accel = sp.kron(sp.identity(n), sp.csc_matrix(normals_d), format="csc") @ difference
    a = sp.vstack([speed, accel], format="csc")
    l = np.concatenate([np.full(n * kv, -vmax_bound_mps), np.full(n * kd, -dv_bound_mps)])
    u = -l
    facet_v = speed
    facet_d = sp.kron(sp.identity(n), sp.csc_matrix(normals_d), format="csc")
    cumulative = np.kron(np.tril(np.ones((n, n))), np.eye(2))  # dV -> v_i - v_prev
    check_matrix = np.vstack([facet_v.toarray() @ cumulative, facet_d.toarray()])
    check_v_prev = np.vstack([np.tile(normals_v, (n, 1)), np.zeros((n * kd, 2))])
    check_bound = np.concatenate([np.full(n * kv, vmax_facet), np.full(n * kd, dv_facet)])
    return CommandConstraints(
        a=a,
        l=l,
        u=u,
        speed_normals=normals_v,
        accel_normals=normals_d,
        vmax_facet_mps=vmax_facet,
        dv_facet_mps=dv_facet,
        vmax_imposed_mps=vmax_bound_mps,
        dv_imposed_mps=dv_bound_mps,
        horizon=n,
        check_matrix=check_matrix,
        check_v_prev=check_v_prev,
        check_bound=check_bound,
    )
