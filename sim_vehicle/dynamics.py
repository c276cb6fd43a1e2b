"""Point-mass multirotor with an onboard velocity loop, drag relative to the air, ground contact.

Pure: `step(state, v_cmd_ned_mps, wind_ned_mps, params, dt_s)` returns a new state.
Frame: local NED in m with its origin at home; the ground is the plane down = 0.

Horizontal (per unit mass, semi-implicit Euler at dt_s):
    a_cmd = Kp (v_cmd - v) + Ki * integral(v_cmd - v),  |a_cmd| <= g tan(angle_max)
      (scaled, integrator frozen while saturated; or, with arducopter_accel_limit, ArduCopter's
      limit_accel_xy and AC_PID_2D integrator: see `limit_accel_xy`)
    a     = a_cmd - k_drag (v - wind) - k_quad R(yaw) [|b_x| b_x, |b_y| b_y]
with b = R(yaw)^T (v - wind) the air-relative velocity in the heading's axes: the quadratic term
(SIM_DRAG_QUAD, 0 by default) is ArduPilot SITL's frame drag per body axis (see `frame_drag`).
Vertical: a_cmd_z = clip(Kp_z (v_cmd_d - v_d), +-accel_z_max), a_z = a_cmd_z - k_drag (v_d - wind_d).
Steady state without saturation and Ki = 0: v = (Kp v_cmd + k_drag wind) / (Kp + k_drag).

Vectors are 3-tuples of floats (`Vec3`): the step runs 100 times per simulated second, and tuple
arithmetic on three components is several times cheaper than numpy's on 3-element arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

G_MPS2 = 9.80665

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


def _check_pos(obj: object, name: str, allow_zero: bool = False) -> None:
    v = getattr(obj, name)
    ok = isinstance(v, int | float) and math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        want = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{type(obj).__name__}.{name}={v!r}: expected a finite number {want}")


@dataclass(frozen=True, kw_only=True, slots=True)
class DynamicsParams:
    """Gains and limits. Defaults match the parameter table (params.py)."""

    velocity_gain_per_s: float = 2.0  # PSC_VELXY_P
    ki_xy_per_s2: float = 0.0  # PSC_VELXY_I
    vertical_velocity_gain_per_s: float = 5.0  # PSC_VELZ_P
    drag_per_s: float = 0.3  # SIM_DRAG_COEF
    drag_quad_per_m: float = 0.0  # SIM_DRAG_QUAD: quadratic drag per body axis, horizontal
    arducopter_accel_limit: bool = False  # SIM_PSC_AC: ArduCopter's cross-track-first limit
    angle_max_rad: float = math.radians(45.0)  # ANGLE_MAX
    accel_z_max_mps2: float = 5.0  # SIM_ACCZ_MAX
    v_xy_max_mps: float = 30.0  # SIM_VEL_MAX
    v_up_max_mps: float = 5.0  # WPNAV_SPEED_UP
    v_down_max_mps: float = 3.0  # WPNAV_SPEED_DN
    yaw_rate_max_radps: float = math.radians(90.0)  # SIM_YAWRATE_MAX
    kp_yaw_per_s: float = 2.0
    accel_xy_max_mps2: float = field(init=False)  # g tan(angle_max): from the tilt limit

    def __post_init__(self) -> None:
        for name in (
            "ki_xy_per_s2",
            "drag_per_s",
            "drag_quad_per_m",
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
        object.__setattr__(self, "accel_xy_max_mps2", G_MPS2 * math.tan(self.angle_max_rad))


def vec3(x, name: str = "vector") -> Vec3:
    """Three finite floats from any 3-sequence (a tuple, a list, a numpy array); ValueError if not."""
    try:
        a, b, c = (float(v) for v in x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={x!r}: expected 3 finite floats") from None
    if not math.isfinite(a + b + c):
        raise ValueError(f"{name}={x!r}: expected 3 finite floats")
    return a, b, c


class VehicleState(NamedTuple):
    """True vehicle state in local NED (origin home).

    p_ned_m position m; v_ned_mps velocity m/s (over ground); yaw_rad heading in (-pi, pi];
    landed True while resting on the ground; v_err_int_ned_m integral of the horizontal velocity
    error (m, for PSC_VELXY_I); a_cmd_ned_mps2 last commanded acceleration (gives the tilt);
    yaw_rate_radps last yaw rate. Build one from other sequences with `checked`.
    """

    p_ned_m: Vec3
    v_ned_mps: Vec3 = ZERO3
    yaw_rad: float = 0.0
    landed: bool = True
    v_err_int_ned_m: Vec3 = ZERO3
    a_cmd_ned_mps2: Vec3 = ZERO3
    yaw_rate_radps: float = 0.0

    @classmethod
    def on_ground(cls, yaw_rad: float = 0.0) -> VehicleState:
        """Resting at home."""
        return cls(p_ned_m=ZERO3, yaw_rad=yaw_rad, landed=True)

    def checked(self) -> VehicleState:
        """This state with every vector as three floats and every number checked finite."""
        vectors = {
            name: vec3(getattr(self, name), f"VehicleState.{name}")
            for name in ("p_ned_m", "v_ned_mps", "v_err_int_ned_m", "a_cmd_ned_mps2")
        }
        for name in ("yaw_rad", "yaw_rate_radps"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"VehicleState.{name}={v!r}: expected a finite float")
        if not isinstance(self.landed, bool):
            raise ValueError(f"VehicleState.landed={self.landed!r}: expected a bool")
        yaw, yaw_rate = float(self.yaw_rad), float(self.yaw_rate_radps)
        return self._replace(yaw_rad=yaw, yaw_rate_radps=yaw_rate, **vectors)

    def attitude_rad(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in rad implied by the commanded horizontal acceleration."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        a_n, a_e, _ = self.a_cmd_ned_mps2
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


def clamp_velocity_command(v_cmd_ned_mps: Vec3, params: DynamicsParams) -> Vec3:
    """Clamp a velocity command to the vehicle's limits (horizontal norm, climb, descent)."""
    c0, c1, c2 = v_cmd_ned_mps
    h = math.hypot(c0, c1)
    if h > params.v_xy_max_mps:
        k = params.v_xy_max_mps / h
        c0, c1 = c0 * k, c1 * k
    return c0, c1, min(max(c2, -params.v_up_max_mps), params.v_down_max_mps)


