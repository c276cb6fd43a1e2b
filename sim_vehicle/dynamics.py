"""Point-mass multirotor with an onboard velocity loop, drag relative to the air, ground contact.

Pure: `step(state, v_cmd_ned_mps, wind_ned_mps, params, dt_s)` returns a new state.
Frame: local NED in m with its origin at home; the ground is the plane down = 0.

Horizontal (per unit mass, semi-implicit Euler at dt_s):
    a_cmd = Kp (v_cmd - v) + Ki * integral(v_cmd - v),  |a_cmd| <= g tan(angle_max)
    a     = a_cmd - k_drag (v - wind)
Vertical: a_cmd_z = clip(Kp_z (v_cmd_d - v_d), +-accel_z_max), a_z = a_cmd_z - k_drag (v_d - wind_d).
Steady state without saturation and Ki = 0: v = (Kp v_cmd + k_drag wind) / (Kp + k_drag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

G_MPS2 = 9.80665


def _check_pos(obj: object, name: str, allow_zero: bool = False) -> None:
    v = getattr(obj, name)
    ok = isinstance(v, int | float) and math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        want = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{type(obj).__name__}.{name}={v!r}: expected a finite number {want}")


@dataclass(frozen=True, kw_only=True)
class DynamicsParams:
    """Gains and limits. Defaults match the parameter table (params.py)."""

    velocity_gain_per_s: float = 2.0  # PSC_VELXY_P
    ki_xy_per_s2: float = 0.0  # PSC_VELXY_I
    vertical_velocity_gain_per_s: float = 5.0  # PSC_VELZ_P
    drag_per_s: float = 0.3  # SIM_DRAG_COEF
    angle_max_rad: float = math.radians(45.0)  # ANGLE_MAX
    accel_z_max_mps2: float = 5.0  # SIM_ACCZ_MAX
    v_xy_max_mps: float = 30.0  # SIM_VEL_MAX
    v_up_max_mps: float = 5.0  # WPNAV_SPEED_UP
    v_down_max_mps: float = 3.0  # WPNAV_SPEED_DN
    yaw_rate_max_radps: float = math.radians(90.0)  # SIM_YAWRATE_MAX
    kp_yaw_per_s: float = 2.0

    def __post_init__(self) -> None:
        for name in (
            "ki_xy_per_s2",
            "drag_per_s",
            "velocity_gain_per_s",
            "vertical_velocity_gain_per_s",
        ):
            _check_pos(self, name, allow_zero=True)
        for name in (
            "accel_z_max_mps2",
            "v_xy_max_mps",
            "v_up_max_mps",
            "v_down_max_mps",
            "yaw_rate_max_radps",
            "kp_yaw_per_s",
        ):
            _check_pos(self, name)
        if not 0.0 < self.angle_max_rad < math.radians(85.0):
            raise ValueError(
                f"DynamicsParams.angle_max_rad={self.angle_max_rad!r}: expected in (0, 85 deg)"
            )

    @property
    def accel_xy_max_mps2(self) -> float:
        """Horizontal acceleration limit from the tilt limit, m/s^2: g tan(angle_max)."""
        return G_MPS2 * math.tan(self.angle_max_rad)


def _vec3(obj: object, name: str) -> None:
    v = np.array(getattr(obj, name), dtype=float)  # a private copy, then frozen
    if v.shape != (3,) or not math.isfinite(float(v.sum())):  # NaN/inf make the sum non-finite
        raise ValueError(
            f"{type(obj).__name__}.{name}={getattr(obj, name)!r}: expected 3 finite floats"
        )
    v.setflags(write=False)
    object.__setattr__(obj, name, v)


@dataclass(frozen=True, kw_only=True)
class VehicleState:
    """True vehicle state in local NED (origin home).

    p_ned_m position m; v_ned_mps velocity m/s (over ground); yaw_rad heading in (-pi, pi];
    landed True while resting on the ground; v_err_int_ned_m integral of the horizontal velocity
    error (m, for PSC_VELXY_I); a_cmd_ned_mps2 last commanded acceleration (gives the tilt);
    yaw_rate_radps last yaw rate.
    """

    p_ned_m: np.ndarray
    v_ned_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = 0.0
    landed: bool = True
    v_err_int_ned_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    a_cmd_ned_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rate_radps: float = 0.0

    def __post_init__(self) -> None:
        for name in ("p_ned_m", "v_ned_mps", "v_err_int_ned_m", "a_cmd_ned_mps2"):
            _vec3(self, name)
        for name in ("yaw_rad", "yaw_rate_radps"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"VehicleState.{name}={v!r}: expected a finite float")
        if not isinstance(self.landed, bool):
            raise ValueError(f"VehicleState.landed={self.landed!r}: expected a bool")

    @classmethod
    def on_ground(cls, yaw_rad: float = 0.0) -> VehicleState:
        """Resting at home."""
        return cls(p_ned_m=np.zeros(3), yaw_rad=yaw_rad, landed=True)

    def attitude_rad(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in rad implied by the commanded horizontal acceleration."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        a_n, a_e = float(self.a_cmd_ned_mps2[0]), float(self.a_cmd_ned_mps2[1])
        a_fwd = c * a_n + s * a_e
        a_right = -s * a_n + c * a_e
        pitch = -math.atan2(a_fwd, G_MPS2)
        roll = math.atan2(a_right, G_MPS2)
        return roll, pitch, self.yaw_rad


def wrap_pi(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def clamp_velocity_command(v_cmd_ned_mps: np.ndarray, params: DynamicsParams) -> np.ndarray:
    """Clamp a velocity command to the vehicle's limits (horizontal norm, climb, descent)."""
    v = np.array(v_cmd_ned_mps, dtype=float)
    h = math.hypot(v[0], v[1])
    if h > params.v_xy_max_mps:
        v[:2] *= params.v_xy_max_mps / h
    v[2] = min(max(v[2], -params.v_up_max_mps), params.v_down_max_mps)
    return v


