"""ArduCopter's GUIDED horizontal velocity response, identified on ArduPilot SITL (docs/vehicle.md).

What ArduPilot does with a GUIDED velocity setpoint (ArduCopter/mode_guided.cpp hands it to
AC_PosControl::input_vel_accel_xy, libraries/AC_AttitudeControl/AC_PosControl.cpp, which shapes
it with shape_vel_accel_xy in libraries/AP_Math/control.cpp): a *target* velocity v_t is moved
towards the command u with an acceleration a_t from a square-root controller of gain
KPa = PSC_JERK_XY / WPNAV_ACCEL (linear for small errors, sqrt(2 j |err|) beyond), limited to
WPNAV_ACCEL, and a_t itself changes at most at PSC_JERK_XY. The position/velocity PID then makes
the vehicle follow the target; its integrator removes the drag and wind offset, so in steady state
v = u (measured: no drift), up to the frame's top speed at ANGLE_MAX.

Two models of that, both per horizontal axis pair [north, east], SI units:
* ``ArduCopterResponse`` (nonlinear, for tests and surrogate flights): the shaper above, the
  target limited to top_speed + windup (the target runs ahead of a vehicle held at its tilt limit),
  the vehicle following the (speed-limited) target with a first-order lag lag_s after a delay
  delay_s. lag_s, delay_s and windup were fitted on the SITL step tests
  (tools/arducopter_steps.py, tests/data/arducopter/); accel, jerk and top speed are the vehicle's.
* The linear model for the MPC (``mpc_overrides``): the shaper's linear regime is the first-order
  loop dv/dt = KPa (u - v) without drag - the existing "lag" prediction model with gain KPa and
  drag 0 - and the demand bound |KPa (u - v)| <= WPNAV_ACCEL (the MPC's acceleration rows) is
  exactly the condition for the shaper to stay linear. The 0.06 s lag and the 0.10 s delay are
  not in it (docs/vehicle.md gives the error that leaves).

Pure functions and frozen dataclasses; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Fitted by tools/fit_arducopter.py on tests/data/arducopter/{stock,accel500_angle4500}.csv
# (lag and delay on the 2 and 10 m/s steps, wind-up on the 30 m/s ones); written to
# tests/data/arducopter/fit.json; held-out error in docs/vehicle.md.
FITTED_LAG_S = 0.061
FITTED_DELAY_S = 0.104
FITTED_WINDUP_MPS = 4.5


def sqrt_shaped(error: float, gain_per_s: float, second_order_limit: float, dt_s: float) -> float:
    """The square-root controller: ``gain * error`` near zero, ``sqrt(2 lim (|e| - lim/(2 gain^2)))``
    beyond ``|e| > lim / gain^2``, never more than ``|e| / dt`` (no overshoot in one step)."""
    linear = second_order_limit / gain_per_s**2
    if error > linear:
        out = math.sqrt(2.0 * second_order_limit * (error - 0.5 * linear))
    elif error < -linear:
        out = -math.sqrt(2.0 * second_order_limit * (-error - 0.5 * linear))
    else:
        out = error * gain_per_s
    cap = abs(error) / dt_s
    return min(max(out, -cap), cap)


def _limit(x: np.ndarray, radius: float) -> np.ndarray:
    n = float(math.hypot(x[0], x[1]))
    return x * (radius / n) if n > radius else x


def shape_step(
    v_target: np.ndarray,
    a_target: np.ndarray,
    u: np.ndarray,
    accel_max: float,
    jerk_max: float,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of the jerk- and acceleration-limited velocity shaper (2-vectors, SI).

    Returns the new (target velocity, target acceleration)."""
    err = np.asarray(u, float) - v_target
    n = float(math.hypot(err[0], err[1]))
    a_des = np.zeros(2)
    if n > 0.0:
        a_des = err * (sqrt_shaped(n, jerk_max / accel_max, jerk_max, dt_s) / n)
    a_des = _limit(a_des, accel_max)
    a_new = a_target + _limit(a_des - a_target, jerk_max * dt_s)
    return v_target + a_new * dt_s, a_new