def limit_accel_xy(
    dir_n: float, dir_e: float, a_n: float, a_e: float, a_max: float
) -> tuple[float, float]:
    """An acceleration (north, east) longer than a_max limited as ArduCopter limits its target
    (limit_accel_xy, libraries/AP_Math/control.cpp): the part across the direction of travel
    (dir_n, dir_e: the velocity target) is kept first, the rest along it fills what is left; with
    no direction, the vector is scaled."""
    d = math.hypot(dir_n, dir_e)
    if d == 0.0:
        k = a_max / math.hypot(a_n, a_e)
        return a_n * k, a_e * k
    un, ue = dir_n / d, dir_e / d
    along = un * a_n + ue * a_e
    xn, xe = a_n - un * along, a_e - ue * along
    x = math.hypot(xn, xe)
    if x >= a_max:
        return xn * a_max / x, xe * a_max / x
    room = math.sqrt(max(a_max * a_max - x * x, 0.0))
    along = min(max(along, -room), room)
    return xn + un * along, xe + ue * along


def quad_drag_ne(
    air_n_mps: float, air_e_mps: float, yaw_rad: float, k_quad_per_m: float
) -> tuple[float, float]:
    """The quadratic drag per unit mass (north, east; m/s^2, opposing the air-relative velocity),
    k |b| b on each horizontal body axis of the heading yaw_rad, as ArduPilot SITL's
    Frame::calculate_forces applies areaCd/2 rho v^2 per body axis (libraries/SITL/SIM_Frame.cpp).
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    bx, by = c * air_n_mps + s * air_e_mps, -s * air_n_mps + c * air_e_mps
    qx, qy = k_quad_per_m * abs(bx) * bx, k_quad_per_m * abs(by) * by
    return c * qx - s * qy, s * qx + c * qy


def step(
    state: VehicleState,
    v_cmd_ned_mps: Vec3,
    wind_ned_mps: Vec3,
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
    Any 3-sequences are accepted and checked; `advance` is the same step on checked inputs.
    """
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
        raise ValueError(f"step dt_s={dt_s!r}: expected a float in (0, 1] s")
    try:
        cmd, wind = vec3(v_cmd_ned_mps, "v_cmd_ned_mps"), vec3(wind_ned_mps, "wind_ned_mps")
    except ValueError:
        raise ValueError(
            f"step v_cmd_ned_mps={v_cmd_ned_mps!r}, wind_ned_mps={wind_ned_mps!r}: "
            "expected (3,) finite"
        ) from None
    return advance(
        state.checked(), cmd, wind, params, dt_s, yaw_target_rad, yaw_rate_cmd_radps, motors_on
    )


def _check_finite3(x: Vec3, name: str) -> None:
    if not math.isfinite(x[0] + x[1] + x[2]):
        raise ValueError(f"VehicleState.{name}={list(x)!r}: expected 3 finite floats")


