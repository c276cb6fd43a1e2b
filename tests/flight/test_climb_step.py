"""The take-off wait's coarse steps end it on the step control-period steps end it on."""

from types import SimpleNamespace

import numpy as np
import pytest

from groundstation.flight.autopilots.base import CLIMB_STEP_S, climb_step_s


def _climb(t_s: float, v_max_mps: float, accel_mps2: float = 2.5, top_m: float = 100.0):
    """Height and climb rate of a climb from rest at t = 0 that accelerates, cruises and brakes
    to a stop at ``top_m`` (a trapezoidal speed profile)."""
    t_acc = v_max_mps / accel_mps2
    d_acc = 0.5 * accel_mps2 * t_acc**2
    t_cruise = (top_m - 2 * d_acc) / v_max_mps
    t_end = 2 * t_acc + t_cruise
    if t_s <= t_acc:
        return 0.5 * accel_mps2 * t_s**2, accel_mps2 * t_s
    if t_s <= t_acc + t_cruise:
        return d_acc + v_max_mps * (t_s - t_acc), v_max_mps
    t_left = max(t_end - t_s, 0.0)
    return top_m - 0.5 * accel_mps2 * t_left**2, accel_mps2 * t_left


def _wait(step, v_max_mps: float, target_m: float = 98.5) -> tuple[float, int]:
    """The vehicle time a take-off wait ends at, and its steps (the wait of StepClock.wait_until:
    check, then step)."""
    t, steps = 0.0, 0
    while True:
        alt, v_up = _climb(t, v_max_mps)
        if alt >= target_m:
            return t, steps
        session = SimpleNamespace(
            view=SimpleNamespace(
                rel_alt_m=alt, global_pos=SimpleNamespace(v_ned_mps=np.array([0.0, 0.0, -v_up]))
            ),
            cfg=SimpleNamespace(climb_mps=5.0, dt_s=0.1),
        )
        t = round(t + step(session), 9)
        steps += 1


@pytest.mark.parametrize("v_max_mps", [2.5, 5.0, 8.0])  # ArduCopter SITL's, ours, faster
def test_the_wait_ends_on_the_same_step_in_fewer_round_trips(v_max_mps):
    t_fine, n_fine = _wait(lambda s: 0.1, v_max_mps)
    t_coarse, n_coarse = _wait(lambda s: climb_step_s(s, 98.5), v_max_mps)
    assert t_coarse == t_fine
    assert n_coarse < 0.45 * n_fine


def test_coarse_steps_are_whole_control_periods():
    view = SimpleNamespace(rel_alt_m=10.0, global_pos=None)
    for dt_s in (0.05, 0.1, 0.15, 0.2):
        cfg = SimpleNamespace(climb_mps=5.0, dt_s=dt_s)
        step = climb_step_s(SimpleNamespace(view=view, cfg=cfg), 98.5)
        assert step / dt_s == pytest.approx(round(step / dt_s)) and step >= dt_s
        assert abs(step - CLIMB_STEP_S) <= dt_s / 2
