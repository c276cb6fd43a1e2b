"""The truth a tick is measured against: the latest sample carried to the tick's time."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.metrics import TRUTH_MAX_AGE_S, truth_at


def test_a_sample_older_than_the_tick_is_carried_forward_at_its_velocity():
    p, v = np.array([10.0, -5.0, -100.0]), np.array([26.0, 3.0, 0.5])
    got = truth_at(30.0, p, v, 29.96)
    assert got == pytest.approx(p + 0.04 * v, abs=1e-12)  # 1.04 m north of the sample
    assert got is not p and p[0] == 10.0  # a copy; the sample is untouched


def test_a_constant_acceleration_track_is_within_half_a_dt_squared():
    """Against the closed form of a track with 4 m/s^2: the carried sample errs by a dt^2 / 2."""
    a, dt = np.array([4.0, 0.0, 0.0]), 0.1

    def pos(t):
        return np.array([5.0 * t, 1.0, -50.0]) + 0.5 * a * t**2

    def vel(t):
        return np.array([5.0, 0.0, 0.0]) + a * t

    t_tick = 12.0
    got = truth_at(t_tick, pos(t_tick - dt), vel(t_tick - dt), t_tick - dt)
    assert np.linalg.norm(got - pos(t_tick)) == pytest.approx(0.5 * 4.0 * dt**2, rel=1e-9)


@pytest.mark.parametrize(
    "v, t_truth, why",
    [
        (np.full(3, np.nan), 29.9, "no velocity (ArduPilot's SIMSTATE)"),
        (np.ones(3), None, "no time"),
        (np.ones(3), 30.0 - TRUTH_MAX_AGE_S - 0.01, "too old: a stream stopped"),
        (np.ones(3), 30.1, "newer than the tick"),
    ],
)
def test_otherwise_the_sample_as_it_is(v, t_truth, why):
    p = np.array([1.0, 2.0, 3.0])
    assert truth_at(30.0, p, v, t_truth) == pytest.approx(p), why
    assert truth_at(30.0, None, v, t_truth) is None
