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
    with pytest.raises(ValueError, match="q_ne_m"):
        rates_bps_hz([0.0, 0.0], power_w=1.0, **SCENE)


def _hand_secrecy(q, p):
    """max(min(R_ub, R_au) - R_ue, 0) of one slot from the paper's formulas, by hand."""
    h2 = 100.0**2

    def rate(power_w, node):
        d2 = h2 + (q[0] - node[0]) ** 2 + (q[1] - node[1]) ** 2
        return math.log2(1.0 + power_w * 1e8 / d2)

    r_au, r_ub, r_ue = rate(10.0, (100, 300)), rate(p, (200, 0)), rate(p, (400, 300))
    return max(min(r_ub, r_au) - r_ue, 0.0)


def test_flown_and_per_slot_secrecy_by_hand():
    from types import SimpleNamespace

    from groundstation import metrics

    radio = SimpleNamespace(ref_gain_db=-60.0, noise_dbm=-110.0, bs_power_w=10.0)
    scene = SimpleNamespace(bs_m=(100.0, 300.0), bob_m=(200.0, 0.0), eve_m=(400.0, 300.0))
    q = np.array([[200.0, 0.0], [150.0, 120.0], [np.nan, 0.0], [420.0, 310.0]])
    p = np.array([1.0, 10.0, 5.0, 20.0])
    per = metrics.slot_secrecy_bps_hz(q, p, radio=radio, scene=scene, altitude_m=100.0)
    want = [_hand_secrecy(qi, pi) for qi, pi in zip(q[[0, 1, 3]], p[[0, 1, 3]], strict=True)]
    np.testing.assert_allclose(per[[0, 1, 3]], want, rtol=1e-14)  # measured: equal
    assert math.isnan(per[2]) and want[2] == 0.0  # over Eve: nothing is secret
    # flown: the track sampled at the slot times; the unknown slot (before the track) counts 0
    flown = metrics.flown_secrecy_bps_hz(
        truth_t_s=[1.0, 3.0, 4.0],
        truth_ne_m=q[[0, 1, 3]],
        slot_t_s=[0.0, 1.0, 3.0, 4.0],
        power_w=[7.0, *p[[0, 1, 3]]],
        radio=radio,
        scene=scene,
        altitude_m=100.0,
    )
    assert flown == pytest.approx(sum(want) / 4, rel=1e-14)
    with pytest.raises(ValueError, match="power_w"):
        metrics.slot_secrecy_bps_hz(q, p[:2], radio=radio, scene=scene, altitude_m=100.0)


# ------------------------------------------------------------------ worst case over discs
from groundstation.secrecy import (  # noqa: E402
    avg_worst_case_secrecy_bps_hz,
    worst_case_rates_bps_hz,
    worst_eve_distance2_m2,
    worst_eve_points_m,
)

_DISCS = [((400.0, 300.0), 25.0), ((150.0, -100.0), 10.0), ((300.0, 150.0), 50.0)]
_WC = {k: v for k, v in SCENE.items() if k != "eve_m"}


def _disc_samples(centre, radius, n_r=120, n_phi=720):
    """A dense polar grid of the disc, boundary included (independent of the closed form)."""
    rho = np.linspace(0.0, radius, n_r)
    phi = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    rr, pp = np.meshgrid(rho, phi)
    return np.column_stack(
        [centre[0] + (rr * np.cos(pp)).ravel(), centre[1] + (rr * np.sin(pp)).ravel()]
    )


def test_worst_case_rate_matches_dense_disc_sampling():
    rng = np.random.default_rng(7)
    # UAV positions far from, near and over every disc (over the disc: the worst distance is 0)
    q = np.vstack(
        [
            rng.uniform([-100, -300], [600, 500], size=(12, 2)),
            [[400.0, 300.0], [405.0, 310.0]],
            [[150.0, -95.0], [300.0, 200.0]],
        ]
    )
    p = rng.uniform(0.1, 10.0, size=len(q))
    r = worst_case_rates_bps_hz(q, power_w=p, eves=_DISCS, **_WC)
    for n in range(len(q)):
        worst = -np.inf
        for c, rad in _DISCS:
            pts = _disc_samples(c, rad)
            d2 = SCENE["altitude_m"] ** 2 + np.sum((pts - q[n]) ** 2, axis=1)
            worst = max(worst, float(np.max(np.log2(1 + p[n] * SCENE["gamma0_per_w"] / d2))))
        # the sampled worst is below the true worst, by the grid's spacing at most
        assert worst <= r.r_ue[n] + 1e-12
        assert r.r_ue[n] - worst < 2e-4 * max(1.0, r.r_ue[n])


def test_worst_point_is_in_the_disc_and_nearest():
    q = np.array([[0.0, 0.0], [400.0, 290.0], [500.0, 300.0]])
    pts = worst_eve_points_m(q, _DISCS[:1])[:, 0]
    c, rad = _DISCS[0]
    assert np.all(np.linalg.norm(pts - c, axis=1) <= rad + 1e-9)
    np.testing.assert_allclose(pts[1], q[1])  # over the disc: the point under the UAV
    np.testing.assert_allclose(pts[2], [425.0, 300.0])
    d2 = worst_eve_distance2_m2(q, _DISCS[:1])[:, 0]
    np.testing.assert_allclose(d2, np.sum((pts - q) ** 2, axis=1), atol=1e-9)
    assert d2[1] == 0.0 and d2[2] == pytest.approx(75.0**2)


def test_radius_zero_is_the_nominal_rate_to_the_bit():
    q = np.random.default_rng(1).uniform(-200, 600, size=(50, 2))
    p = np.linspace(0, 10, 50)
    a = rates_bps_hz(q, power_w=p, **SCENE)
    b = worst_case_rates_bps_hz(q, power_w=p, eves=[(SCENE["eve_m"], 0.0)], **_WC)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert avg_worst_case_secrecy_bps_hz(
        q, p, relay_limited=True, eves=[(SCENE["eve_m"], 0.0)], **_WC
    ) == avg_secrecy_bps_hz(q, p, relay_limited=True, **SCENE)


def test_worst_case_never_above_nominal_and_worst_of_several():
    q = np.random.default_rng(2).uniform(-200, 600, size=(40, 2))
    nominal = avg_secrecy_bps_hz(q, 1.0, relay_limited=True, **SCENE)
    one = avg_worst_case_secrecy_bps_hz(q, 1.0, relay_limited=True, eves=_DISCS[:1], **_WC)
    two = avg_worst_case_secrecy_bps_hz(q, 1.0, relay_limited=True, eves=_DISCS[:2], **_WC)
    assert two <= one <= nominal


@pytest.mark.parametrize(
    "eves, field",
    [([], "eves=\\[\\]"), ([((0.0, 0.0), -1.0)], "radius_m"), ([((0.0, math.nan), 1.0)], "centre")],
)
def test_worst_case_bad_discs(eves, field):
    with pytest.raises(ValueError, match=field):
        worst_case_rates_bps_hz([[0.0, 0.0]], power_w=1.0, eves=eves, **_WC)
