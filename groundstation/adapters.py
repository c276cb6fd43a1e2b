"""Adapters from the numerical cores to the flight loop's protocols (``flight.Estimator``/``Controller``).

The cores (``estimation``, ``control``) know nothing of MAVLink records or of the flight loop; these
thin classes feed them the decoded telemetry and turn their results into ``StateEstimate`` and
``ControlOutput``.
"""

from __future__ import annotations

import math
import signal

import numpy as np

from .control.arducopter import FITTED_DELAY_S, FITTED_LAG_S
from .control.arducopter import mpc_overrides as arducopter_mpc_overrides
from .control.mpc import MpcConfig, MpcController, SolveStatus
from .control.px4 import EKF_ACCEL_NOISE_MPS2_RTHZ as PX4_ACCEL_NOISE_MPS2_RTHZ
from .control.px4 import FITTED_DELAY_S as PX4_DELAY_S
from .control.px4 import mpc_overrides as px4_mpc_overrides
from .estimation import DriftEkf, EkfConfig, EstimatorStatus
from .flight import Controller, ControlOutput, StateEstimate
from .frames import LocalFrame
from .link import codec


class GpsPassthrough:
    """No filtering: the latest reported position and velocity (GLOBAL_POSITION_INT).

    The baseline estimator (``estimation.method = "raw"``).
    """

    def __init__(self, *, stale_after_s: float = 1.0):
        self.stale_after_s = stale_after_s
        self._last: codec.GlobalPosition | None = None
        self._p: np.ndarray | None = None

    def on_record(self, rec, p_ned_m) -> None:
        if isinstance(rec, codec.GlobalPosition):
            if self._last is None or rec.t_s >= self._last.t_s:
                self._last = rec
                self._p = p_ned_m  # converted once, by the flight loop

    def on_command(self, t_s: float, v_ned_mps) -> None:
        pass

    def on_autopilot(self, t_s: float) -> None:
        pass

    def estimate(self, t_s: float) -> StateEstimate | None:
        if self._last is None or self._p is None:
            return None
        stale = t_s - self._last.t_s > self.stale_after_s
        return StateEstimate(
            t_s=self._last.t_s,
            p_ne_m=self._p[:2].copy(),
            v_ne_mps=self._last.v_ned_mps[:2].copy(),
            drift_ne_mps=np.zeros(2),
            down_m=float(self._p[2]),
            status="degraded" if stale else "ok",
        )


class ProportionalTracker(Controller):
    """Velocity feed-forward plus proportional position feedback: v = v_ref + kp (p_ref - p)."""

    def __init__(self, reference, *, kp_per_s: float):
        self.reference = reference
        self.kp_per_s = kp_per_s

    def set_reference(self, reference) -> None:
        """Fly another reference from the next command on (a replan spliced in)."""
        self.reference = reference

    def command(self, k: int, est: StateEstimate) -> ControlOutput:
        i = min(k, self.reference.n_samples - 1)
        p_ref, v_ref = self.reference.p_m[i], self.reference.v_mps[i]
        v = v_ref + self.kp_per_s * (p_ref - est.p_ne_m)
        return ControlOutput(v_cmd_ne_mps=v)

    def sent(self, v_ned_mps) -> None:
        pass  # stateless


