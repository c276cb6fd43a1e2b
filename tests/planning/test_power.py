import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.planning.power import power_at_multiplier_w, power_sca_w, water_fill_w


def _obj(a, e, p):
    return float(np.sum(np.log2(1 + a * p) - np.log2(1 + e * p)))


def _instance(seed, n=30):
    rng = np.random.default_rng(seed)
    a = 10 ** rng.uniform(2, 5, n)
    e = a * rng.uniform(0.05, 1.5, n)  # some slots with Eve better than Bob
    cap = rng.uniform(0.1, 20.0, n)
    return a, e, cap


def _ipopt_exact(a, e, cap, budget):
    """Direct IPOPT solve of the exact (non-convex) power problem, from zero power."""
    import casadi as ca

    n = a.size
    x = ca.SX.sym("x", n)
    f = -ca.sum1(ca.log(1 + ca.DM(a) * x) - ca.log(1 + ca.DM(e) * x)) / np.log(2)
    s = ca.nlpsol(
        "exact",
        "ipopt",
        {"x": x, "f": f, "g": ca.sum1(x)},
        {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-12,
            "ipopt.bound_relax_factor": 0.0,
        },
    )
    sol = s(x0=np.zeros(n), lbx=0, ubx=cap, lbg=-np.inf, ubg=budget)
    return np.asarray(sol["x"]).ravel()


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("budget", [3.0, 30.0, 1e4])
def test_water_filling_equals_direct_ipopt(seed, budget):
    # slots with a <= e have f_n(p) <= 0 for every p >= 0 and get zero power (checked in the
    # property test); on the others the problem is concave, so IPOPT finds its global optimum.
    a, e, cap = _instance(seed)
    good = a > e
    p_wf = water_fill_w(a, e, cap, budget)
    assert np.all(p_wf[~good] == 0)
    a, e, cap, p_wf = a[good], e[good], cap[good], p_wf[good]
    p_ip = _ipopt_exact(a, e, cap, budget)
    assert _obj(a, e, p_wf) == pytest.approx(_obj(a, e, p_ip), rel=1e-7, abs=1e-9)
    np.testing.assert_allclose(p_wf, p_ip, atol=1e-5 * max(1.0, budget / len(a)))


@pytest.mark.parametrize("budget", [3.0, 1e4])
def test_paper_sca_approaches_water_filling_from_below(budget):
    # The paper's SCA (15)-(17) ascends monotonically but converges only linearly from zero
    # power; it never beats the exact water-filling and gets within 1 % of it.
    a, e, cap = _instance(0)
    best = _obj(a, e, water_fill_w(a, e, cap, budget))
    vals = [_obj(a, e, power_sca_w(a, e, cap, budget, iterations=k, tol=-1.0)) for k in (1, 10)]
    final = _obj(a, e, power_sca_w(a, e, cap, budget, iterations=200))
    assert vals[0] <= vals[1] + 1e-9 <= final + 2e-9
    assert final <= best + 1e-7
    assert final >= 0.99 * best


def test_stationarity_matches_finite_difference():
    a, e, cap = _instance(3)
    lam = 0.05
    p = power_at_multiplier_w(a, e, np.full_like(cap, np.inf), lam)
    interior = p > 0
    h = 1e-6
    d = (
        (np.log2(1 + a * (p + h)) - np.log2(1 + e * (p + h)))
        - (np.log2(1 + a * (p - h)) - np.log2(1 + e * (p - h)))
    ) / (2 * h)
    np.testing.assert_allclose(d[interior], lam, rtol=1e-5)
    assert np.all(p[a <= e] == 0)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), budget=st.floats(0.01, 500.0))
def test_water_filling_feasible_and_beats_random_feasible(seed, budget):
    a, e, cap = _instance(seed, n=12)
    p = water_fill_w(a, e, cap, budget)
    assert np.all(p >= 0) and np.all(p <= cap + 1e-12)
    assert np.sum(p) <= budget * (1 + 1e-12)
    assert np.all(p[a <= e] == 0)
    rng = np.random.default_rng(seed)
    best = _obj(a, e, p)
    for _ in range(20):
        q = rng.uniform(0, 1, a.size) * cap
        q *= min(1.0, budget / np.sum(q))
        assert _obj(a, e, q) <= best + 1e-9
