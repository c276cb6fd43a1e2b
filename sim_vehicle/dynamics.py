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


def _frozen3(a: float, b: float, c: float) -> np.ndarray:
    """A read-only float64 3-vector."""
    v = np.array((a, b, c))
    v.setflags(write=False)
    return v


_new_state = object.__new__

# A state as one flat tuple of 15 Python floats / bools, the physics tick's own form (no arrays):
# (p_n, p_e, p_d, v_n, v_e, v_d, yaw, landed, int_n, int_e, int_d, acmd_n, acmd_e, acmd_d, yaw_rate)
StateFloats = tuple


def state_floats(state: VehicleState) -> StateFloats:
    """A VehicleState as the flat tuple ``step_floats`` works on (exactly its float64 values)."""
    p0, p1, p2 = state.p_ned_m.tolist()
    v0, v1, v2 = state.v_ned_mps.tolist()
    i0, i1, i2 = state.v_err_int_ned_m.tolist()
    a0, a1, a2 = state.a_cmd_ned_mps2.tolist()
    return (p0, p1, p2, v0, v1, v2, state.yaw_rad, state.landed,
            i0, i1, i2, a0, a1, a2, state.yaw_rate_radps)  # fmt: skip


def state_from_floats(s: StateFloats) -> VehicleState:
    """The VehicleState of a flat tuple: its fields read-only float64 arrays, as
    ``VehicleState(...)`` builds them, without re-validating (``step_floats`` checked them)."""
    p0, p1, p2, v0, v1, v2, yaw, landed, i0, i1, i2, a0, a1, a2, yaw_rate = s
    out = _new_state(VehicleState)
    out.__dict__.update(
        p_ned_m=_frozen3(p0, p1, p2),
        v_ned_mps=_frozen3(v0, v1, v2),
        yaw_rad=yaw,
        landed=landed,
        v_err_int_ned_m=_frozen3(i0, i1, i2),
        a_cmd_ned_mps2=_frozen3(a0, a1, a2),
        yaw_rate_radps=yaw_rate,
    )
    return out


def _check_finite3(a: float, b: float, c: float, name: str) -> None:
    if not math.isfinite(a + b + c):  # the sum VehicleState checks, in numpy's order
        raise ValueError(f"VehicleState.{name}={[a, b, c]!r}: expected 3 finite floats")