def advance(
    state: VehicleState,
    v_cmd_ned_mps: Vec3,
    wind_ned_mps: Vec3,
    params: DynamicsParams,
    dt_s: float,
    yaw_target_rad: float | None,
    yaw_rate_cmd_radps: float | None,
    motors_on: bool,
) -> VehicleState:
    """`step` on a state of float tuples, a command and a wind of three floats and a checked dt_s:
    the simulation's tick. A landed state's velocity, integral and commanded acceleration are
    zeros. ValueError if the new state is not finite."""
    (p0, p1, p2), (v0, v1, v2), yaw0, landed, (i0, i1, i2), _, _ = state
    c0, c1, c2 = clamp_velocity_command(v_cmd_ned_mps, params)
    w0, w1, w2 = wind_ned_mps

    # Yaw (independent of contact, except that it holds on the ground when disarmed).
    yaw, yaw_rate = yaw0, 0.0
    if motors_on:
        if yaw_rate_cmd_radps is not None:
            yaw_rate = yaw_rate_cmd_radps
        elif yaw_target_rad is not None:
            yaw_rate = params.kp_yaw_per_s * wrap_pi(yaw_target_rad - yaw0)
        lim = params.yaw_rate_max_radps
        yaw_rate = min(max(yaw_rate, -lim), lim)
        if landed:
            yaw_rate = 0.0
        yaw = wrap_pi(yaw0 + yaw_rate * dt_s)
        if not (math.isfinite(yaw_rate) and math.isfinite(yaw)):
            raise ValueError(f"VehicleState.yaw_rate_radps={yaw_rate!r}: expected a finite float")

    if landed and not (motors_on and c2 < 0.0):
        return VehicleState((p0, p1, p2), ZERO3, yaw, True, ZERO3, ZERO3, yaw_rate)

    kd = params.drag_per_s
    if motors_on:
        kp, ki = params.velocity_gain_per_s, params.ki_xy_per_s2
        e0, e1 = c0 - v0, c1 - v1
        n0, n1 = i0 + e0 * dt_s, i1 + e1 * dt_s
        a0, a1 = kp * e0 + ki * n0, kp * e1 + ki * n1
        a_h = math.hypot(a0, a1)
        a_max = params.accel_xy_max_mps2
        saturated = a_h > a_max
        if params.arducopter_accel_limit:
            u0, u1 = a0, a1  # the unlimited demand: ArduCopter's _limit_vector
            if saturated:
                a0, a1 = limit_accel_xy(c0, c1, a0, a1, a_max)
                if e0 * u0 + e1 * u1 > 0.0:  # AC_PID_2D::update_i: no growth into the limit
                    r_old, r_new = math.hypot(i0, i1), math.hypot(n0, n1)
                    if r_new > r_old:
                        n0, n1 = n0 * r_old / r_new, n1 * r_old / r_new
            i0, i1 = n0, n1
        elif saturated:
            k = a_max / a_h
            a0, a1 = a0 * k, a1 * k
        az_max = params.accel_z_max_mps2
        a2 = min(max(params.vertical_velocity_gain_per_s * (c2 - v2), -az_max), az_max)
        acc0, acc1, acc2 = a0 - kd * (v0 - w0), a1 - kd * (v1 - w1), a2 - kd * (v2 - w2)
        if not params.arducopter_accel_limit and not (saturated and ki > 0.0):
            i0, i1 = n0, n1  # anti-windup: do not integrate while saturated
    else:
        acc0, acc1, acc2 = 0.0 - kd * (v0 - w0), 0.0 - kd * (v1 - w1), G_MPS2 - kd * (v2 - w2)
        i0 = i1 = i2 = a0 = a1 = a2 = 0.0
    if params.drag_quad_per_m > 0.0:  # the frame's drag (0 by default: that path is unchanged)
        q0, q1 = quad_drag_ne(v0 - w0, v1 - w1, yaw0, params.drag_quad_per_m)
        acc0, acc1 = acc0 - q0, acc1 - q1

    v = (v0 + acc0 * dt_s, v1 + acc1 * dt_s, v2 + acc2 * dt_s)
    p = (p0 + v[0] * dt_s, p1 + v[1] * dt_s, p2 + v[2] * dt_s)
    if p[2] >= 0.0 and v[2] >= 0.0:  # touch-down
        p = (p[0], p[1], 0.0)
        _check_finite3(p, "p_ned_m")
        return VehicleState(p, ZERO3, yaw, True, ZERO3, ZERO3, yaw_rate)
    integral, a_cmd = (i0, i1, i2), (a0, a1, a2)
    if not math.isfinite(sum(p) + sum(v) + sum(integral) + sum(a_cmd)):
        named = {"p_ned_m": p, "v_ned_mps": v, "v_err_int_ned_m": integral, "a_cmd_ned_mps2": a_cmd}
        for name, x in named.items():
            _check_finite3(x, name)
    return VehicleState(p, v, yaw, False, integral, a_cmd, yaw_rate)
