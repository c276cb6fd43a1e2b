"""Reference resampling and windows."""

import numpy as np
import pytest

from groundstation.control.reference import Reference, resample_plan


def _plan():
    t = np.arange(0.0, 10.01, 0.5)
    p = np.column_stack([100.0 - 3.0 * t, 2.0 * t + np.sin(t)])
    return t, p


@pytest.mark.parametrize("interpolation", ["linear", "pchip"])
@pytest.mark.parametrize("dt_s", [0.1, 0.3])
def test_velocity_carries_each_sample_to_the_next(interpolation, dt_s):
    t, p = _plan()
    ref = resample_plan(t, p, dt_s, interpolation=interpolation)
    np.testing.assert_allclose(ref.p_m[:-1] + dt_s * ref.v_mps[:-1], ref.p_m[1:], atol=1e-12)
    np.testing.assert_array_equal(ref.v_mps[-1], [0.0, 0.0])
    np.testing.assert_allclose(ref.p_m[-1], p[-1], atol=0)
    np.testing.assert_allclose(ref.p_m[0], p[0], atol=0)
    np.testing.assert_allclose(np.diff(ref.t_s), dt_s, rtol=1e-12)
    assert ref.t_s[-1] >= t[-1] - 1e-12 and ref.t_s[-2] < t[-1]


def test_linear_resampling_hits_the_slot_positions_and_interpolates_between():
    t, p = _plan()
    ref = resample_plan(t, p, 0.1)
    for j in range(len(t)):
        k = int(round(t[j] / 0.1))
        np.testing.assert_allclose(ref.p_m[k], p[j], atol=1e-12)
    # midway between slots 3 and 4 (t = 1.75 s is not a sample; t = 1.7 is)
    k = 17
    w = (1.7 - 1.5) / 0.5
    np.testing.assert_allclose(ref.p_m[k], (1 - w) * p[3] + w * p[4], atol=1e-12)


def test_pchip_has_no_overshoot_at_a_hover():
    t = np.arange(0.0, 6.01, 0.5)
    x = np.where(t < 3.0, 10.0 * t, 30.0)  # fly, then hover at 30 m
    p = np.column_stack([x, np.zeros_like(x)])
    ref = resample_plan(t, p, 0.1, interpolation="pchip")
    assert ref.p_m[:, 0].max() <= 30.0 + 1e-12
    assert np.all(np.diff(ref.p_m[:, 0]) >= -1e-12)


def test_window_is_the_reference_state_of_eq_12_and_holds_at_the_end():
    t, p = _plan()
    ref = resample_plan(t, p, 0.1)
    k, n = 10, 5
    w = ref.window(k, n)
    assert w.shape == (n + 1, 4)
    for i in range(n + 1):
        np.testing.assert_array_equal(w[i, :2], ref.p_m[k + i])
        np.testing.assert_array_equal(w[i, 2:], ref.v_mps[k + i - 1])
    last = ref.n_samples - 1
    tail = ref.window(last - 2, 6)
    np.testing.assert_array_equal(tail[3:, :2], np.repeat(ref.p_m[[last]], 4, axis=0))
    np.testing.assert_array_equal(tail[4:, 2:], 0.0)
    np.testing.assert_array_equal(ref.window(0, 2)[0, 2:], ref.v_mps[0])


def test_sample_index_rounds_and_clamps():
    t, p = _plan()
    ref = resample_plan(t, p, 0.1)
    assert ref.sample_index(0.26) == 3
    assert ref.sample_index(-5.0) == 0
    assert ref.sample_index(1e6) == ref.n_samples - 1


def test_single_point_plan_is_a_hover():
    ref = resample_plan([0.0], [[1.0, 2.0]], 0.1)
    assert ref.n_samples == 1
    np.testing.assert_array_equal(ref.window(3, 2), [[1, 2, 0, 0]] * 3)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"time_s": [0.0, 1.0], "position_m": [[0, 0]], "dt_s": 0.1}, "position_m"),
        ({"time_s": [0.0, 0.0], "position_m": [[0, 0], [1, 1]], "dt_s": 0.1}, "time_s"),
        ({"time_s": [0.0, 1.0], "position_m": [[0, 0], [1, np.nan]], "dt_s": 0.1}, "position_m"),
        ({"time_s": [0.0, 1.0], "position_m": [[0, 0], [1, 1]], "dt_s": -1.0}, "dt_s"),
        ({"time_s": [0.0, 1.0], "position_m": [[0, 0, 0], [1, 1, 1]], "dt_s": 0.1}, "position_m"),
    ],
)
def test_bad_plans_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        resample_plan(**kwargs)


def test_reference_rejects_uneven_times_and_is_read_only():
    with pytest.raises(ValueError, match="t_s"):
        Reference(t_s=[0.0, 0.1, 0.3], p_m=np.zeros((3, 2)), v_mps=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="v_mps"):
        Reference(t_s=[0.0, 0.1], p_m=np.zeros((2, 2)), v_mps=np.zeros((3, 2)))
    ref = Reference(t_s=[0.0, 0.1], p_m=np.zeros((2, 2)), v_mps=np.zeros((2, 2)))
    with pytest.raises(ValueError):
        ref.p_m[0, 0] = 1.0
    with pytest.raises(ValueError, match="window"):
        ref.window(-1, 3)