class EkfEstimator:
    """The drift EKF (``estimation.DriftEkf``) fed with GPS_RAW_INT fixes at their sample time and
    with the velocity commands the ground station sent.

    GPS_RAW_INT is fused (one message per fix, stamped with the fix's sample time); the 10 Hz
    GLOBAL_POSITION_INT / LOCAL_POSITION_NED repeat the latest fix and would add nothing but
    duplicates. Returns None until the filter has initialised; ``status`` is "degraded" when fixes
    stop coming (the flight loop holds, then lands).
    """

    def __init__(self, frame: LocalFrame, config: EkfConfig):
        self.ekf = DriftEkf(config, frame.lat_deg, frame.lon_deg, frame.alt_m)
        self._last_fix: tuple[float, float, float] | None = None

    def on_record(self, rec, p_ned_m) -> None:
        if isinstance(rec, codec.GpsFix) and rec.fix_type >= 3:
            # ArduPilot streams GPS_RAW_INT at the requested rate, not once per fix: the same
            # fix (same sample time and position) can arrive twice. Fuse it once.
            key = (rec.t_s, rec.lat_deg, rec.lon_deg)
            if key == self._last_fix:
                return
            self._last_fix = key
            self.ekf.update_gps(
                rec.t_s, rec.lat_deg, rec.lon_deg, rec.alt_msl_m, v_ned_mps=rec.v_ned_mps
            )

    def on_command(self, t_s: float, v_ned_mps) -> None:
        """All three components: the filter's vertical channel follows the vertical command."""
        self.ekf.command(t_s, np.asarray(v_ned_mps, float))

    def on_autopilot(self, t_s: float) -> None:
        """The autopilot flies from now on (LAND): no horizontal velocity, vertical unknown (a
        2-D command puts the filter's vertical channel back on its constant-velocity model)."""
        self.ekf.command(t_s, np.zeros(2))

    def estimate(self, t_s: float) -> StateEstimate | None:
        e = self.ekf.estimate(t_s)
        if e.status is EstimatorStatus.INITIALISING or not np.all(np.isfinite(e.p_ne_m)):
            return None
        return StateEstimate(
            t_s=e.t_s,
            p_ne_m=e.p_ne_m,
            v_ne_mps=e.v_ne_mps,
            drift_ne_mps=e.drift_ne_mps,
            down_m=e.p_down_m,
            covariance=e.covariance[:6, :6],
            status="degraded" if e.status is EstimatorStatus.DEGRADED else "ok",
            nis=e.nis,
        )


class MpcTracker(Controller):
    """The tracking MPC (``control.MpcController``) on the reference, fed by the estimate.

    ``config.model == "paper"``: the paper's MPC, state ``[q; v_prev]`` (eq. 12), q from the
    estimate, v_prev the horizontal command this tracker sent last. With ``offset_free`` a
    velocity disturbance d enters the prediction (q_{k+1} = q_k + dt (v_k + d)); which one is
    ``config.disturbance``: "drift" (default), the EKF's wind drift ``d = g (w - v_cmd)``, or
    "observed", ``d = v_hat - v_prev``, the estimated ground velocity minus the last command.
    In lockstep flights neither beats the plain paper MPC, and "observed" is clearly worse
    (docs/control.md); the lag model below is what removes the wind offset.

    ``config.model == "lag"`` (beyond the paper): state ``[q; v_hat; v_prev]`` with the
    vehicle's velocity response in the prediction; the reference is the ground velocity at each
    sample (``Reference.ground_window``). With ``offset_free`` the EKF's wind
    ``w = d / g + v_prev`` is the known disturbance, otherwise still air.
    """

    def __init__(self, reference, config: MpcConfig, *, offset_free: bool):
        self.reference = reference
        self.mpc = MpcController(config)
        self.horizon = config.horizon
        self.offset_free = offset_free
        self.lag = config.model == "lag"
        self.observed = config.disturbance == "observed"
        kp, k = config.velocity_gain_per_s, config.drag_per_s
        self._drift_gain = k / (kp + k)  # the EKF's g: d = g (w - v_cmd)
        self.v_prev = np.zeros(2)
        self._resync = False
        self._x = np.zeros(6 if self.lag else 4)

    def _disturbance(self, est: StateEstimate) -> np.ndarray | None:
        if not self.offset_free:
            return None
        if self.lag:
            d = est.drift_ne_mps
            if self._drift_gain <= 0.0 or not np.all(np.isfinite(d)):
                return None
            return d / self._drift_gain + self.v_prev
        d = est.v_ne_mps - self.v_prev if self.observed else est.drift_ne_mps
        return d if np.all(np.isfinite(d)) else None

    def summary_counters(self) -> dict[str, int | float]:
        """``mpc_steps`` (commands computed), ``osqp_solves`` (every step but non-finite input,
        which brakes) and ``mpc_fallbacks`` (steps whose command is not OSQP's converged plan,
        ``MpcSolution.fallback_used``) for summary.json."""
        m = self.mpc
        return {"mpc_steps": m.steps, "osqp_solves": m.osqp_solves, "mpc_fallbacks": m.fallbacks}

    def set_reference(self, reference) -> None:
        """Fly another reference from the next command on (a replan spliced in); the solver's
        warm start belongs to the old one (``MpcController.reset``)."""
        self.reference = reference
        self.mpc.reset()

    def sent(self, v_ned_mps) -> None:
        """The horizontal command the loop actually sent. If it is not this tracker's (the loop
        held at zero, or clipped it), the next step starts from the vehicle's estimated velocity:
        the command history no longer describes what the vehicle is doing."""
        v0, v1 = (float(x) for x in np.asarray(v_ned_mps, float)[:2])
        p0, p1 = self.v_prev.tolist()
        if math.isfinite(v0 + v1 + p0 + p1):  # np.allclose(v, v_prev, atol=1e-9), on floats
            close = abs(v0 - p0) <= 1e-9 + 1e-5 * abs(p0) and abs(v1 - p1) <= 1e-9 + 1e-5 * abs(p1)
        else:
            close = bool(np.allclose((v0, v1), (p0, p1), atol=1e-9))
        self._resync = not close

    def command(self, k: int, est: StateEstimate) -> ControlOutput:
        if self._resync and np.all(np.isfinite(est.v_ne_mps)):
            self.v_prev = np.asarray(est.v_ne_mps, float).copy()
        self._resync = False
        x = self._x
        x[:2] = est.p_ne_m
        if self.lag:
            x[2:4] = est.v_ne_mps
            ref = self.reference.ground_window(k, self.horizon)
        else:
            ref = self.reference.window(k, self.horizon)
        x[-2:] = self.v_prev
        sol = self.mpc.solve(x, ref, self._disturbance(est))
        if sol.status is SolveStatus.INTERRUPTED:
            # OSQP installs its own SIGINT handler during a solve and swallows Ctrl-C: pass it
            # on, so the flight loop's handler sees it (and lands the vehicle).
            signal.raise_signal(signal.SIGINT)
        self.v_prev = np.asarray(sol.v_cmd_mps, float)
        return ControlOutput(
            v_cmd_ne_mps=self.v_prev.copy(),
            predicted_m=np.asarray(sol.predicted[:, :2]),
            status=sol.status.value + (" (fallback)" if sol.fallback_used else ""),
            solve_s=sol.solve_s,
        )