def _floats3(x) -> tuple[float, float, float] | None:
    """A 3-vector as three Python floats (exactly its float64 values); None if not (3,)."""
    v = x if isinstance(x, np.ndarray) and x.dtype == np.float64 else np.asarray(x, dtype=float)
    if v.shape != (3,):
        return None
    a, b, c = v.tolist()
    return a, b, c


def _frozen3(a: float, b: float, c: float, name: str) -> np.ndarray:
    """A read-only float64 3-vector, checked as ``VehicleState`` checks its fields."""
    if not math.isfinite(a + b + c):  # the sum _vec3 checks, in numpy's order
        raise ValueError(f"VehicleState.{name}={[a, b, c]!r}: expected 3 finite floats")
    v = np.array((a, b, c))
    v.setflags(write=False)
    return v


_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
_new_state = object.__new__


def _state(p, v, yaw_rad: float, landed: bool, integ, a_cmd, yaw_rate_radps: float) -> VehicleState:
    """A VehicleState from already checked parts (read-only float64 3-vectors, finite floats):
    what ``VehicleState(...)`` builds, without re-validating and copying every field (its fields
    written straight into the instance, as a frozen dataclass's __init__ does)."""
    s = _new_state(VehicleState)
    s.__dict__.update(
        p_ned_m=p,
        v_ned_mps=v,
        yaw_rad=yaw_rad,
        landed=landed,
        v_err_int_ned_m=integ,
        a_cmd_ned_mps2=a_cmd,
        yaw_rate_radps=yaw_rate_radps,
    )
    return s


