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


def _feasible_plan(model: str, accel: float):
    """A plan within the vehicle's limits from rest (fly to a hover point, hover, leave)."""
    from groundstation.planning.legs import hover_start_m
    from tests.planning.conftest import paper_problem

    pr = paper_problem(
        60.0,
        10.0,
        model=model,
        accel_max_mps2=accel,
        end_at_rest=True,
        drag_per_s=0.3,
        wind_ne_mps=(0.0, 3.0),
    )
    q = hover_start_m(pr, (190.0, -20.0))
    return pr.time_s, q


def _plan_accelerations(q, h):
    v = np.diff(np.vstack([q[:1], q, q[-1:]]), axis=0) / h  # v_0 = 0, v_N = 0
    return v, np.diff(v, axis=0) / h


@pytest.mark.parametrize("dt_s", [0.1, 0.05])
def test_slot_average_never_accelerates_above_the_plan(dt_s):
    t, q = _feasible_plan("accel", 5.0)
    _, a_plan = _plan_accelerations(q, 0.5)
    assert np.max(np.linalg.norm(a_plan, axis=1)) <= 5.0 + 1e-6  # the plan itself
    ref = resample_plan(t, q, dt_s, interpolation="slot_average")
    a_ref = np.diff(ref.v_mps, axis=0) / dt_s  # differentiate the sampled reference
    assert np.max(np.linalg.norm(a_ref, axis=1)) <= 5.0 + 1e-6
    # pchip through the same slot points does not (so this check can fail): x2.8 measured
    pchip = resample_plan(t, q, dt_s, interpolation="pchip")
    assert np.max(np.linalg.norm(np.diff(pchip.v_mps, axis=0) / dt_s, axis=1)) > 1.5 * 5.0
    # it stays within h^2 |a| / 8 of every slot point and ends at the end point, at rest
    k = np.round((t - t[0]) / dt_s).astype(int)
    assert np.max(np.linalg.norm(ref.p_m[k] - q, axis=1)) <= 0.5**2 * 5.0 / 8 + 1e-9
    np.testing.assert_allclose(ref.p_m[-1], q[-1], atol=1e-9)
    assert np.linalg.norm(ref.v_mps[-2]) < 0.1 * 5.0 * 0.5
    assert ref.t_s[-1] >= t[-1] + 0.25 - 1e-9
    np.testing.assert_allclose(ref.p_m[:-1] + dt_s * ref.v_mps[:-1], ref.p_m[1:], atol=1e-9)


def test_slot_average_keeps_the_thrust_bound_up_to_the_drag_across_a_slot():
    """The thrust model's force at the sampled reference: a + k (v - w) with v varying within
    the slot's velocity ramp, so within k h |a_n| / 2 of the plan's bound (docs/control.md)."""
    h, k, w, amax = 0.5, 0.3, np.array([0.0, 3.0]), 8.0
    t, q = _feasible_plan("thrust", amax)
    v, a = _plan_accelerations(q, h)
    f_plan = a + k * (0.5 * (v[1:] + v[:-1]) - w)
    assert np.max(np.linalg.norm(f_plan, axis=1)) <= amax + 1e-6
    dt = 0.1
    ref = resample_plan(t, q, dt, interpolation="slot_average")
    a_ref = np.diff(ref.v_mps[:-1], axis=0) / dt
    f_ref = a_ref + k * (0.5 * (ref.v_mps[1:-1] + ref.v_mps[:-2]) - w)
    bound = amax + k * h * np.max(np.linalg.norm(a, axis=1)) / 2
    assert np.max(np.linalg.norm(f_ref, axis=1)) <= bound + 1e-6
