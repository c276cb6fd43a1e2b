"""Linear tracking MPC of the paper (section 4) on OSQP, set up once and warm-started.

Per step ``MpcController.solve(x_hat, ref_window, disturbance_mps)``:
``x_hat = [q (2,); v_prev (2,)]`` (eq. 12; [north, east] m and the velocity command sent in the
previous control period, m/s), ``ref_window`` the reference states (N1 + 1, 4) from
``Reference.window(k, N1)``, ``disturbance_mps`` an optional known constant ground-velocity drift
(m/s) for the offset-free variant. OSQP solves the QP in the commanded velocities (see
``condensed.CommandForm``), every step: OSQP is set up once (P and A do not change), and per
step only the vectors are updated (the linear term, the bounds of the first step's dv facets and,
for the lag model, of the demand rows), so the KKT factorisation is reused; the solve is
warm-started from the previous solution shifted by one step. The solver never raises on a bad
solve: failures, interruptions and timeouts return a flagged fallback (see
``MpcController.solve``). The controller is stateless apart from the solver's warm start, which
``reset()`` clears (call it when the reference is replaced), and its step counters.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from groundstation.control.condensed import (
    CommandForm,
    CondensedQp,
    build_condensed_qp,
    command_form,
)
from groundstation.control.constraints import (
    CommandConstraints,
    build_command_constraints,
    inner_radius,
)
from groundstation.control.model import (
    PredictionModel,
    lag_prediction_model,
    paper_prediction_model,
    terminal_weight,
)

MODELS = ("paper", "lag")
DISTURBANCES = ("drift", "observed")


def _identity(n: int) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(i == j) for j in range(n)) for i in range(n))


def _weight(name: str, value, n: int, *, definite: bool) -> tuple[tuple[float, ...], ...]:
    arr = np.array(value, dtype=float)
    if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: got {value!r}, expected a finite {n}x{n} matrix")
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{name}: got {arr.tolist()}, expected a symmetric matrix")
    lowest = float(np.linalg.eigvalsh(arr).min())
    if (definite and lowest <= 0.0) or (not definite and lowest < -1e-12):
        kind = "positive definite" if definite else "positive semidefinite"
        raise ValueError(f"{name}: got {arr.tolist()} (min eigenvalue {lowest}), expected {kind}")
    return tuple(tuple(float(x) for x in row) for row in arr)


def _positive(name: str, value, *, integer: bool = False, minimum: float = 0.0) -> None:
    if integer:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ValueError(f"{name}: got {value!r}, expected an integer >= {minimum:g}")
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name}: got {value!r}, expected a finite number > {minimum:g}")
    if value <= minimum:
        raise ValueError(f"{name}: got {value!r}, expected a finite number > {minimum:g}")


@dataclass(frozen=True, kw_only=True)
class MpcConfig:
    """Tracking MPC settings (SI units). Validated at construction.

    dt_s: control period (s). horizon: N1, predicted steps. r1 (4x4, PSD): weight on the state
    error [q - p_ref; v_prev - v_ref]; r2 (2x2, PD): weight on dv. accel_max_mps2: bound on
    ||dv|| / dt_s. vmax_mps: bound on the speed of every predicted command.
    speed_polygon_sides / accel_polygon_sides: sides of the inner polygons replacing the speed and
    dv discs (even, >= 4; 16 loses at most 1.9 % of the radius, 8 at most 7.6 %).
    time_limit_s: OSQP wall-time limit per solve (0 = none). max_iter, eps_abs, eps_rel,
    check_termination, rho: OSQP settings (see ``osqp_settings``). warm_start_shift:
    warm-start from the previous solution shifted by one step (True) or from the previous
    solution as is (False).
    accept_feasible_iterate: at an iteration/time limit, use the last iterate if it passes the
    exact constraint check (flagged as a fallback). min_repair_scale: smallest shrink factor of
    ``feasible_scaling`` accepted to remove a tolerance-sized excess; below it, the fallback.

    Beyond the paper: model "paper" (eq. 12, state [q; v_prev]) or "lag" (the vehicle's
    first-order velocity response with gain velocity_gain_per_s and drag drag_per_s, 1/s; state
    [q; v; v_prev], r1 then weighs the ground velocity v - v_ref; see ``model.lag_model``).
    disturbance: which estimate the flight adapter (``adapters.MpcTracker``) feeds as the
    paper model's drift d when offset-free: "drift" (the EKF's d, the default: in flights it
    does less harm than "observed", see docs/control.md) or "observed" (v_hat - v_cmd).
    The lag model's disturbance is always the EKF's wind. demand_max_mps2 (lag model only):
    bound on the acceleration the velocity loop is asked for, Kp (u - v), on every predicted
    step (see ``AccelerationRows``).
    """

    dt_s: float = 0.1
    horizon: int = 20
    r1: tuple[tuple[float, ...], ...] = field(default_factory=lambda: _identity(4))
    r2: tuple[tuple[float, ...], ...] = field(default_factory=lambda: _identity(2))
    accel_max_mps2: float = 5.0
    vmax_mps: float = 30.0
    speed_polygon_sides: int = 16
    accel_polygon_sides: int = 8
    time_limit_s: float = 0.01
    max_iter: int = 100
    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    check_termination: int = 5
    rho: float = 0.1
    warm_start_shift: bool = True
    accept_feasible_iterate: bool = True
    min_repair_scale: float = 0.9
    model: str = "paper"
    velocity_gain_per_s: float = 2.0
    drag_per_s: float = 0.3
    disturbance: str = "drift"
    demand_max_mps2: float = 12.0

    def __post_init__(self) -> None:
        _positive("dt_s", self.dt_s)
        _positive("horizon", self.horizon, integer=True, minimum=1)
        object.__setattr__(self, "r1", _weight("r1", self.r1, 4, definite=False))
        object.__setattr__(self, "r2", _weight("r2", self.r2, 2, definite=True))
        _positive("accel_max_mps2", self.accel_max_mps2)
        _positive("vmax_mps", self.vmax_mps)
        for name in ("speed_polygon_sides", "accel_polygon_sides"):
            sides = getattr(self, name)
            if isinstance(sides, bool) or not isinstance(sides, int) or sides < 4 or sides % 2:
                raise ValueError(f"{name}: got {sides!r}, expected an even integer >= 4")
        if (
            isinstance(self.time_limit_s, bool)
            or not isinstance(self.time_limit_s, (int, float))
            or not math.isfinite(self.time_limit_s)
            or self.time_limit_s < 0.0
        ):
            raise ValueError(
                f"time_limit_s: got {self.time_limit_s!r}, expected a finite number >= 0 (0 = none)"
            )
        _positive("max_iter", self.max_iter, integer=True, minimum=1)
        _positive("eps_abs", self.eps_abs)
        _positive("eps_rel", self.eps_rel)
        _positive("check_termination", self.check_termination, integer=True, minimum=1)
        _positive("rho", self.rho)
        if not (
            isinstance(self.min_repair_scale, (int, float)) and 0.0 <= self.min_repair_scale <= 1.0
        ):
            raise ValueError(
                f"min_repair_scale: got {self.min_repair_scale!r}, expected a number in [0, 1]"
            )
        if self.model not in MODELS:
            raise ValueError(f"model: got {self.model!r}, expected one of {MODELS}")
        if self.disturbance not in DISTURBANCES:
            raise ValueError(
                f"disturbance: got {self.disturbance!r}, expected one of {DISTURBANCES}"
            )
        _positive("velocity_gain_per_s", self.velocity_gain_per_s)
        _positive("demand_max_mps2", self.demand_max_mps2)
        if not (
            isinstance(self.drag_per_s, (int, float))
            and not isinstance(self.drag_per_s, bool)
            and math.isfinite(self.drag_per_s)
            and self.drag_per_s >= 0.0
        ):
            raise ValueError(f"drag_per_s: got {self.drag_per_s!r}, expected a finite number >= 0")
        for name in ("warm_start_shift", "accept_feasible_iterate"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: got {getattr(self, name)!r}, expected a bool")

    @property
    def r1_matrix(self) -> np.ndarray:
        """R1 as a (4, 4) array."""
        return np.array(self.r1)

    @property
    def r2_matrix(self) -> np.ndarray:
        """R2 as a (2, 2) array."""
        return np.array(self.r2)

    def prediction_model(self) -> PredictionModel:
        """The prediction model selected by ``model``."""
        if self.model == "lag":
            return lag_prediction_model(self.dt_s, self.velocity_gain_per_s, self.drag_per_s)
        return paper_prediction_model(self.dt_s)

    @property
    def state_dim(self) -> int:
        """Size of ``x_hat``: 4 for "paper" ([q; v_prev]), 6 for "lag" ([q; v; v_prev])."""
        return 6 if self.model == "lag" else 4

    @property
    def dv_max_mps(self) -> float:
        """Radius of the per-step command-increment disc (m/s): accel_max_mps2 * dt_s for the
        paper's model; for the lag model demand_max_mps2 / velocity_gain_per_s (a command step that
        alone asks the velocity loop for the whole demand limit; the limit itself is on the
        predicted demand, see ``acceleration_rows``)."""
        if self.model == "lag":
            return self.demand_max_mps2 / self.velocity_gain_per_s
        return self.accel_max_mps2 * self.dt_s


class SolveStatus(enum.Enum):
    """Outcome of one MPC step. Only SOLVED and SOLVED_INACCURATE use the solver's plan."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved_inaccurate"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    CONSTRAINT_VIOLATION = "constraint_violation"
    NON_FINITE_INPUT = "non_finite_input"
    SOLVER_ERROR = "solver_error"
    INTERRUPTED = (
        "interrupted"  # OSQP caught a SIGINT (Ctrl-C) and stopped: the caller passes it on
    )

    @property
    def usable(self) -> bool:
        """True when the solver's plan is applied (subject to the exact constraint check)."""
        return self in (SolveStatus.SOLVED, SolveStatus.SOLVED_INACCURATE)

    @property
    def stopped_early(self) -> bool:
        """True when OSQP stopped at a limit (its iterate may still be feasible)."""
        return self in (SolveStatus.MAX_ITER, SolveStatus.TIME_LIMIT)