def step(
    state: VehicleState,
    v_cmd_ned_mps: np.ndarray,
    wind_ned_mps: np.ndarray,
    params: DynamicsParams,
    dt_s: float,
    *,
    yaw_target_rad: float | None = None,
    yaw_rate_cmd_radps: float | None = None,
    motors_on: bool = True,
) -> VehicleState:
    """Advance the true state by dt_s under a velocity command (NED m/s) and wind (NED m/s).

    yaw_rate_cmd_radps (if given) wins over yaw_target_rad; with neither, yaw holds.
    motors_on False: no thrust (disarmed) - on the ground nothing moves, in the air it falls.
    Lift-off happens only with the motors on and an upward (negative down) command.

    Written on floats, component by component (it runs 100 times per simulated second): the
    same IEEE operations in the same order as the vector form in the module docstring, so the
    same digits (tests/sim_vehicle/test_vehicle_dynamics.py checks it against that form).
    """
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
        raise ValueError(f"step dt_s={dt_s!r}: expected a float in (0, 1] s")
    cmd, wind = _floats3(v_cmd_ned_mps), _floats3(wind_ned_mps)
    if cmd is None or wind is None:
        raise ValueError(
            f"step v_cmd_ned_mps={v_cmd_ned_mps!r}, wind_ned_mps={wind_ned_mps!r}: expected (3,)"
        )
    c0, c1, c2 = cmd
    w0, w1, w2 = wind
    # clamp_velocity_command
    h = math.hypot(c0, c1)
    if h > params.v_xy_max_mps:
        k = params.v_xy_max_mps / h
        c0, c1 = c0 * k, c1 * k
    c2 = min(max(c2, -params.v_up_max_mps), params.v_down_max_mps)

    # Yaw (independent of contact, except that it holds on the ground when disarmed).
    yaw, yaw_rate = state.yaw_rad, 0.0
    if motors_on:
        if yaw_rate_cmd_radps is not None:
            yaw_rate = yaw_rate_cmd_radps
        elif yaw_target_rad is not None:
            yaw_rate = params.kp_yaw_per_s * wrap_pi(yaw_target_rad - state.yaw_rad)
        lim = params.yaw_rate_max_radps
        yaw_rate = min(max(yaw_rate, -lim), lim)
        if state.landed:
            yaw_rate = 0.0
        yaw = wrap_pi(state.yaw_rad + yaw_rate * dt_s)
    if not (isinstance(yaw_rate, int | float) and math.isfinite(yaw_rate) and math.isfinite(yaw)):
        raise ValueError(f"VehicleState.yaw_rate_radps={yaw_rate!r}: expected a finite float")

    if state.landed and not (motors_on and c2 < 0.0):
        return _state(state.p_ned_m, _ZERO3, yaw, True, _ZERO3, _ZERO3, yaw_rate)

    v0, v1, v2 = state.v_ned_mps.tolist()
    kd = params.drag_per_s
    if motors_on:
        i0, i1, i2 = state.v_err_int_ned_m.tolist()
        e0, e1, e2 = c0 - v0, c1 - v1, 0.0
        n0, n1, n2 = i0 + e0 * dt_s, i1 + e1 * dt_s, i2 + e2 * dt_s
        kp, ki = params.velocity_gain_per_s, params.ki_xy_per_s2
        a0, a1, a2 = kp * e0 + ki * n0, kp * e1 + ki * n1, kp * e2 + ki * n2
        a_max = params.accel_xy_max_mps2
        a_h = math.hypot(a0, a1)
        saturated = a_h > a_max
        if saturated:
            k = a_max / a_h
            a0, a1 = a0 * k, a1 * k
        az = params.vertical_velocity_gain_per_s * (c2 - v2)
        a2 = min(max(az, -params.accel_z_max_mps2), params.accel_z_max_mps2)
        acc0, acc1, acc2 = a0 - kd * (v0 - w0), a1 - kd * (v1 - w1), a2 - kd * (v2 - w2)
        if saturated and ki > 0.0:  # anti-windup: do not integrate while saturated
            integ = state.v_err_int_ned_m
        else:
            integ = (n0, n1, n2)
        a_cmd = (a0, a1, a2)
    else:
        acc0, acc1, acc2 = 0.0 - kd * (v0 - w0), 0.0 - kd * (v1 - w1), G_MPS2 - kd * (v2 - w2)
        integ = a_cmd = _ZERO3

    vn0, vn1, vn2 = v0 + acc0 * dt_s, v1 + acc1 * dt_s, v2 + acc2 * dt_s
    p0, p1, p2 = state.p_ned_m.tolist()
    pn0, pn1, pn2 = p0 + vn0 * dt_s, p1 + vn1 * dt_s, p2 + vn2 * dt_s
    if pn2 >= 0.0 and vn2 >= 0.0:
        p_new = _frozen3(pn0, pn1, 0.0, "p_ned_m")
        return _state(p_new, _ZERO3, yaw, True, _ZERO3, _ZERO3, yaw_rate)
    return _state(
        _frozen3(pn0, pn1, pn2, "p_ned_m"),
        _frozen3(vn0, vn1, vn2, "v_ned_mps"),
        yaw,
        False,
        integ if isinstance(integ, np.ndarray) else _frozen3(*integ, "v_err_int_ned_m"),
        a_cmd if isinstance(a_cmd, np.ndarray) else _frozen3(*a_cmd, "a_cmd_ned_mps2"),
        yaw_rate,
    )


