import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.mission import load_mission
from groundstation.planning import PlanError, PlanProblem, problem_from_mission
from tests.planning.conftest import PAPER, paper_problem

REPO = Path(__file__).resolve().parents[2]


def test_slots_and_times(paper60):
    assert paper60.n_slots == 120
    assert paper60.step_m == pytest.approx(15.0)
    assert paper60.budget_w == pytest.approx(600.0)
    np.testing.assert_allclose(paper60.time_s[:3], [0.0, 0.5, 1.0])
    assert paper60.time_s.shape == (120,)
    assert math.isinf(paper60.peak_power_w)


def test_unreachable_end_names_shortest_duration():
    # |start - end| = 565.7 m, 15 m per slot -> 38 moves -> 39 slots -> 19.5 s
    with pytest.raises(PlanError, match=r"duration_s >= 19\.5 s"):
        paper_problem(10.0)
    paper_problem(19.5)  # exactly feasible: accepted


@pytest.mark.parametrize(
    "field, value",
    [
        ("avg_power_w", 0.0),
        ("avg_power_w", -5.0),
        ("bs_power_w", 0.0),
        ("slot_s", 0.0),
        ("slot_s", -0.5),
        ("vmax_mps", 0.0),
        ("altitude_m", -1.0),
        ("gamma0_per_w", float("nan")),
        ("peak_power_w", 0.0),
        ("peak_power_w", float("nan")),
        ("bob_m", (1.0,)),
        ("eve_m", (float("inf"), 0.0)),
    ],
)
def test_bad_values_name_the_field(field, value):
    with pytest.raises(PlanError, match=field):
        PlanProblem(**{**PAPER, "duration_s": 60.0, "avg_power_w": 5.0, field: value})


def test_non_integer_slot_count():
    with pytest.raises(PlanError, match="whole number"):
        paper_problem(60.2)


def test_is_a_value_error_and_frozen(paper60):
    assert issubclass(PlanError, ValueError)
    with pytest.raises(AttributeError):
        paper60.duration_s = 70.0  # type: ignore[misc]


def test_channel_cap_matches_causality(paper60):
    q = np.array([[200.0, 0.0], [500.0, 0.0]])
    a, e, cap = paper60.channel(q)
    # over Bob: d_ub^2 = 1e4, d_au^2 = 1e4 + 100^2 + 300^2 = 1.1e5 -> cap = 10 * 1e4 / 1.1e5
    assert cap[0] == pytest.approx(10.0 / 11.0)
    assert a[0] == pytest.approx(1e8 / 1e4)
    assert e[0] == pytest.approx(1e8 / 1.4e5)
    # at the cap, Bob's SNR equals the relay's: R_ub = R_au
    assert a[1] * cap[1] == pytest.approx(10.0 * 1e8 / (1e4 + 400.0**2 + 300.0**2))


def test_problem_from_mission():
    m = load_mission(REPO / "missions" / "paper.toml")
    pr = problem_from_mission(m)
    assert pr.n_slots == 120
    assert pr.gamma0_per_w == pytest.approx(1e8)
    for k in ("start_m", "end_m", "bs_m", "bob_m", "eve_m"):
        assert getattr(pr, k) == PAPER[k]
    assert pr.avg_power_w == m.radio.uav_avg_power_w


def test_problem_from_mission_carries_the_vehicle_limits():
    m = load_mission(REPO / "missions" / "paper.toml")
    pr = problem_from_mission(m)
    assert (pr.model, pr.end_at_rest) == (m.planner.model, m.planner.end_at_rest)
    assert pr.accel_max_mps2 == m.planner.accel_max_mps2 and pr.dynamic
    assert pr.drag_per_s == m.vehicle.drag_per_s == 0.3
    # [wind] speed_mps = 3 from 270 deg: blowing towards the east
    np.testing.assert_allclose(pr.wind_ne_mps, (0.0, 3.0), atol=1e-12)
    inf = problem_from_mission(
        load_mission(REPO / "missions" / "paper.toml", ["planner.accel_max_mps2=inf"])
    )
    assert not inf.dynamic


@pytest.mark.parametrize(
    "field, value",
    [
        ("model", "jerk"),
        ("accel_max_mps2", 0.0),
        ("accel_max_mps2", float("nan")),
        ("end_at_rest", "yes"),
        ("drag_per_s", -1.0),
        ("wind_ne_mps", (1.0,)),
    ],
)
def test_bad_limits_name_the_field(field, value):
    with pytest.raises(PlanError, match=field):
        PlanProblem(
            **{**PAPER, "duration_s": 60.0, "avg_power_w": 5.0, "accel_max_mps2": 8.0, field: value}
        )