_OSQP_STATUS_BY_NAME = {
    osqp.SolverStatus.OSQP_SOLVED: SolveStatus.SOLVED,
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: SolveStatus.SOLVED_INACCURATE,
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: SolveStatus.MAX_ITER,
    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED: SolveStatus.TIME_LIMIT,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: SolveStatus.PRIMAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: SolveStatus.PRIMAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE: SolveStatus.DUAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE: SolveStatus.DUAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_SIGINT: SolveStatus.INTERRUPTED,
}
_OSQP_STATUS = {int(k.value): v for k, v in _OSQP_STATUS_BY_NAME.items()}


# After these the solver's iterate is meaningless (diverged or broken): start cold next step.
# After an iteration/time limit or a small violation the iterate is kept: the next step's warm
# start continues from it, so a hard stretch converges over a few steps instead of restarting.
_RESET_AFTER = frozenset(
    {
        SolveStatus.PRIMAL_INFEASIBLE,
        SolveStatus.DUAL_INFEASIBLE,
        SolveStatus.SOLVER_ERROR,
        SolveStatus.NON_FINITE_INPUT,
    }
)


def map_osqp_status(status_val) -> SolveStatus:
    """SolveStatus for an OSQP status value; anything unexpected is SOLVER_ERROR."""
    try:
        return _OSQP_STATUS.get(int(status_val), SolveStatus.SOLVER_ERROR)
    except (TypeError, ValueError):
        return SolveStatus.SOLVER_ERROR