def dryden_horizontal(altitude_m: float, sigma_w_mps: float) -> tuple[float, float]:
    """MIL-F-8785C low-altitude turbulence: horizontal intensity (m/s) and length scale (m) at
    ``altitude_m`` from the vertical intensity ``sigma_w_mps`` (what SIM_WIND_TURB sets).
    sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4, L_u = h / (0.177 + 0.000823 h)^1.2, h in ft."""
    h_ft = max(altitude_m, 3.0) / 0.3048
    den = 0.177 + 0.000823 * h_ft
    return sigma_w_mps / den**0.4, h_ft / den**1.2 * 0.3048


# control.model = "arducopter": the EKF's unmodelled horizontal acceleration (white, per axis).
# The linear model (gain jerk / accel, no drag) leaves ArduCopter's jerk limit and square-root
# regime out; fitted on a recorded SITL flight of missions/arducopter.toml so that the velocity
# NEES and the NIS sit near their dof (docs/estimation.md, "EKF on ArduCopter").
ARDUCOPTER_ACCEL_NOISE_MPS2_RTHZ = 1.0


def ekf_config_for(mission) -> EkfConfig:
    """The EKF's physical model from the mission: the vehicle's velocity loop and drag, the
    expected turbulence at the flight altitude and the GPS noise (the process noise follows).

    ``control.model = "arducopter"``: the vehicle's response the MPC predicts with
    (``control.arducopter.mpc_overrides``: gain PSC_JERK_XY / WPNAV_ACCEL, no drag: its integrator
    leaves no offset), clipped at ``vehicle.accel_max_mps2`` (the shaper's linear regime), the
    commands taking effect after the identified delay + lag, and unmodelled acceleration noise
    for the shaping the linear model leaves out. ``estimation.gps_stamp = "received"``: fixes
    fused ``sensors.gps_lag_s`` before their time stamp.
    """
    sigma_u, length_m = dryden_horizontal(mission.mission.altitude_m, mission.wind.turbulence_mps)
    lag_s = mission.sensors.gps_lag_s if mission.estimation.gps_stamp == "received" else 0.0
    common = {
        "turbulence_sigma_mps": max(sigma_u, 0.05),
        "turbulence_length_scale_m": length_m,
        "gps_horizontal_sigma_m": max(mission.sensors.gps_noise_m, 0.05),
        "gps_stamp_lag_s": lag_s,
    }
    if mission.control.model == "arducopter":
        v, c = mission.vehicle, mission.control
        shaper = arducopter_mpc_overrides(v.accel_max_mps2, c.jerk_mps3)
        return EkfConfig(
            velocity_gain_per_s=shaper["velocity_gain_per_s"],
            drag_per_s=shaper["drag_per_s"],
            accel_max_mps2=shaper["demand_max_mps2"],
            command_delay_s=FITTED_DELAY_S + FITTED_LAG_S,
            accel_noise_density_mps2_rthz=ARDUCOPTER_ACCEL_NOISE_MPS2_RTHZ,
            duplicate_by_value=False,  # ArduPilot: a repeated fix repeats its stamp too
            **common,
        )
    if mission.control.model == "px4":  # control/px4.py: PX4's OFFBOARD velocity response
        px4 = px4_mpc_overrides(mission.vehicle.accel_max_mps2)
        return EkfConfig(
            velocity_gain_per_s=px4["velocity_gain_per_s"],
            drag_per_s=px4["drag_per_s"],
            command_delay_s=PX4_DELAY_S,
            accel_noise_density_mps2_rthz=PX4_ACCEL_NOISE_MPS2_RTHZ,
            **common,
        )
    return EkfConfig(
        velocity_gain_per_s=mission.vehicle.velocity_gain_per_s,
        drag_per_s=mission.vehicle.drag_per_s,
        **common,
    )


