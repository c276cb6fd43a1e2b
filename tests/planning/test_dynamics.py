"""Plans within the vehicle's limits from rest (issue 10): every constraint checked by an
evaluation written here from the issue's definitions (explicit loops, none of the planner's own
constraint code), the shortest feasible duration, and near-optimality against random starts."""

import math

import numpy as np
import pytest

from groundstation.planning import PlanProblem, TooShortError, plan
from groundstation.planning.alternating import optimal_power_w
from groundstation.planning.evaluate import avg_secrecy
from groundstation.planning.joint import joint_solve
from groundstation.planning.legs import fewest_moves, leg_m
from groundstation.planning.problem import wind_ne_mps
from tests.planning.conftest import paper_problem

TOL = 1e-6
DRAG = 0.3
WIND = (0.0, 3.0)  # the paper mission's 3 m/s westerly


def limits(model: str, accel: float, rest: bool) -> dict:
    return dict(
        model=model, accel_max_mps2=accel, end_at_rest=rest, drag_per_s=DRAG, wind_ne_mps=WIND
    )


def worst_violation(pr: PlanProblem, q, p) -> dict[str, float]:
    """Every constraint of the plan, from the definitions (issue 10 and eq. (13))."""
    n, h, A = pr.n_slots, pr.slot_s, pr.accel_max_mps2
    out = {
        "start": math.dist(q[0], pr.start_m),
        "end": math.dist(q[-1], pr.end_m),
        "speed": 0.0,
        "force": 0.0,
        "power": max(0.0, -min(p)),
        "budget": max(0.0, sum(p) / n - pr.avg_power_w),
        "causality": 0.0,
    }
    v = [tuple(pr.initial_velocity_ne_mps)]  # v_0 = 0: hovering at the start (a replan: moving)
    for i in range(n - 1):
        vn = ((q[i + 1][0] - q[i][0]) / h, (q[i + 1][1] - q[i][1]) / h)
        out["speed"] = max(out["speed"], math.hypot(*vn) - pr.vmax_mps)
        v.append(vn)
    if pr.end_at_rest:
        v.append((0.0, 0.0))  # v_N = 0
    k = DRAG if pr.model == "thrust" else 0.0
    w = WIND if pr.model == "thrust" else (0.0, 0.0)
    for i in range(1, len(v)):
        f = [
            (v[i][j] - v[i - 1][j]) / h + k * ((v[i][j] + v[i - 1][j]) / 2 - w[j]) for j in range(2)
        ]
        out["force"] = max(out["force"], math.hypot(*f) - A)
    h2 = pr.altitude_m**2
    for i in range(n):
        d_ub = h2 + math.dist(q[i], pr.bob_m) ** 2
        d_au = h2 + math.dist(q[i], pr.bs_m) ** 2
        out["causality"] = max(out["causality"], p[i] - pr.bs_power_w * d_ub / d_au)
    return out


CASES = [
    (m, a, r) for m in ("accel", "thrust") for a in (9.8, 8.0, 5.0, 2.5) for r in (False, True)
]


@pytest.mark.parametrize(("model", "accel", "rest"), CASES)
def test_every_plan_meets_every_constraint(model, accel, rest):
    try:
        pr = paper_problem(60.0, 10.0, **limits(model, accel, rest))
    except TooShortError as e:  # thrust at 2.5 m/s^2 cannot arrive at rest within 60 s
        assert (model, accel, rest) == ("thrust", 2.5, True), e
        assert e.shortest_s == 61.0
        pr = paper_problem(61.0, 10.0, **limits(model, accel, rest))
    r = plan(pr)
    q, p = r.position_m.tolist(), r.power_w.tolist()
    v = worst_violation(pr, q, p)
    assert max(v.values()) <= TOL, v
    assert r.avg_secrecy_bps_hz == pytest.approx(avg_secrecy(pr, r.position_m, r.power_w))
    assert r.avg_secrecy_bps_hz <= r.baselines["hover_upper_bound"]
    # the limits cost secrecy: never above the unconstrained plan (2.9398 bps/Hz at 60 s)
    assert r.avg_secrecy_bps_hz <= 2.9398 + 1e-4
    d = r.to_dict()
    assert (d["model"], d["accel_max_mps2"], d["end_at_rest"]) == (model, accel, rest)


def test_the_default_limits_are_the_paper_problem():
    free = paper_problem(60.0, 10.0)
    inf = paper_problem(60.0, 10.0, **limits("thrust", math.inf, True))
    a, b = plan(free), plan(inf)
    np.testing.assert_array_equal(a.position_m, b.position_m)
    assert a.avg_secrecy_bps_hz == b.avg_secrecy_bps_hz == pytest.approx(2.9398, abs=1e-4)
    assert b.to_dict()["accel_max_mps2"] is None  # JSON has no inf: null = no limit
    # and that plan breaks the limits it ignores: 30 m/s from a hover in one slot
    v = worst_violation(
        paper_problem(60.0, 10.0, **limits("accel", 8.0, False)),
        a.position_m.tolist(),
        a.power_w.tolist(),
    )
    assert v["force"] > 40.0