@dataclass(frozen=True, kw_only=True)
class ArduCopterResponse:
    """The nonlinear identified response (module docstring). Units: m/s^2, m/s^3, m/s, s."""

    accel_max_mps2: float = 2.5  # WPNAV_ACCEL / 100
    jerk_max_mps3: float = 5.0  # PSC_JERK_XY
    top_speed_mps: float = 10.3  # drag at ANGLE_MAX (stock 3000 cdeg); 15.2 at 4500
    lag_s: float = FITTED_LAG_S
    delay_s: float = FITTED_DELAY_S
    windup_mps: float = FITTED_WINDUP_MPS
    step_s: float = 0.02

    def __post_init__(self) -> None:
        for name in ("accel_max_mps2", "jerk_max_mps3", "top_speed_mps", "lag_s", "step_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"ArduCopterResponse.{name}={v!r}: expected a finite number > 0")
        for name in ("delay_s", "windup_mps"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"ArduCopterResponse.{name}={v!r}: expected a finite number >= 0")

    @property
    def gain_per_s(self) -> float:
        """KPa = jerk / accel: the shaper's (and the linear model's) velocity gain, 1/s."""
        return self.jerk_max_mps3 / self.accel_max_mps2

    def simulate(self, t_s: np.ndarray, u_ne_mps: np.ndarray, v0_ne_mps) -> np.ndarray:
        """Ground velocity (len(t), 2) for commands u (len(t), 2) held from each sample to the
        next (zero-order hold), starting at rest relative to v0 (target = v0, no acceleration)."""
        t = np.asarray(t_s, float)
        u = np.asarray(u_ne_mps, float).reshape(len(t), 2)
        plant = ArduCopterPlant(self, v0_ne_mps)
        out = np.empty((len(t), 2))
        out[0] = plant.v
        for i in range(1, len(t)):
            plant.advance(u[i - 1], float(t[i] - t[i - 1]))
            out[i] = plant.v
        return out


class ArduCopterPlant:
    """``ArduCopterResponse`` as a stateful surrogate vehicle: ``advance(u, dt)`` moves the
    position ``p`` and ground velocity ``v`` (2,) under the command u held for dt (any dt: it
    runs whole internal steps of ``step_s`` and carries the remainder)."""

    def __init__(self, response: ArduCopterResponse, v0_ne_mps=(0.0, 0.0), p0_ne_m=(0.0, 0.0)):
        self.r = response
        self.p = np.array(p0_ne_m, float)
        self.v = np.array(v0_ne_mps, float)
        self._vt = self.v.copy()
        self._at = np.zeros(2)
        n_delay = int(round(response.delay_s / response.step_s))
        self._queue = [self.v.copy() for _ in range(n_delay)]  # commands in transit
        self._carry_s = 0.0

    def advance(self, u_ne_mps, dt_s: float) -> None:
        r, h = self.r, self.r.step_s
        lim = r.top_speed_mps + r.windup_mps
        self._carry_s += dt_s
        while self._carry_s >= h - 1e-12:
            self._carry_s -= h
            self._queue.append(np.asarray(u_ne_mps, float))
            u = self._queue.pop(0)
            self._vt, self._at = shape_step(
                self._vt, self._at, u, r.accel_max_mps2, r.jerk_max_mps3, h
            )
            sp = float(math.hypot(self._vt[0], self._vt[1]))
            if sp > lim:  # the target stops running ahead: no acceleration along it
                self._vt = self._vt * (lim / sp)
                along = float(self._at @ self._vt)
                if along > 0.0:
                    self._at = self._at - self._vt * (along / float(self._vt @ self._vt))
            self.v = self.v + (_limit(self._vt, r.top_speed_mps) - self.v) * (h / r.lag_s)
            self.p = self.p + self.v * h


def mpc_overrides(accel_max_mps2: float, jerk_max_mps3: float) -> dict[str, float | str]:
    """MpcConfig fields for control.model = "arducopter": the "lag" prediction model with the
    shaper's gain KPa = jerk / accel, no drag (ArduCopter's integrator cancels it), and the
    demand bound at the shaper's acceleration limit (its linear regime)."""
    if not (math.isfinite(accel_max_mps2) and accel_max_mps2 > 0):
        raise ValueError(f"accel_max_mps2={accel_max_mps2!r}: expected a finite number > 0")
    if not (math.isfinite(jerk_max_mps3) and jerk_max_mps3 > 0):
        raise ValueError(f"jerk_max_mps3={jerk_max_mps3!r}: expected a finite number > 0")
    return {
        "model": "lag",
        "velocity_gain_per_s": jerk_max_mps3 / accel_max_mps2,
        "drag_per_s": 0.0,
        "demand_max_mps2": accel_max_mps2,
    }