class MpcSolution(NamedTuple):
    """Result of one MPC step (SI units, [north, east] frame); immutable.

    dv_mps (2,): increment to apply; v_cmd_mps (2,) = v_prev + dv_mps, the velocity setpoint to
    send and the v_prev of the next step. dv_plan_mps (N1, 2): the whole plan (fallback: dv_mps
    then zeros). predicted (N1 + 1, nx): states of eq. (27) along that plan ([q; v_prev], or
    [q; v; v_prev] for the lag model). solve_s: OSQP's own run time of this step (0 when OSQP
    was not called: non-finite input). iterations: ADMM iterations (0 when OSQP was not
    called). fallback_used: True when the plan is not OSQP's converged solution (a fallback, or
    OSQP's last iterate at an iteration or time limit).
    """

    status: SolveStatus
    dv_mps: np.ndarray
    v_cmd_mps: np.ndarray
    dv_plan_mps: np.ndarray
    predicted: np.ndarray
    solve_s: float
    iterations: int
    fallback_used: bool


def osqp_settings(config: MpcConfig) -> dict:
    """OSQP settings used by the controller.

    Warm-started from the previous solution shifted by one step (``MpcController.solve``).
    rho adapts every 10 iterations (a fixed interval: OSQP's default interval depends on the
    measured setup time, so a flight would depend on the machine's load; every rho change
    refactorises the KKT matrix, which a warm-started step rarely needs). Termination is checked
    every ``check_termination`` (5) iterations at eps_abs = eps_rel = 1e-4: on the bench's lag
    flight a step takes a median 15 iterations and its first command is within 1 cm/s of
    qpOASES's exact optimum (median 0.04 mm/s; tests/control/test_osqp_references.py). No
    polishing: OSQP 1.1
    prints a line to stdout on every polished solve without an active constraint, whatever
    ``verbose`` says (osqp/osqp#785), and the exact constraint check already removes the
    tolerance-sized excess the margins do not cover (``constraint_margins``).
    """
    return {
        "verbose": False,
        "eps_abs": config.eps_abs,
        "eps_rel": config.eps_rel,
        "max_iter": config.max_iter,
        "time_limit": config.time_limit_s if config.time_limit_s > 0.0 else 1e10,
        "check_termination": config.check_termination,
        "rho": config.rho,
        "adaptive_rho_interval": 10,
        "polishing": False,
        "warm_starting": True,
    }