def mpc_config_for(mission, *, deterministic: bool = False) -> MpcConfig:
    """The MPC's settings from the mission. ``deterministic`` (lockstep) drops OSQP's wall-time
    limit, so that a loaded machine cannot change the flight. ``control.model`` selects the
    prediction model (with the vehicle's velocity gain and drag for "lag"); the offset-free
    disturbance signal is ``control.disturbance`` ("drift", the default, or "observed")."""
    c, v = mission.control, mission.vehicle
    extra: dict = {"time_limit_s": 0.0} if deterministic else {}
    # the planner's bound when it has one: the MPC flies the plan's own limit
    accel = mission.planner.accel_max_mps2
    accel = accel if math.isfinite(accel) else v.accel_max_mps2
    model = {
        "model": c.model,
        "velocity_gain_per_s": v.velocity_gain_per_s,
        "drag_per_s": v.drag_per_s,
        # lag model: the velocity loop's demand Kp (u - v) may reach 1.5x the acceleration limit
        # (the vehicle clips it at its tilt limit, the feedback absorbs the difference); measured
        # better than a demand bound at the limit itself (docs/control.md).
        "demand_max_mps2": 1.5 * accel,
    }
    if c.model == "arducopter":  # the lag model with ArduCopter's shaper (control/arducopter.py)
        model = arducopter_mpc_overrides(v.accel_max_mps2, c.jerk_mps3)
    if c.model == "px4":  # the lag model with PX4's identified response (control/px4.py)
        model = px4_mpc_overrides(accel)
    return MpcConfig(
        **extra,
        **model,
        disturbance=c.disturbance,
        accel_polygon_sides=16 if model["model"] == "lag" else 8,
        dt_s=c.dt_s,
        horizon=c.horizon,
        r1=tuple(tuple(float(c.r1_diag[i]) if i == j else 0.0 for j in range(4)) for i in range(4)),
        r2=tuple(tuple(float(c.r2_diag[i]) if i == j else 0.0 for j in range(2)) for i in range(2)),
        accel_max_mps2=accel,
        vmax_mps=v.command_limit_mps,
    )
