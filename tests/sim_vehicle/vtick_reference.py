"""The physics tick as it was at main fa5ad4f (before helper vtick's float paths), kept verbatim
as the specification the fast tick is checked against digit for digit (tests/sim_vehicle/
test_vtick_tick.py): the autopilot, the wind, the GPS, the GUIDED shaper and the Simulation of
that commit; the dynamics through ``step_reference`` (the vector form ``step`` was already
checked against there). Only what the float tick rewrote is copied here, verbatim; the pieces
that are the same at fa5ad4f and now (constants, parameter and fix types, the enums, the
parameter readers, SteadyWind, the Dryden scales) are imported from sim_vehicle instead of
copied. Not a test module: nothing to collect."""

# ruff: noqa

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim_vehicle.clock import PHYSICS_RATE_HZ
from sim_vehicle.dynamics import DynamicsParams, VehicleState
from sim_vehicle.dynamics import step_reference as step
from sim_vehicle.modes import ARDUCOPTER, Flavour, Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import GuidedSetpoint, SetpointKind
from sim_vehicle.autopilot import (  # unchanged since fa5ad4f: imported, not copied
    ACCEPTED,
    DENIED,
    FAILED,
    FORCE_ARM_MAGIC,
    FORCE_DISARM_MAGIC,
    IN_PROGRESS,
    LAND_HIGH_ALT_M,
    RTL_ARRIVE_TOL_M,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_NOTICE,
    SEV_WARNING,
    TAKEOFF_DONE_TOL_M,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    Control,
    GuidedSub,
    RtlPhase,
    StatusText,
    TargetEcho,
)
from sim_vehicle.sensors import _EPS_S, GpsFix, GpsParams
from sim_vehicle.shaping import _sqrt_shaped
from sim_vehicle.simulation import TICK_US, dynamics_params_from, gps_params_from, steady_wind_from
from sim_vehicle.wind import (
    _SQRT3,
    FT_PER_M,
    NORMALS_BLOCK,
    DrydenScales,
    GustEvent,
    SteadyWind,
    _finite,
    dryden_low_altitude,
    ned_to_wind_from,
    wind_from_to_ned,
)


# ---------------------------------------- sim_vehicle/shaping.py at fa5ad4f


def _limit(x: np.ndarray, radius: float) -> np.ndarray:
    n = float(math.hypot(x[0], x[1]))
    return x * (radius / n) if n > radius else x