def constraint_margins(config: MpcConfig) -> tuple[float, float]:
    """Tightening (m/s) of the speed and dv facets that covers OSQP's primal tolerance.

    OSQP stops when every row of ``A V`` is within ``eps_prim = eps_abs + eps_rel * scale`` of
    its bounds (unscaled residuals), ``scale = max(||A V||_inf, ||z||_inf)`` over all rows: the
    speed bound for the paper's model; with the lag model's demand rows, whose bounds are
    centred on the free response's demand ``Kp v``, up to ``demand_max + Kp vmax``. Each facet
    is one row of ``A V``, so a margin of ``eps_prim`` (10 % to spare) keeps a converged
    solution inside the exact polygons; the exact check and ``feasible_scaling`` handle what is
    left (rounding, inaccurate solves).
    """
    scale = max(config.vmax_mps, 1.0)
    if config.model == "lag":
        scale = max(scale, config.demand_max_mps2 + config.velocity_gain_per_s * config.vmax_mps)
    eps_prim = config.eps_abs + config.eps_rel * scale
    return 1.1 * eps_prim, 1.1 * eps_prim


def terminal_weight_for(config: MpcConfig, model: PredictionModel | None = None) -> np.ndarray:
    """R3 of eq. (24) for the configured model (r1 zero-padded to the model's state)."""
    model = config.prediction_model() if model is None else model
    nx = model.state_dim
    r1 = np.zeros((nx, nx))
    r1[:4, :4] = config.r1_matrix
    return terminal_weight(model.a, model.b, r1, config.r2_matrix)


@dataclass(frozen=True, kw_only=True)
class AccelerationRows:
    """Lag model only: ``|a_j' acc_k| <= bound`` on the acceleration the velocity loop demands,
    ``acc_k = Kp (u_k - v_k)`` (m/s^2, before drag), at every predicted step k, ``a_j`` the dv
    polygon's normals: the vehicle clips this demand at its tilt limit, so with accel_max_mps2
    below that limit the prediction stays in the vehicle's unsaturated (linear) regime.

    ``acc = a_u U + a_z z + a_w w`` is affine in the commands U (2N1,), the state z and the wind
    w; the rows given to OSQP are ``normals_stack @ a_u`` (``a``) with bounds
    ``+-bound - (c_z z + c_w w)``. These rows keep the model honest; they are not a safety
    limit and are not re-checked exactly (the speed and dv polygons are).
    """

    a: np.ndarray
    c_z: np.ndarray
    c_w: np.ndarray
    bound: float