def _shortest_1d_rest_to_rest_s(dist, h, vmax, accel):
    """Slot-by-slot search for the accel model on the straight line: brute force over the
    number of moves, each checked by accelerating greedily and braking as late as possible."""
    for moves in range(1, 10_000):
        # the largest distance in `moves` moves from rest to rest: v_j = min(vmax, a h j,
        # a h (moves + 1 - j)) is the pointwise largest feasible velocity sequence
        best = sum(
            min(vmax, accel * h * j, accel * h * (moves + 1 - j)) for j in range(1, moves + 1)
        )
        if best * h >= dist * (1 - 1e-9):
            return (moves + 1) * h
    raise AssertionError


@pytest.mark.parametrize("accel", [2.5, 5.0])
def test_too_short_names_the_shortest_feasible_duration(accel):
    # accel model, at rest at the end: the straight line is optimal (project any path onto it)
    want = _shortest_1d_rest_to_rest_s(math.dist((500, 0), (100, 400)), 0.5, 30.0, accel)
    with pytest.raises(TooShortError) as e:
        paper_problem(want - 0.5, 10.0, **limits("accel", accel, True))
    assert e.value.shortest_s == pytest.approx(want)
    assert f"duration_s >= {want:.6g} s" in str(e.value)
    r = plan(paper_problem(want, 10.0, **limits("accel", accel, True)))
    v = worst_violation(
        paper_problem(want, 10.0, **limits("accel", accel, True)),
        r.position_m.tolist(),
        r.power_w.tolist(),
    )
    assert max(v.values()) <= TOL, v


def test_thrust_shortest_duration_is_feasible_and_one_slot_less_is_not():
    with pytest.raises(TooShortError) as e:
        paper_problem(25.0, 10.0, **limits("thrust", 5.0, True))
    t = e.value.shortest_s
    pr = paper_problem(t, 10.0, **limits("thrust", 5.0, True))
    r = plan(pr)
    assert max(worst_violation(pr, r.position_m.tolist(), r.power_w.tolist()).values()) <= TOL
    with pytest.raises(TooShortError):
        paper_problem(t - 0.5, 10.0, **limits("thrust", 5.0, True))


def test_hover_against_the_wind_needs_more_than_the_drag():
    with pytest.raises(Exception, match="accel_max_mps2"):
        paper_problem(60.0, 10.0, **{**limits("thrust", 0.8, True), "wind_ne_mps": (0.0, 3.0)})


def test_wind_from_direction_matches_the_vehicle():
    from sim_vehicle.wind import wind_from_to_ned

    for speed, frm in ((3.0, 270.0), (5.0, 0.0), (4.0, 135.0)):
        np.testing.assert_allclose(
            wind_ne_mps(speed, frm), wind_from_to_ned(speed, frm)[:2], atol=1e-12
        )
    np.testing.assert_allclose(wind_ne_mps(3.0, 270.0), (0.0, 3.0), atol=1e-12)


def test_legs_are_exact_and_fewest():
    pr = paper_problem(60.0, 10.0, **limits("thrust", 8.0, True))
    a, b = np.array([500.0, 0.0]), np.array([190.0, -20.0])
    m = fewest_moves(pr, a, b, end_at_rest=True, limit=200)
    pts = leg_m(pr, a, b, m, end_at_rest=True, objective="early")
    q = np.vstack([a, pts, np.repeat(b[None], pr.n_slots - 1 - m, axis=0)])
    v = worst_violation(pr, q.tolist(), [0.0] * pr.n_slots)
    assert v["speed"] <= TOL and v["force"] <= TOL
    assert leg_m(pr, a, b, m - 1, end_at_rest=True, objective="early") is None


def _random_starts_best(pr: PlanProblem, seed: int, count: int) -> float:
    """Random feasible starts the planner does not use: random hover points visited with
    random slack (leave early, arrive late), through the same joint solve."""
    from groundstation.planning.legs import hover_start_m

    rng = np.random.default_rng(seed)
    best, tried = -np.inf, 0
    while tried < count:
        hover = (rng.uniform(50, 400), rng.uniform(-150, 250))
        q0 = hover_start_m(pr, hover)
        if q0 is None:
            continue
        tried += 1
        q, _, _ = joint_solve(pr, q0, optimal_power_w(pr, q0))
        p = optimal_power_w(pr, q)
        if max(worst_violation(pr, q.tolist(), p.tolist()).values()) <= TOL:
            best = max(best, avg_secrecy(pr, q, p))
    return best


@pytest.mark.slow
@pytest.mark.parametrize(("model", "accel", "rest"), [("thrust", 8.0, True), ("accel", 5.0, False)])
def test_plan_reaches_the_best_of_random_starts(model, accel, rest):
    pr = paper_problem(60.0, 10.0, **limits(model, accel, rest))
    ref = _random_starts_best(pr, seed=3, count=6)
    assert plan(pr).avg_secrecy_bps_hz >= ref - 1e-3  # measured gap: docs/planning.md