def _gains(params: DynamicsParams) -> tuple[float, ...]:
    """The parameters ``step_floats`` reads, computed once per (frozen) DynamicsParams."""
    g = params.__dict__.get("_step_gains")
    if g is None:
        g = (
            params.v_xy_max_mps,
            params.v_up_max_mps,
            params.v_down_max_mps,
            params.kp_yaw_per_s,
            params.yaw_rate_max_radps,
            params.drag_per_s,
            params.velocity_gain_per_s,
            params.ki_xy_per_s2,
            params.accel_xy_max_mps2,
            params.vertical_velocity_gain_per_s,
            params.accel_z_max_mps2,
        )
        params.__dict__["_step_gains"] = g  # a cache beside the frozen fields, not a field
    return g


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

    ``step_floats`` on the state's floats (tests/sim_vehicle/test_vehicle_float_paths.py checks
    it against the vector form ``step_reference``, digit for digit).
    """
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
        raise ValueError(f"step dt_s={dt_s!r}: expected a float in (0, 1] s")
    cmd, wind = _floats3(v_cmd_ned_mps), _floats3(wind_ned_mps)
    if cmd is None or wind is None:
        raise ValueError(
            f"step v_cmd_ned_mps={v_cmd_ned_mps!r}, wind_ned_mps={wind_ned_mps!r}: expected (3,)"
        )
    s = step_floats(
        state_floats(state), cmd, wind, params, dt_s, yaw_target_rad, yaw_rate_cmd_radps, motors_on
    )
    return state_from_floats(s)


def step_floats(
    s: StateFloats,
    cmd: tuple[float, float, float],
    wind: tuple[float, float, float],
    params: DynamicsParams,
    dt_s: float,
    yaw_target_rad: float | None,
    yaw_rate_cmd_radps: float | None,
    motors_on: bool,
) -> StateFloats:
    """``step`` on a flat state tuple, a command and a wind of three floats each (dt_s already
    checked): the simulation's tick calls it directly.

    Written component by component (it runs 100 times per simulated second): the same IEEE
    operations in the same order as the vector form in the module docstring, so the same digits.
    A landed state's velocity, integral and commanded acceleration are zeros.
    """
    p0, p1, p2, v0, v1, v2, yaw0, landed, i0, i1, i2, _, _, _, _ = s
    c0, c1, c2 = cmd
    w0, w1, w2 = wind
    v_xy_max, v_up, v_down, kp_yaw, yaw_lim, kd, kp, ki, a_max, kz, az_max = _gains(params)
    # clamp_velocity_command
    h = math.hypot(c0, c1)
    if h > v_xy_max:
        k = v_xy_max / h
        c0, c1 = c0 * k, c1 * k
    c2 = min(max(c2, -v_up), v_down)

    # Yaw (independent of contact, except that it holds on the ground when disarmed).
    yaw, yaw_rate = yaw0, 0.0
    if motors_on:
        if yaw_rate_cmd_radps is not None:
            yaw_rate = yaw_rate_cmd_radps
        elif yaw_target_rad is not None:
            yaw_rate = kp_yaw * wrap_pi(yaw_target_rad - yaw0)
        yaw_rate = min(max(yaw_rate, -yaw_lim), yaw_lim)
        if landed:
            yaw_rate = 0.0
        yaw = wrap_pi(yaw0 + yaw_rate * dt_s)
        if not (
            isinstance(yaw_rate, int | float) and math.isfinite(yaw_rate) and math.isfinite(yaw)
        ):
            raise ValueError(f"VehicleState.yaw_rate_radps={yaw_rate!r}: expected a finite float")

    if landed and not (motors_on and c2 < 0.0):
        return (p0, p1, p2, 0.0, 0.0, 0.0, yaw, True, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rate)

    if motors_on:
        e0, e1, e2 = c0 - v0, c1 - v1, 0.0
        n0, n1, n2 = i0 + e0 * dt_s, i1 + e1 * dt_s, i2 + e2 * dt_s
        a0, a1, a2 = kp * e0 + ki * n0, kp * e1 + ki * n1, kp * e2 + ki * n2
        a_h = math.hypot(a0, a1)
        saturated = a_h > a_max
        if saturated:
            k = a_max / a_h
            a0, a1 = a0 * k, a1 * k
        az = kz * (c2 - v2)
        a2 = min(max(az, -az_max), az_max)
        acc0, acc1, acc2 = a0 - kd * (v0 - w0), a1 - kd * (v1 - w1), a2 - kd * (v2 - w2)
        if not (saturated and ki > 0.0):  # anti-windup: do not integrate while saturated
            i0, i1, i2 = n0, n1, n2
    else:
        acc0, acc1, acc2 = 0.0 - kd * (v0 - w0), 0.0 - kd * (v1 - w1), G_MPS2 - kd * (v2 - w2)
        i0 = i1 = i2 = a0 = a1 = a2 = 0.0

    vn0, vn1, vn2 = v0 + acc0 * dt_s, v1 + acc1 * dt_s, v2 + acc2 * dt_s
    pn0, pn1, pn2 = p0 + vn0 * dt_s, p1 + vn1 * dt_s, p2 + vn2 * dt_s
    isfinite = math.isfinite
    if pn2 >= 0.0 and vn2 >= 0.0:
        if not isfinite(pn0 + pn1 + 0.0):
            _check_finite3(pn0, pn1, 0.0, "p_ned_m")
        return (pn0, pn1, 0.0, 0.0, 0.0, 0.0, yaw, True, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rate)
    if not (
        isfinite(pn0 + pn1 + pn2)
        and isfinite(vn0 + vn1 + vn2)
        and isfinite(i0 + i1 + i2)
        and isfinite(a0 + a1 + a2)
    ):  # one line naming the first field that is not, as VehicleState would
        _check_finite3(pn0, pn1, pn2, "p_ned_m")
        _check_finite3(vn0, vn1, vn2, "v_ned_mps")
        _check_finite3(i0, i1, i2, "v_err_int_ned_m")
        _check_finite3(a0, a1, a2, "a_cmd_ned_mps2")
    return (pn0, pn1, pn2, vn0, vn1, vn2, yaw, False, i0, i1, i2, a0, a1, a2, yaw_rate)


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