def acceleration_rows(
    config: MpcConfig, qp: CondensedQp, form: CommandForm, normals: np.ndarray, margin: float
) -> AccelerationRows:
    """The lag model's acceleration rows (``AccelerationRows``) for this QP."""
    n, nx = qp.horizon, qp.state_dim
    kp = config.velocity_gain_per_s
    sel_v = np.zeros((2 * n, nx * (n + 1)))  # v_k of the predicted state k = 0..N1-1
    for i in range(n):
        sel_v[2 * i : 2 * i + 2, i * nx + 2 : i * nx + 4] = np.eye(2)
    e0 = np.zeros((2 * n, nx))
    e0[0:2, qp.command_start : qp.command_start + 2] = np.eye(2)
    # Q = (M - F E0) z + F D U + W w
    v_u = sel_v @ qp.f @ form.difference
    v_z = sel_v @ (qp.m - qp.f @ e0)
    v_w = sel_v @ qp.w
    a_u = kp * (np.eye(2 * n) - v_u)
    a_z = -kp * v_z
    a_w = -kp * v_w
    stack = np.kron(np.eye(n), normals)
    bound = inner_radius(config.demand_max_mps2, config.accel_polygon_sides) - margin
    return AccelerationRows(a=stack @ a_u, c_z=stack @ a_z, c_w=stack @ a_w, bound=bound)


def build_problem(config: MpcConfig, r3: np.ndarray | None = None):
    """Condensed QP, its command form, the constraints and the OSQP matrices for ``config``.

    Returns ``(qp, form, constraints, p_upper (csc), a (csc))``. Used once by the controller
    and, every step, by the naive baseline of the benchmark.
    """
    model = config.prediction_model()
    if r3 is None:
        r3 = terminal_weight_for(config, model)
    qp = build_condensed_qp(
        dt_s=config.dt_s,
        horizon=config.horizon,
        r1=config.r1_matrix,
        r2=config.r2_matrix,
        r3=r3,
        model=model,
    )
    form = command_form(qp)
    vmax_margin, dv_margin = constraint_margins(config)
    cons = build_command_constraints(
        horizon=config.horizon,
        speed_sides=config.speed_polygon_sides,
        accel_sides=config.accel_polygon_sides,
        vmax_mps=config.vmax_mps,
        dv_max_mps=config.dv_max_mps,
        vmax_margin_mps=vmax_margin,
        dv_margin_mps=dv_margin,
    )
    p_upper = sp.triu(sp.csc_matrix(2.0 * form.hessian), format="csc")
    if config.model != "lag":
        return qp, form, cons, p_upper, cons.a
    acc = acceleration_rows(config, qp, form, cons.accel_normals, dv_margin * 10.0)
    a = sp.vstack([cons.a, sp.csc_matrix(acc.a)], format="csc")
    return qp, form, cons, p_upper, a


def _clip_norm(x: np.ndarray, radius: float) -> np.ndarray:
    norm = float(np.hypot(x[0], x[1]))
    return x * (radius / norm) if norm > radius else x