def shape_horizontal(
    v_target: np.ndarray,
    a_target: np.ndarray,
    v_cmd: np.ndarray,
    accel_max_mps2: float,
    jerk_max_mps3: float,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step: (target velocity (2,), target acceleration (2,)) towards v_cmd (2,)."""
    err = np.asarray(v_cmd, float) - v_target
    n = float(math.hypot(err[0], err[1]))
    a_des = np.zeros(2)
    if n > 0.0:
        a_des = err * (_sqrt_shaped(n, jerk_max_mps3 / accel_max_mps2, jerk_max_mps3, dt_s) / n)
    a_des = _limit(a_des, accel_max_mps2)
    a_new = a_target + _limit(a_des - a_target, jerk_max_mps3 * dt_s)
    return v_target + a_new * dt_s, a_new


# ---------------------------------------- sim_vehicle/wind.py at fa5ad4f


class DrydenTurbulence:
    """Dryden turbulence, MIL-F-8785C low altitude, as exactly discretised shaping filters.

    u (along the mean wind): first order, autocorrelation sigma_u^2 exp(-tau/T_u);
    v (cross) and w (vertical): the Dryden second-order form (1 + sqrt(3) T s)/(1 + T s)^2, with
    autocorrelation sigma^2 exp(-tau/T)(1 - tau/(2T)); T = L / V with V the airspeed through the
    turbulence field (>= v_min_mps). Each filter's state is kept normalised to unit variance, so
    the output standard deviation is sigma even when T changes with altitude or speed.
    mean_from_deg orients u along the mean wind (the direction it comes FROM).
    """

    def __init__(
        self,
        *,
        sigma_w_mps: float,
        rng: np.random.Generator,
        mean_from_deg: float = 0.0,
        v_min_mps: float = 1.0,
        mean_wind_ned_mps: np.ndarray | None = None,
    ) -> None:
        if not (math.isfinite(sigma_w_mps) and 0.0 <= sigma_w_mps <= 100.0):
            raise ValueError(
                f"DrydenTurbulence.sigma_w_mps={sigma_w_mps!r}: expected 0..100 m/s (= 0.1 W20)"
            )
        if not (math.isfinite(v_min_mps) and v_min_mps > 0.0):
            raise ValueError(f"DrydenTurbulence.v_min_mps={v_min_mps!r}: expected > 0 m/s")
        self.sigma_w_mps = float(sigma_w_mps)
        self.mean_from_deg = float(mean_from_deg)
        self.v_min_mps = float(v_min_mps)
        self.mean_wind_ned_mps = (
            np.zeros(3) if mean_wind_ned_mps is None else np.asarray(mean_wind_ned_mps, float)
        )
        self._rng = rng
        # Normalised states: u scalar, v and w two-vectors; started in the stationary law.
        self._xu = float(rng.standard_normal())
        self._xv = tuple(float(z) for z in rng.standard_normal(2))
        self._xw = tuple(float(z) for z in rng.standard_normal(2))
        self._t_s: float | None = None
        self._to_cs: tuple[float, float, float] | None = None  # mean_from_deg, cos, sin of "to"
        self._normals_block: list[float] = []  # drawn ahead (_normals)
        self._normals_i = 0

    def _normals(self) -> list[float]:
        """The next 5 standard normals of the generator: drawn in blocks of NORMALS_BLOCK, which
        gives the same numbers in the same order as ``standard_normal(5)`` per sample (a
        Generator's normals are one sequence however they are requested; the generator is this
        filter's alone, tests/sim_vehicle/test_vehicle_wind.py checks it)."""
        i = self._normals_i
        if i + 5 > len(self._normals_block):
            self._normals_block = self._rng.standard_normal(NORMALS_BLOCK * 5).tolist()
            i = 0
        self._normals_i = i + 5
        return self._normals_block[i : i + 5]

    @staticmethod
    def _first_order(x: float, r: float, n: float) -> float:
        a = math.exp(-r)
        return a * x + math.sqrt(max(0.0, 1.0 - a * a)) * n

    @staticmethod
    def _second_order(
        x: tuple[float, float], r: float, n1: float, n2: float
    ) -> tuple[float, float]:
        # Normalised critically damped filter: Phi = e^-r [[1+r, r], [-r, 1-r]], Q = I - Phi Phi^T,
        # noise = chol(Q) n with the 2x2 Cholesky factor written out.
        e = math.exp(-r)
        a, b, c, d = e * (1.0 + r), e * r, -e * r, e * (1.0 - r)
        q11 = 1.0 - (a * a + b * b)
        q12 = -(a * c + b * d)
        q22 = 1.0 - (c * c + d * d)
        l11 = math.sqrt(max(q11, 0.0))
        l21 = q12 / l11 if l11 > 1e-12 else 0.0
        l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
        x1, x2 = x
        return a * x1 + b * x2 + l11 * n1, c * x1 + d * x2 + l21 * n1 + l22 * n2

    def sample(
        self, t_s: float, p_ned_m: np.ndarray, v_ned_mps: np.ndarray | None = None
    ) -> np.ndarray:
        """Turbulence velocity (NED m/s) at t_s for a vehicle at p_ned_m moving at v_ned_mps."""
        return np.array(self.sample_floats(t_s, p_ned_m, v_ned_mps))

    def sample_floats(
        self, t_s: float, p_ned_m: np.ndarray, v_ned_mps: np.ndarray | None = None
    ) -> tuple[float, float, float]:
        """``sample`` as three floats (the physics step's path: no array per component)."""
        if self.sigma_w_mps <= 0.0:
            self._t_s = t_s
            return 0.0, 0.0, 0.0
        alt_m = max(-float(p_ned_m[2]), 0.0)
        s_uv, s_w, l_uv, l_w = _dryden_terms(alt_m, self.sigma_w_mps)
        v = _ZERO3 if v_ned_mps is None else np.asarray(v_ned_mps, float)
        rel = v - self.mean_wind_ned_mps
        # np.linalg.norm of a 3-vector is sqrt(x . x), and x . x is BLAS ddot (fused multiply-adds
        # here): the same dot keeps the same digits, a float sum of squares would not.
        airspeed = max(math.sqrt(rel.dot(rel)), self.v_min_mps)
        if self._t_s is not None:
            dt = t_s - self._t_s
            if dt < 0:
                raise ValueError(f"DrydenTurbulence.sample t_s={t_s!r}: went back from {self._t_s}")
            if dt > 0:
                n0, n1, n2, n3, n4 = self._normals()
                self._xu = self._first_order(self._xu, dt * airspeed / l_uv, n0)
                self._xv = self._second_order(self._xv, dt * airspeed / l_uv, n1, n2)
                self._xw = self._second_order(self._xw, dt * airspeed / l_w, n3, n4)
        self._t_s = t_s
        u = s_uv * self._xu
        vv = s_uv * 0.5 * (self._xv[0] + _SQRT3 * self._xv[1])
        w = s_w * 0.5 * (self._xw[0] + _SQRT3 * self._xw[1])
        # u along the direction the wind blows TO, v to its right, w down.
        if self._to_cs is None or self._to_cs[0] != self.mean_from_deg:
            to = math.radians(self.mean_from_deg + 180.0)
            self._to_cs = (self.mean_from_deg, math.cos(to), math.sin(to))
        _, c, s = self._to_cs
        return c * u - s * vv, s * u + c * vv, w


_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


def _dryden_terms(alt_m: float, sigma_w_mps: float) -> tuple[float, float, float, float]:
    """``dryden_low_altitude`` as (sigma_uv, sigma_w, L_uv, L_w), same digits, no dataclass."""
    h_ft = min(max(alt_m * FT_PER_M, 10.0), 1000.0)
    den = 0.177 + 0.000823 * h_ft
    return sigma_w_mps / den**0.4, sigma_w_mps, h_ft / den**1.2 / FT_PER_M, h_ft / FT_PER_M


class Gusts:
    """Discrete 1-cosine gusts: a fixed list of GustEvent plus optional random ones.

    Random gusts arrive as a Poisson process (rate_hz), horizontal, uniform direction, peak
    amp_mps, duration_s; generated lazily from rng as time advances.
    """

    def __init__(
        self,
        *,
        events: tuple[GustEvent, ...] = (),
        rate_hz: float = 0.0,
        amp_mps: float = 0.0,
        duration_s: float = 2.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and 0.0 <= rate_hz <= 10.0):
            raise ValueError(f"Gusts.rate_hz={rate_hz!r}: expected 0..10 1/s")
        if rate_hz > 0.0 and rng is None:
            raise ValueError("Gusts.rng=None: expected a numpy Generator when rate_hz > 0")
        self.events = list(events)
        self.rate_hz = float(rate_hz)
        self.amp_mps = float(amp_mps)
        self.duration_s = float(duration_s)
        self._rng = rng
        self._next_arrival_s: float | None = None

    def _generate_until(self, t_s: float) -> None:
        if self.rate_hz <= 0.0 or self._rng is None:
            return
        if self._next_arrival_s is None:
            self._next_arrival_s = float(self._rng.exponential(1.0 / self.rate_hz))
        while self._next_arrival_s <= t_s:
            heading = float(self._rng.uniform(0.0, 2.0 * math.pi))
            peak = (self.amp_mps * math.cos(heading), self.amp_mps * math.sin(heading), 0.0)
            self.events.append(
                GustEvent(
                    start_s=self._next_arrival_s, duration_s=self.duration_s, peak_ned_mps=peak
                )
            )
            self._next_arrival_s += float(self._rng.exponential(1.0 / self.rate_hz))
        horizon = t_s - 10.0 * max(self.duration_s, 1.0)
        self.events = [e for e in self.events if e.start_s + e.duration_s >= horizon]

    def sample(
        self, t_s: float, p_ned_m: np.ndarray, v_ned_mps: np.ndarray | None = None
    ) -> np.ndarray:
        return np.array(self.sample_floats(t_s, p_ned_m, v_ned_mps))

    def sample_floats(
        self, t_s: float, p_ned_m: np.ndarray, v_ned_mps: np.ndarray | None = None
    ) -> tuple[float, float, float]:
        """``sample`` as three floats: the sum of ``GustEvent.value`` in event order (an event
        outside its window adds nothing)."""
        self._generate_until(t_s)
        g0 = g1 = g2 = 0.0
        for e in self.events:
            x = (t_s - e.start_s) / e.duration_s
            if 0.0 <= x <= 1.0:
                k = 0.5 * (1.0 - math.cos(2.0 * math.pi * x))
                p0, p1, p2 = e.peak_ned_mps
                g0, g1, g2 = g0 + k * p0, g1 + k * p1, g2 + k * p2
        return g0, g1, g2


class CombinedWind:
    """Sum of models; the steady part can change with a first-order lag of time constant tc_s."""

    def __init__(
        self,
        *,
        steady: SteadyWind,
        turbulence: DrydenTurbulence | None = None,
        gusts: Gusts | None = None,
        tc_s: float = 0.0,
    ) -> None:
        self.steady = steady
        self.turbulence = turbulence
        self.gusts = gusts
        self.tc_s = float(tc_s)
        self._mean_ned_mps = steady.wind_ned_mps
        self._t_s: float | None = None

    def set_steady(self, steady: SteadyWind) -> None:
        """New steady target; reached with time constant tc_s (instantly if tc_s == 0)."""
        self.steady = steady
        if self.tc_s <= 0.0:
            self._mean_ned_mps = steady.wind_ned_mps

    @property
    def mean_ned_mps(self) -> np.ndarray:
        return self._mean_ned_mps

    def sample(
        self, t_s: float, p_ned_m: np.ndarray, v_ned_mps: np.ndarray | None = None
    ) -> np.ndarray:
        target = self.steady.wind_ned_mps
        if self._t_s is not None and self.tc_s > 0.0:
            a = math.exp(-max(t_s - self._t_s, 0.0) / self.tc_s)
            self._mean_ned_mps = a * self._mean_ned_mps + (1.0 - a) * target
        elif self.tc_s <= 0.0:
            self._mean_ned_mps = target
        self._t_s = t_s
        o0, o1, o2 = self._mean_ned_mps.tolist()
        if self.turbulence is not None:
            self.turbulence.mean_wind_ned_mps = self._mean_ned_mps
            self.turbulence.mean_from_deg = self.steady.from_deg
            t0, t1, t2 = self.turbulence.sample_floats(t_s, p_ned_m, v_ned_mps)
            o0, o1, o2 = o0 + t0, o1 + t1, o2 + t2
        if self.gusts is not None:
            g0, g1, g2 = self.gusts.sample_floats(t_s, p_ned_m, v_ned_mps)
            o0, o1, o2 = o0 + g0, o1 + g1, o2 + g2
        return np.array((o0, o1, o2))


# ---------------------------------------- sim_vehicle/sensors.py at fa5ad4f


class GpsSensor:
    """Produces GpsFix objects from true states; call poll() at every physics tick."""

    def __init__(self, params: GpsParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._k = -1  # index of the next sample on the grid k / rate_hz (-1: anchor at next poll)
        self._pending: deque[GpsFix] = deque()
        self._outage_until_s = -math.inf

    def set_params(self, params: GpsParams) -> None:
        """Change parameters at run time; the sample grid restarts at the next instant."""
        if params.rate_hz != self.params.rate_hz:
            self._k = -1  # re-anchored on next poll
        self.params = params

    def _next_sample_s(self, t_s: float) -> float:
        if self._k < 0:
            self._k = math.ceil(t_s * self.params.rate_hz - _EPS_S)
        return self._k / self.params.rate_hz

    def poll(self, t_s: float, state: VehicleState) -> list[GpsFix]:
        """Sample if a grid instant has come (state must be the true state at t_s); return the
        fixes whose delivery time has come, oldest first."""
        p = self.params
        due = False
        while self._next_sample_s(t_s) <= t_s + _EPS_S:
            self._k += 1  # grid instants passed since the last poll collapse into one sample
            due = True
        scheduled = p.outage_start_s <= t_s < p.outage_start_s + p.outage_s
        if due and p.enabled and t_s >= self._outage_until_s and not scheduled:
            if p.dropout_prob > 0.0 and self._rng.random() < p.dropout_prob:
                self._outage_until_s = t_s + p.dropout_s
            else:
                self._pending.append(self._sample(t_s, state))
        out = []
        while self._pending and self._pending[0].t_available_s <= t_s + _EPS_S:
            out.append(self._pending.popleft())
        return out

    def _sample(self, t_s: float, state: VehicleState) -> GpsFix:
        p = self.params
        n = self._rng.standard_normal(6)
        sp = np.array([p.pos_sigma_h_m, p.pos_sigma_h_m, p.pos_sigma_v_m])
        sv = np.array([p.vel_sigma_h_mps, p.vel_sigma_h_mps, p.vel_sigma_v_mps])
        return GpsFix(
            t_sample_s=t_s,
            t_available_s=t_s + p.lag_s,
            p_ned_m=state.p_ned_m + sp * n[:3],
            v_ned_mps=state.v_ned_mps + sv * n[3:],
            fix_type=3,
            num_sats=p.num_sats,
            pos_sigma_h_m=p.pos_sigma_h_m,
            pos_sigma_v_m=p.pos_sigma_v_m,
            vel_sigma_h_mps=p.vel_sigma_h_mps,
        )


# ---------------------------------------- sim_vehicle/autopilot.py at fa5ad4f

# MAV_RESULT
# MAV_SEVERITY


class Autopilot:
    """Mode/arming state machine with an ArduCopter flavour. Mutable; time passed in."""

    def __init__(self, params: ParamStore, *, flavour: Flavour = ARDUCOPTER) -> None:
        self.params = params
        self.flavour = flavour
        self.mode: Mode = flavour.boot_mode
        self.armed = False
        self.failsafe_gcs = False
        self._texts: list[StatusText] = []
        self._last_gcs_s: float | None = None
        self._landed_since_s: float | None = None
        self._guided = GuidedSub.IDLE
        self._target_p: np.ndarray | None = None
        self._target_v: np.ndarray | None = None
        self._target_v_t_s = 0.0
        self._yaw_target: float | None = None
        self._yaw_rate: float | None = None
        self._hold_p: np.ndarray | None = None  # LOITER / LAND horizontal hold
        self._rtl_phase = RtlPhase.CLIMB
        self._rtl_alt_m = 0.0
        self._timed_out = False
        self._v_out = np.zeros(3)  # last velocity command (for WPNAV_ACCEL shaping)
        self._t_last_s: float | None = None

    # ---------------------------------------------------------------- outputs
    def drain_texts(self) -> list[StatusText]:
        out, self._texts = self._texts, []
        return out

    def _say(self, severity: int, text: str) -> None:
        self._texts.append(StatusText(severity=severity, text=text[:50]))

    # ---------------------------------------------------------------- inputs
    def gcs_heartbeat(self, t_s: float) -> None:
        """A heartbeat (or lockstep step) from a ground station arrived at sim time t_s."""
        self._last_gcs_s = t_s
        if self.failsafe_gcs:
            self.failsafe_gcs = False
            self._say(SEV_NOTICE, "GCS Failsafe Cleared")

    def set_mode(self, number: int, t_s: float, state: VehicleState) -> int:
        """Switch to ArduCopter mode `number`; returns a MAV_RESULT."""
        mode = self.flavour.mode_from_number(number)
        if mode is None:
            self._say(SEV_WARNING, f"Flight mode change failed: unknown mode {number}")
            return DENIED
        if mode != self.mode:  # like ArduCopter, re-selecting the current mode changes nothing
            self._enter_mode(mode, t_s, state)
        return ACCEPTED

    def _enter_mode(self, mode: Mode, t_s: float, state: VehicleState) -> None:
        self.mode = mode
        p = np.array(state.p_ned_m, dtype=float)
        self._yaw_target = None
        self._yaw_rate = None
        if mode == Mode.GUIDED:
            if state.landed:
                self._guided = GuidedSub.IDLE
            else:  # hold where we are
                self._guided = GuidedSub.POSITION
                self._target_p = p
        elif mode in (Mode.LOITER, Mode.LAND):
            self._hold_p = p
        elif mode == Mode.RTL:
            self._rtl_phase = RtlPhase.CLIMB
            rtl_alt = self.params["RTL_ALT_M"]
            self._rtl_alt_m = max(rtl_alt, -p[2]) if rtl_alt > 0 else -p[2]
            self._hold_p = p

    def arm(self, arm: bool, force: bool, t_s: float, state: VehicleState) -> int:
        if arm:
            if self.armed:
                return ACCEPTED
            if not force and self.mode not in self.flavour.armable_modes:
                self._say(SEV_CRITICAL, f"Arm: Mode not armable ({self.mode.name})")
                return FAILED
            if not force and not state.landed:
                return FAILED
            self.armed = True
            self._landed_since_s = t_s if state.landed else None
            self._say(SEV_INFO, "Arming motors")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        if not force and not state.landed:
            self._say(SEV_CRITICAL, "Disarm: vehicle is flying")
            return FAILED
        self._disarm("Disarming motors")
        return ACCEPTED

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._guided = GuidedSub.IDLE
        self._landed_since_s = None
        self._say(SEV_INFO, why)

    def takeoff(self, alt_m: float, t_s: float, state: VehicleState) -> int:
        """NAV_TAKEOFF: alt_m above home. FAILED unless GUIDED, armed and landed."""
        if not (math.isfinite(alt_m) and 0.0 < alt_m <= 1000.0):
            return DENIED
        if self.mode != Mode.GUIDED or not self.armed or not state.landed:
            return FAILED
        self._guided = GuidedSub.TAKEOFF
        self._target_p = np.array([state.p_ned_m[0], state.p_ned_m[1], -alt_m])
        self._say(SEV_INFO, f"Takeoff to {alt_m:.1f} m")
        return ACCEPTED

    def land(self, t_s: float, state: VehicleState) -> int:
        self._enter_mode(Mode.LAND, t_s, state)
        return ACCEPTED

    def setpoint(self, sp: GuidedSetpoint, t_s: float, state: VehicleState) -> str:
        """Apply a decoded SET_POSITION_TARGET_LOCAL_NED. Returns what happened:
        'ignored-mode', 'ignored-landed', 'ignored', 'hold' or 'accepted'."""
        if self.mode != Mode.GUIDED:
            return "ignored-mode"
        if not self.armed or state.landed or self._guided == GuidedSub.IDLE:
            return "ignored-landed"
        if sp.kind == SetpointKind.IGNORED:
            return "ignored"
        if sp.kind == SetpointKind.HOLD:
            self._say(SEV_WARNING, f"Setpoint rejected: {sp.reason}")
            self._stop(t_s)
            return "hold"
        self._yaw_target = sp.yaw_rad
        self._yaw_rate = sp.yaw_rate_radps
        if sp.kind == SetpointKind.VELOCITY:
            self._guided = GuidedSub.VELOCITY
            self._target_v = sp.v_ned_mps
        elif sp.kind == SetpointKind.POSITION:
            self._guided = GuidedSub.POSITION
            self._target_p = sp.p_ned_m
        else:
            self._guided = GuidedSub.POSVEL
            self._target_p = sp.p_ned_m
            self._target_v = sp.v_ned_mps
        self._target_v_t_s = t_s
        self._timed_out = False
        return "accepted"

    def _stop(self, t_s: float) -> None:
        """Stop and hold: zero velocity target in GUIDED."""
        self._guided = GuidedSub.VELOCITY
        self._target_v = np.zeros(3)
        self._target_v_t_s = t_s
        self._yaw_target = self._yaw_rate = None

    # ---------------------------------------------------------------- state queries
    @property
    def guided_sub(self) -> GuidedSub:
        return self._guided

    def landed_state(self, state: VehicleState) -> int:
        """MAV_LANDED_STATE: 1 on ground, 2 in air, 3 taking off, 4 landing."""
        if state.landed:
            return 1
        if self.mode == Mode.GUIDED and self._guided == GuidedSub.TAKEOFF:
            return 3
        if self.mode == Mode.LAND or (self.mode == Mode.RTL and self._rtl_phase == RtlPhase.LAND):
            return 4
        return 2

    def target_echo(self, state: VehicleState) -> TargetEcho | None:
        """The active GUIDED target, or None outside GUIDED."""
        if self.mode != Mode.GUIDED:
            return None
        mask = 0b111 << 6  # accelerations never used
        p = self._target_p if self._target_p is not None else np.zeros(3)
        v = np.zeros(3)
        if self._guided in (GuidedSub.POSITION, GuidedSub.TAKEOFF, GuidedSub.IDLE):
            mask |= 0b111 << 3
        elif self._guided == GuidedSub.VELOCITY:
            mask |= 0b111
            v = self._target_v if not self._timed_out else np.zeros(3)
        else:
            v = self._target_v if not self._timed_out else np.zeros(3)
        if self._yaw_target is None:
            mask |= 1 << 10
        if self._yaw_rate is None:
            mask |= 1 << 11
        return TargetEcho(
            type_mask=mask,
            p_ned_m=np.asarray(p, float),
            v_ned_mps=np.asarray(v, float),
            yaw_rad=self._yaw_target or 0.0,
            yaw_rate_radps=self._yaw_rate or 0.0,
        )

    # ---------------------------------------------------------------- the tick
    def _pos_ctrl(self, target: np.ndarray, state: VehicleState, v_ff=None) -> np.ndarray:
        """Position loop -> velocity command: P on position, limited to WPNAV speeds."""
        e = np.asarray(target, float) - state.p_ned_m
        v = np.array(
            [
                self.params["PSC_POSXY_P"] * e[0],
                self.params["PSC_POSXY_P"] * e[1],
                self.params["PSC_POSZ_P"] * e[2],
            ]
        )
        vmax = self.params["WPNAV_SPEED"] / 100.0
        h = math.hypot(v[0], v[1])
        if h > vmax:
            v[:2] *= vmax / h
        if v_ff is not None:
            v = v + v_ff
        return v

    def _descent_rate_mps(self, state: VehicleState) -> float:
        alt = -float(state.p_ned_m[2])
        if alt > LAND_HIGH_ALT_M:
            high = self.params["LAND_SPEED_HIGH"] or self.params["WPNAV_SPEED_DN"]
            return high / 100.0
        return self.params["LAND_SPEED"] / 100.0

    def update(self, t_s: float, state: VehicleState) -> Control:
        """Run the autopilot at sim time t_s with the true state; returns the control."""
        self._check_failsafes(t_s, state)
        self._check_landed(t_s, state)
        zero = np.zeros(3)
        if not self.armed:
            self._v_out, self._t_last_s = np.zeros(3), t_s
            return Control(
                v_cmd_ned_mps=zero, yaw_target_rad=None, yaw_rate_cmd_radps=None, motors_on=False
            )
        v_cmd = zero
        yaw_t, yaw_r = self._yaw_target, self._yaw_rate
        if self.mode == Mode.GUIDED:
            v_cmd = self._guided_velocity(t_s, state)
        elif self.mode == Mode.LOITER:
            v_cmd = self._pos_ctrl(self._hold_p, state) if not state.landed else zero
        elif self.mode == Mode.LAND:
            v_cmd = self._land_velocity(state)
        elif self.mode == Mode.RTL:
            v_cmd = self._rtl_velocity(state)
        # STABILIZE and BRAKE without pilot input: stop (zero velocity), hold altitude.
        v_cmd = self._shape(v_cmd, t_s)
        return Control(
            v_cmd_ned_mps=v_cmd, yaw_target_rad=yaw_t, yaw_rate_cmd_radps=yaw_r, motors_on=True
        )

    def _shape(self, v_cmd: np.ndarray, t_s: float) -> np.ndarray:
        """Limit how fast autopilot navigation changes the horizontal velocity command
        (WPNAV_ACCEL). GUIDED velocity setpoints pass unshaped: the GCS owns their dynamics."""
        dt = 0.0 if self._t_last_s is None else t_s - self._t_last_s
        self._t_last_s = t_s
        direct = self.mode == Mode.GUIDED and self._guided == GuidedSub.VELOCITY
        if not direct and dt > 0.0:
            v_cmd = np.array(v_cmd, dtype=float)
            dv = v_cmd[:2] - self._v_out[:2]
            lim = self.params["WPNAV_ACCEL"] / 100.0 * dt
            n = math.hypot(dv[0], dv[1])
            if n > lim:
                v_cmd[:2] = self._v_out[:2] + dv * (lim / n)
        self._v_out = np.asarray(v_cmd, dtype=float)
        return v_cmd

    def _guided_velocity(self, t_s: float, state: VehicleState) -> np.ndarray:
        sub = self._guided
        if sub == GuidedSub.IDLE or state.landed and sub != GuidedSub.TAKEOFF:
            return np.zeros(3)
        if sub == GuidedSub.TAKEOFF:
            v = self._pos_ctrl(self._target_p, state)
            if -state.p_ned_m[2] >= -self._target_p[2] - TAKEOFF_DONE_TOL_M:
                self._guided = GuidedSub.POSITION
                self._say(SEV_INFO, "Takeoff complete")
            else:  # climb at least gently so that the vehicle leaves the ground
                v[2] = min(v[2], -0.5)
            return v
        timeout = self.params["GUID_TIMEOUT"]
        fresh = (t_s - self._target_v_t_s) <= timeout
        if sub in (GuidedSub.VELOCITY, GuidedSub.POSVEL) and not fresh and not self._timed_out:
            self._timed_out = True
            self._yaw_rate = None
        if sub == GuidedSub.VELOCITY:
            return np.zeros(3) if self._timed_out else np.array(self._target_v, float)
        if sub == GuidedSub.POSITION:
            return self._pos_ctrl(self._target_p, state)
        v_ff = None if self._timed_out else self._target_v
        return self._pos_ctrl(self._target_p, state, v_ff)

    def _land_velocity(self, state: VehicleState) -> np.ndarray:
        if state.landed:
            return np.zeros(3)
        v = self._pos_ctrl(np.array([self._hold_p[0], self._hold_p[1], state.p_ned_m[2]]), state)
        v[2] = self._descent_rate_mps(state)
        return v

    def _rtl_velocity(self, state: VehicleState) -> np.ndarray:
        if state.landed:
            return np.zeros(3)
        if self._rtl_phase == RtlPhase.CLIMB:
            target = np.array([self._hold_p[0], self._hold_p[1], -self._rtl_alt_m])
            if -state.p_ned_m[2] >= self._rtl_alt_m - 0.5:
                self._rtl_phase = RtlPhase.RETURN
            return self._pos_ctrl(target, state)
        if self._rtl_phase == RtlPhase.RETURN:
            target = np.array([0.0, 0.0, -self._rtl_alt_m])
            if math.hypot(state.p_ned_m[0], state.p_ned_m[1]) < RTL_ARRIVE_TOL_M:
                self._rtl_phase = RtlPhase.LAND
                self._hold_p = np.zeros(3)
            return self._pos_ctrl(target, state)
        v = self._pos_ctrl(np.array([0.0, 0.0, state.p_ned_m[2]]), state)
        v[2] = self._descent_rate_mps(state)
        return v

    def _check_landed(self, t_s: float, state: VehicleState) -> None:
        if not self.armed:
            return
        if not state.landed:
            self._landed_since_s = None
            return
        if self._landed_since_s is None:
            self._landed_since_s = t_s
            if self.mode == Mode.LAND or self.mode == Mode.RTL:
                self._disarm("Landed: disarming")
                return
        if self.mode == Mode.GUIDED and self._guided == GuidedSub.TAKEOFF:
            return
        if self.mode == Mode.GUIDED and self._guided != GuidedSub.IDLE:
            self._guided = GuidedSub.IDLE  # touched down in GUIDED (e.g. descending velocity)
        delay = self.params["DISARM_DELAY"]
        if delay > 0 and t_s - self._landed_since_s >= delay:
            self._disarm("Auto-disarm: landed")

    def _check_failsafes(self, t_s: float, state: VehicleState) -> None:
        enable = int(self.params["FS_GCS_ENABLE"])
        if enable == 0 or self._last_gcs_s is None or self.failsafe_gcs:
            return
        if t_s - self._last_gcs_s <= self.params["FS_GCS_TIMEOUT"]:
            return
        if not self.armed:
            return
        self.failsafe_gcs = True
        if state.landed:
            self._disarm("GCS Failsafe: disarming on ground")
            return
        if self.mode == Mode.LAND:
            self._say(SEV_CRITICAL, "GCS Failsafe: already landing")
            return
        action = Mode.RTL if enable in (1, 3, 6) else Mode.LAND
        self._enter_mode(action, t_s, state)
        self._say(SEV_CRITICAL, f"GCS Failsafe: {action.name}")


# ---------------------------------------- sim_vehicle/simulation.py at fa5ad4f


class Simulation:
    """One vehicle. `params` is shared with the autopilot; call `params_changed()` after a set."""

    def __init__(self, params: ParamStore, *, seed: int = 0, yaw_rad: float = 0.0) -> None:
        self.params = params
        ss = np.random.SeedSequence(seed)
        rng_turb, rng_gust, rng_gps = (np.random.default_rng(s) for s in ss.spawn(3))
        self.autopilot = Autopilot(params)
        self.state = VehicleState.on_ground(yaw_rad=yaw_rad)
        self._v_target = np.zeros(2)  # SIM_GUID_SHAPE: shaped target velocity and acceleration
        self._a_target = np.zeros(2)
        self.tick_count = 0
        self.wind = CombinedWind(
            steady=steady_wind_from(params),
            turbulence=DrydenTurbulence(
                sigma_w_mps=params["SIM_WIND_TURB"],
                rng=rng_turb,
                mean_from_deg=params["SIM_WIND_DIR"],
            ),
            gusts=Gusts(
                rate_hz=params["SIM_GUST_RATE"],
                amp_mps=params["SIM_GUST_AMP"],
                duration_s=params["SIM_GUST_DUR"],
                rng=rng_gust,
            ),
            tc_s=params["SIM_WIND_TC"],
        )
        self.gps = GpsSensor(gps_params_from(params), rng_gps)
        self.wind_ned_mps = np.zeros(3)
        self.latest_fix: GpsFix | None = None
        self.new_fixes: list[GpsFix] = []
        self._version = -1
        self.params_changed()

    @property
    def t_us(self) -> int:
        """Sim time since boot, integer microseconds."""
        return self.tick_count * TICK_US

    @property
    def t_s(self) -> float:
        """Sim time since boot, s."""
        return self.t_us * 1e-6

    def params_changed(self) -> None:
        """Rebuild derived parameter objects if the store changed."""
        if self._version == self.params.version:
            return
        self._version = self.params.version
        p = self.params
        self.dyn_params = dynamics_params_from(p)
        self.gps.set_params(gps_params_from(p))
        self.wind.tc_s = p["SIM_WIND_TC"]
        self.wind.set_steady(steady_wind_from(p))
        self.wind.turbulence.sigma_w_mps = p["SIM_WIND_TURB"]
        g = self.wind.gusts
        g.rate_hz, g.amp_mps, g.duration_s = (
            p["SIM_GUST_RATE"],
            p["SIM_GUST_AMP"],
            p["SIM_GUST_DUR"],
        )

    def _shaped(self, v_cmd_ned_mps: np.ndarray, s: VehicleState, motors_on: bool) -> np.ndarray:
        """SIM_GUID_SHAPE = 1: the horizontal command through ArduCopter's shaper; the velocity
        loop is given target + acceleration / Kp, so that Kp (cmd - v) = a_t + Kp (v_t - v)."""
        p = self.params
        if p["SIM_GUID_SHAPE"] < 1 or s.landed or not motors_on:
            self._v_target = s.v_ned_mps[:2].copy()
            self._a_target = np.zeros(2)
            return v_cmd_ned_mps
        self._v_target, self._a_target = shape_horizontal(
            self._v_target,
            self._a_target,
            np.asarray(v_cmd_ned_mps, float)[:2],
            p["WPNAV_ACCEL"] / 100.0,
            p["PSC_JERK_XY"],
            TICK_US * 1e-6,
        )
        out = np.array(v_cmd_ned_mps, dtype=float)
        out[:2] = self._v_target + self._a_target / max(self.dyn_params.velocity_gain_per_s, 1e-6)
        return out

    def tick(self) -> None:
        """Advance one physics step (1/PHYSICS_RATE_HZ s)."""
        self.params_changed()
        t = self.t_s
        s = self.state
        self.wind_ned_mps = self.wind.sample(t, s.p_ned_m, s.v_ned_mps)
        c = self.autopilot.update(t, s)
        v_cmd = self._shaped(c.v_cmd_ned_mps, s, c.motors_on)
        self.state = step(
            s,
            v_cmd,
            self.wind_ned_mps,
            self.dyn_params,
            TICK_US * 1e-6,
            yaw_target_rad=c.yaw_target_rad,
            yaw_rate_cmd_radps=c.yaw_rate_cmd_radps,
            motors_on=c.motors_on,
        )
        self.tick_count += 1
        self.new_fixes = self.gps.poll(self.t_s, self.state)
        if self.new_fixes:
            self.latest_fix = self.new_fixes[-1]
