"""Rates of groundstation.secrecy against hand-computed values."""

import math

import numpy as np
import pytest

from groundstation.secrecy import avg_secrecy_bps_hz, gamma0_per_w, rates_bps_hz

SCENE = dict(
    bs_power_w=10.0,
    gamma0_per_w=1e8,
    altitude_m=100.0,
    bs_m=(100.0, 300.0),
    bob_m=(200.0, 0.0),
    eve_m=(400.0, 300.0),
)


def test_gamma0_paper_values():
    assert gamma0_per_w(-60.0, -110.0) == pytest.approx(1e8, rel=1e-12)
    assert gamma0_per_w(-50.0, -110.0) == pytest.approx(1e9, rel=1e-12)
    assert gamma0_per_w(-60.0, -100.0) == pytest.approx(1e7, rel=1e-12)


def test_gamma0_rejects_nan():
    with pytest.raises(ValueError, match="noise_dbm"):
        gamma0_per_w(-60.0, float("nan"))


def test_rates_hand_computed_over_bob():
    # UAV straight over Bob: d_ub^2 = 1e4; d_ue^2 = 1e4 + 200^2 + 300^2 = 1.4e5;
    # d_au^2 = 1e4 + 100^2 + 300^2 = 1.1e5.
    r = rates_bps_hz([[200.0, 0.0]], power_w=5.0, **SCENE)
    assert r.r_ub[0] == pytest.approx(math.log2(1 + 5e8 / 1e4))
    assert r.r_ue[0] == pytest.approx(math.log2(1 + 5e8 / 1.4e5))
    assert r.r_au[0] == pytest.approx(math.log2(1 + 1e9 / 1.1e5))


def test_rates_vector_and_scalar_power_agree():
    q = np.array([[500.0, 0.0], [300.0, 200.0], [100.0, 400.0]])
    a = rates_bps_hz(q, power_w=2.0, **SCENE)
    b = rates_bps_hz(q, power_w=np.full(3, 2.0), **SCENE)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y)
    # hand value at the start [500, 0]: d_ub^2 = 1e4 + 300^2 = 1e5, d_ue^2 = 1e4 + 100^2 + 300^2
    assert a.r_ub[0] == pytest.approx(math.log2(1 + 2e8 / 1e5))
    assert a.r_ue[0] == pytest.approx(math.log2(1 + 2e8 / 1.1e5))


def test_zero_power_gives_zero_rates():
    r = rates_bps_hz([[0.0, 0.0], [1.0, 2.0]], power_w=0.0, **SCENE)
    assert np.all(r.r_ub == 0) and np.all(r.r_ue == 0) and np.all(r.r_au > 0)


def test_avg_secrecy_clips_and_relay_limits():
    # slot 1 over Bob with huge power: R_ub > R_au, so the relay-limited value is smaller.
    # slot 2 over Eve: R_ub < R_ue, clipped to 0.
    q = np.array([[200.0, 0.0], [400.0, 300.0]])
    p = np.array([1000.0, 1.0])
    r = rates_bps_hz(q, power_w=p, **SCENE)
    s1 = max(r.r_ub[0] - r.r_ue[0], 0.0)
    s1_lim = max(min(r.r_ub[0], r.r_au[0]) - r.r_ue[0], 0.0)
    assert r.r_ub[1] < r.r_ue[1]
    assert r.r_ub[0] > r.r_au[0]
    got = avg_secrecy_bps_hz(q, p, relay_limited=False, **SCENE)
    got_lim = avg_secrecy_bps_hz(q, p, relay_limited=True, **SCENE)
    assert got == pytest.approx(s1 / 2)
    assert got_lim == pytest.approx(s1_lim / 2)
    assert got_lim < got


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(power_w=-1.0), "power_w"),
        (dict(power_w=1.0, altitude_m=0.0), "altitude_m"),
        (dict(power_w=1.0, bs_power_w=-2.0), "bs_power_w"),
        (dict(power_w=1.0, bob_m=(1.0,)), "bob_m"),
    ],
)
def test_rates_bad_input(kwargs, field):
    args = {**SCENE, **kwargs}
    with pytest.raises(ValueError, match=field):
        rates_bps_hz([[0.0, 0.0]], **args)


def test_rates_bad_shape():
    with pytest.raises(ValueError, match="q_m"):
        rates_bps_hz([0.0, 0.0], power_w=1.0, **SCENE)