class MpcController:
    """The tracking MPC; builds everything once in ``__init__`` (R3, QP, OSQP set up once).

    Counters over the controller's life (``reset`` keeps them): ``steps`` (calls of
    ``solve``), ``osqp_solves`` (steps OSQP solved: all of them except non-finite input, which
    brakes without a QP) and ``fallbacks`` (steps whose command is not OSQP's converged plan).
    """

    def __init__(self, config: MpcConfig) -> None:
        if not isinstance(config, MpcConfig):
            raise ValueError(f"config: got {type(config).__name__}, expected MpcConfig")
        self.config = config
        self.r3 = terminal_weight_for(config)
        qp, form, cons, p_upper, a = build_problem(config, self.r3)
        self.qp: CondensedQp = qp
        self.form: CommandForm = form
        self.constraints: CommandConstraints = cons
        self._nx, self._c0 = qp.state_dim, qp.command_start
        n = config.horizon
        self._l, self._u = cons.bounds(np.zeros(2))
        kv, kd = cons.speed_normals.shape[0], cons.accel_normals.shape[0]
        dual_blocks = [(n * kv, kv), (n * kd, kd)]
        self._acc: AccelerationRows | None = None
        if config.model == "lag":
            margin = constraint_margins(config)[1] * 10.0
            self._acc = acceleration_rows(config, qp, form, cons.accel_normals, margin)
            n_rows = cons.a.shape[0]
            self._acc_rows = slice(n_rows, n_rows + n * kd)
            self._l = np.concatenate([self._l, np.full(n * kd, -self._acc.bound)])
            self._u = np.concatenate([self._u, np.full(n * kd, self._acc.bound)])
            dual_blocks.append((n * kd, kd))
        self._n_u, self._n_rows = 2 * n, a.shape[0]
        self._solver = osqp.OSQP()
        self._solver.setup(p_upper, np.zeros(2 * n), a, self._l, self._u, **osqp_settings(config))
        # Index maps that shift the primal V and the dual [speed; dv (; acceleration)] by one step.
        self._shift_x = self._shift_index([(2 * n, 2)])
        self._shift_y = self._shift_index(dual_blocks)
        self._fallback_radius_dv = cons.dv_imposed_mps
        self._fallback_radius_v = cons.vmax_imposed_mps
        self.steps = self.osqp_solves = self.fallbacks = 0
        # OSQP charges the setup (factorisation) time to the first solve's run time and time
        # limit: solve the all-zero problem once here so that the first real step is not.
        self._solver.solve(raise_error=False)
        self.reset()

    @staticmethod
    def _shift_index(blocks: list[tuple[int, int]]) -> np.ndarray:
        parts, start = [], 0
        for size, width in blocks:
            idx = np.arange(start + width, start + size)
            parts.append(np.concatenate([idx, np.arange(start + size - width, start + size)]))
            start += size
        return np.concatenate(parts)

    def reset(self) -> None:
        """Forget the warm start (cold start next step); call when the reference changes."""
        self._solver.warm_start(x=np.zeros(self._n_u), y=np.zeros(self._n_rows))

    def _check_shapes(self, x_hat, ref_window, disturbance_mps):
        x = np.asarray(x_hat, dtype=float)
        ref = np.asarray(ref_window, dtype=float)
        n = self.config.horizon
        nx = self._nx
        if x.shape != (nx,):
            what = "[q (2,); v (2,); v_prev (2,)]" if nx == 6 else "[q (2,); v_prev (2,)]"
            raise ValueError(f"x_hat: got shape {x.shape}, expected ({nx},) = {what}")
        if ref.shape != (n + 1, 4):
            raise ValueError(
                f"ref_window: got shape {ref.shape}, expected ({n + 1}, 4) = horizon + 1 rows"
            )
        d = None
        if disturbance_mps is not None:
            d = np.asarray(disturbance_mps, dtype=float)
            if d.shape != (2,):
                raise ValueError(f"disturbance_mps: got shape {d.shape}, expected (2,) or None")
        return x, ref, d

    def solve(self, x_hat, ref_window, disturbance_mps=None) -> MpcSolution:
        """One MPC step: OSQP on this step's linear term and bounds, warm-started. Raises
        ValueError only for wrong shapes (a caller bug).

        Fallbacks (``fallback_used=True``): non-finite input -> braking (dv = -v_prev clipped to
        the dv disc; v_cmd = 0 if v_prev itself is not finite), without OSQP; solver failure,
        interruption, timeout, or a plan that fails the exact constraint check -> the
        unconstrained optimum's first step, clipped to the dv disc and then to the speed disc
        (inscribed radii, so the polygons hold whenever v_prev is inside them), followed by
        zeros. At an iteration or time limit the last iterate is used instead when it passes the
        exact check (``accept_feasible_iterate``). The warm start is cleared after non-finite
        input, solver errors and infeasibility.
        """
        x, ref, d = self._check_shapes(x_hat, ref_window, disturbance_mps)
        self.steps += 1
        finite = np.isfinite(x).all() and np.isfinite(ref).all()
        if not finite or (d is not None and not np.isfinite(d).all()):
            self.fallbacks += 1
            return self._braking(x, d)
        c0 = self._c0
        v_prev = x[c0 : c0 + 2]
        self.constraints.shift_bounds(self._l, self._u, v_prev)
        if self._acc is not None:
            c = self._acc.c_z @ x
            if d is not None:
                c += self._acc.c_w @ d
            self._l[self._acc_rows] = -self._acc.bound - c
            self._u[self._acc_rows] = self._acc.bound - c
        self.osqp_solves += 1
        try:
            self._solver.update(q=self.form.gradient(x, ref, d), l=self._l, u=self._u)
            res = self._solver.solve(raise_error=False)
            status = map_osqp_status(res.info.status_val)
        except Exception:  # noqa: BLE001 - a solver failure must never reach the flight loop
            return self._unconstrained_fallback(x, ref, d, SolveStatus.SOLVER_ERROR, 0.0, 0)
        solve_s, iterations = float(res.info.run_time), int(res.info.iter)
        plan = self.form.increments(res.x, v_prev)
        feasible = bool(np.isfinite(plan).all())
        if feasible and self.constraints.violation(plan, v_prev) > 0.0:
            lam = self.constraints.feasible_scaling(plan, v_prev) * (1.0 - 1e-12)
            plan = plan * lam if lam >= self.config.min_repair_scale else plan
            feasible = self.constraints.violation(plan, v_prev) <= 0.0
        early = status.stopped_early and self.config.accept_feasible_iterate
        if feasible and (status.usable or early):
            if self.config.warm_start_shift:
                self._solver.warm_start(x=res.x[self._shift_x], y=res.y[self._shift_y])
            self.fallbacks += not status.usable
            return MpcSolution(
                status=status,
                dv_mps=plan[0].copy(),
                v_cmd_mps=v_prev + plan[0],
                dv_plan_mps=plan,
                predicted=self.qp.predict(x, plan, d),
                solve_s=solve_s,
                iterations=iterations,
                fallback_used=not status.usable,
            )
        if status.usable:
            status = SolveStatus.CONSTRAINT_VIOLATION
        return self._unconstrained_fallback(x, ref, d, status, solve_s, iterations)

    def _plan_solution(self, x, d, dv, status, solve_s, iterations) -> MpcSolution:
        plan = np.zeros((self.config.horizon, 2))
        plan[0] = dv
        return MpcSolution(
            status=status,
            dv_mps=dv,
            v_cmd_mps=x[self._c0 : self._c0 + 2] + dv,
            dv_plan_mps=plan,
            predicted=self.qp.predict(x, plan, d),
            solve_s=solve_s,
            iterations=iterations,
            fallback_used=True,
        )

    def _unconstrained_fallback(self, x, ref, d, status, solve_s, iterations) -> MpcSolution:
        v_prev = x[self._c0 : self._c0 + 2]
        dv = _clip_norm(self.qp.unconstrained(x, ref, d)[0], self._fallback_radius_dv)
        v_cmd = _clip_norm(v_prev + dv, self._fallback_radius_v)
        dv = _clip_norm(v_cmd - v_prev, self._fallback_radius_dv)
        if status in _RESET_AFTER:
            self.reset()
        self.fallbacks += 1
        return self._plan_solution(x, d, dv, status, solve_s, iterations)

    def _braking(self, x, d) -> MpcSolution:
        v_prev = x[self._c0 : self._c0 + 2]
        if d is not None and not np.all(np.isfinite(d)):
            d = None
        if np.all(np.isfinite(v_prev)):
            dv = _clip_norm(-v_prev, self._fallback_radius_dv)
            solution = self._plan_solution(x, d, dv, SolveStatus.NON_FINITE_INPUT, 0.0, 0)
        else:
            n = self.config.horizon
            solution = MpcSolution(
                status=SolveStatus.NON_FINITE_INPUT,
                dv_mps=np.zeros(2),
                v_cmd_mps=np.zeros(2),
                dv_plan_mps=np.zeros((n, 2)),
                predicted=np.full((n + 1, self._nx), np.nan),
                solve_s=0.0,
                iterations=0,
                fallback_used=True,
            )
        self.reset()
        return solution