def step_reference(
    state: VehicleState,
    v_cmd_ned_mps: np.ndarray,
    wind_ned_mps: np.ndarray,
    params: DynamicsParams,
    dt_s: float,
    *,
    yaw_target_rad: float | None = None,
    yaw_rate_cmd_radps: float | None = None,
    motors_on: bool = True,
) -> VehicleState:
    """``step`` in its vector form (numpy arrays, every state validated): the specification the
    float form is tested against, digit for digit."""
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
        raise ValueError(f"step dt_s={dt_s!r}: expected a float in (0, 1] s")
    v_cmd = clamp_velocity_command(v_cmd_ned_mps, params)
    wind = np.asarray(wind_ned_mps, dtype=float)
    if v_cmd.shape != (3,) or wind.shape != (3,):
        raise ValueError(
            f"step v_cmd_ned_mps={v_cmd_ned_mps!r}, wind_ned_mps={wind_ned_mps!r}: expected (3,)"
        )

    # Yaw (independent of contact, except that it holds on the ground when disarmed).
    yaw, yaw_rate = state.yaw_rad, 0.0
    if motors_on:
        if yaw_rate_cmd_radps is not None:
            yaw_rate = yaw_rate_cmd_radps
        elif yaw_target_rad is not None:
            yaw_rate = params.kp_yaw_per_s * wrap_pi(yaw_target_rad - state.yaw_rad)
        lim = params.yaw_rate_max_radps
        yaw_rate = min(max(yaw_rate, -lim), lim)
        if state.landed:
            yaw_rate = 0.0
        yaw = wrap_pi(state.yaw_rad + yaw_rate * dt_s)

    zero = np.zeros(3)
    if state.landed and not (motors_on and v_cmd[2] < 0.0):
        return VehicleState(
            p_ned_m=state.p_ned_m, yaw_rad=yaw, landed=True, yaw_rate_radps=yaw_rate
        )

    v = state.v_ned_mps
    integ = state.v_err_int_ned_m
    if motors_on:
        err = v_cmd - v
        err[2] = 0.0
        integ = integ + err * dt_s
        a_cmd = params.velocity_gain_per_s * err + params.ki_xy_per_s2 * integ
        a_max = params.accel_xy_max_mps2
        a_h = math.hypot(a_cmd[0], a_cmd[1])
        if a_h > a_max:
            a_cmd[:2] *= a_max / a_h
            if params.ki_xy_per_s2 > 0.0:  # anti-windup: do not integrate while saturated
                integ = state.v_err_int_ned_m
        az = params.vertical_velocity_gain_per_s * (v_cmd[2] - v[2])
        a_cmd[2] = min(max(az, -params.accel_z_max_mps2), params.accel_z_max_mps2)
        a = a_cmd - params.drag_per_s * (v - wind)
    else:
        a_cmd = zero
        integ = zero
        a = np.array([0.0, 0.0, G_MPS2]) - params.drag_per_s * (v - wind)

    v_new = v + a * dt_s
    p_new = state.p_ned_m + v_new * dt_s
    if p_new[2] >= 0.0 and v_new[2] >= 0.0:
        p_new = np.array([p_new[0], p_new[1], 0.0])
        return VehicleState(p_ned_m=p_new, yaw_rad=yaw, landed=True, yaw_rate_radps=yaw_rate)
    return VehicleState(
        p_ned_m=p_new,
        v_ned_mps=v_new,
        yaw_rad=yaw,
        landed=False,
        v_err_int_ned_m=integ,
        a_cmd_ned_mps2=a_cmd,
        yaw_rate_radps=yaw_rate,
    )


def steady_velocity_ned_mps(
    v_cmd_ned_mps: np.ndarray, wind_ned_mps: np.ndarray, params: DynamicsParams
) -> np.ndarray:
    """Closed-form steady horizontal velocity without saturation and Ki = 0 (vertical: own gain)."""
    vc = clamp_velocity_command(v_cmd_ned_mps, params)
    w = np.asarray(wind_ned_mps, dtype=float)
    k = params.drag_per_s
    out = (params.velocity_gain_per_s * vc + k * w) / (params.velocity_gain_per_s + k)
    g_z = params.vertical_velocity_gain_per_s
    out[2] = (g_z * vc[2] + k * w[2]) / (g_z + k)
    return out
