"""The physics step and the wind run on floats (issue 14): each is checked digit for digit
against its vector form (the code before, kept as the specification), on random inputs that
reach every branch. (Home's geodetic conversion: tests/sim_vehicle/test_vehicle_codec_geo.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_vehicle.dynamics import DynamicsParams, VehicleState, step, step_reference
from sim_vehicle.wind import CombinedWind, DrydenTurbulence, GustEvent, Gusts, SteadyWind


def _same_state(a: VehicleState, b: VehicleState) -> bool:
    return all(
        np.array_equal(getattr(a, f), getattr(b, f))
        and getattr(a, f).dtype == getattr(b, f).dtype
        and not getattr(a, f).flags.writeable
        for f in ("p_ned_m", "v_ned_mps", "v_err_int_ned_m", "a_cmd_ned_mps2")
    ) and (a.yaw_rad, a.landed, a.yaw_rate_radps) == (b.yaw_rad, b.landed, b.yaw_rate_radps)


@pytest.mark.parametrize("ki", [0.0, 1.0])
def test_step_is_its_vector_form_digit_for_digit(ki):
    rng = np.random.default_rng(7)
    params = DynamicsParams(ki_xy_per_s2=ki, drag_per_s=0.3, velocity_gain_per_s=2.0)
    branches = set()
    for _ in range(8000):
        landed = bool(rng.random() < 0.2)
        state = VehicleState(
            p_ned_m=np.r_[rng.normal(size=2) * 100, 0.0 if landed else -abs(rng.normal() * 50)],
            v_ned_mps=np.zeros(3) if landed else rng.normal(size=3) * rng.choice([0.1, 5, 40]),
            yaw_rad=float(rng.uniform(-math.pi, math.pi)),
            landed=landed,
            v_err_int_ned_m=np.r_[rng.normal(size=2), 0.0],
            a_cmd_ned_mps2=rng.normal(size=3),
        )
        v_cmd = rng.normal(size=3) * rng.choice([0.5, 10, 60])  # some beyond every limit
        wind = rng.normal(size=3) * 3
        kw = dict(
            yaw_target_rad=float(rng.normal()) if rng.random() < 0.5 else None,
            yaw_rate_cmd_radps=float(rng.normal()) if rng.random() < 0.2 else None,
            motors_on=bool(rng.random() < 0.85),
        )
        dt = float(rng.choice([0.01, 0.1, 1.0]))
        a = step(state, v_cmd, wind, params, dt, **kw)
        b = step_reference(state, v_cmd, wind, params, dt, **kw)
        assert _same_state(a, b), (state, v_cmd, wind, kw, dt)
        a_h = math.hypot(*b.a_cmd_ned_mps2[:2])
        branches.add((b.landed, kw["motors_on"], a_h >= params.accel_xy_max_mps2 - 1e-9))
    assert len(branches) >= 5, branches  # landed, falling, saturated, free flight...


def test_step_still_refuses_bad_input_with_one_line():
    params = DynamicsParams()
    s = VehicleState.on_ground()
    with pytest.raises(ValueError, match="expected \\(3,\\)"):
        step(s, np.zeros(2), np.zeros(3), params, 0.01)
    with pytest.raises(ValueError, match="dt_s"):
        step(s, np.zeros(3), np.zeros(3), params, 0.0)
    flying = VehicleState(p_ned_m=np.array([0.0, 0.0, -10.0]), landed=False)
    with pytest.raises(ValueError, match="expected 3 finite floats"):
        step(flying, np.zeros(3), np.array([math.inf, 0.0, 0.0]), params, 0.01)


def _dryden_reference(turb: DrydenTurbulence, t_s, p_ned_m, v_ned_mps, dryden_low_altitude):
    """DrydenTurbulence.sample as it was written with arrays (before issue 14)."""
    if turb.sigma_w_mps <= 0.0:
        turb._t_s = t_s
        return np.zeros(3)
    alt_m = max(-float(p_ned_m[2]), 0.0)
    sc = dryden_low_altitude(alt_m, turb.sigma_w_mps)
    v = np.zeros(3) if v_ned_mps is None else np.asarray(v_ned_mps, float)
    airspeed = max(float(np.linalg.norm(v - turb.mean_wind_ned_mps)), turb.v_min_mps)
    if turb._t_s is not None:
        dt = t_s - turb._t_s
        if dt > 0:
            n = turb._rng.standard_normal(5)
            turb._xu = turb._first_order(turb._xu, dt * airspeed / sc.l_u_m, float(n[0]))
            n1, n2, n3, n4 = (float(z) for z in n[1:])
            turb._xv = turb._second_order(turb._xv, dt * airspeed / sc.l_v_m, n1, n2)
            turb._xw = turb._second_order(turb._xw, dt * airspeed / sc.l_w_m, n3, n4)
    turb._t_s = t_s
    u = sc.sigma_u_mps * turb._xu
    vv = sc.sigma_v_mps * 0.5 * (turb._xv[0] + math.sqrt(3.0) * turb._xv[1])
    w = sc.sigma_w_mps * 0.5 * (turb._xw[0] + math.sqrt(3.0) * turb._xw[1])
    to = math.radians(turb.mean_from_deg + 180.0)
    c, s = math.cos(to), math.sin(to)
    return np.array([c * u - s * vv, s * u + c * vv, w])


def _wind(seed: int, tc_s: float) -> CombinedWind:
    rng_t, rng_g = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    return CombinedWind(
        steady=SteadyWind(speed_mps=5.0, from_deg=30.0, speed_down_mps=0.2),
        turbulence=DrydenTurbulence(sigma_w_mps=1.5, rng=rng_t, mean_from_deg=30.0),
        gusts=Gusts(
            events=(GustEvent(start_s=0.5, duration_s=1.0, peak_ned_mps=(3, -2, 1)),),
            rate_hz=0.5,
            amp_mps=4.0,
            duration_s=1.5,
            rng=rng_g,
        ),
        tc_s=tc_s,
    )


@pytest.mark.parametrize("tc_s", [0.0, 2.0])
def test_wind_is_its_vector_form_digit_for_digit(tc_s):
    """Two identically seeded winds: one sampled by the float path, one by the array code it
    replaced (mean lag, turbulence with BLAS's norm, the sum of 1-cosine gusts)."""
    from sim_vehicle.wind import dryden_low_altitude

    fast, ref = _wind(3, tc_s), _wind(3, tc_s)
    rng = np.random.default_rng(1)
    p, v = np.array([0.0, 0.0, -2.0]), np.zeros(3)
    for k in range(6000):
        t = 0.01 * k
        if k == 3000:
            for w in (fast, ref):
                w.set_steady(SteadyWind(speed_mps=8.0, from_deg=200.0))
        p = p + rng.normal(size=3) * [0.5, 0.5, 0.3]
        v = rng.normal(size=3) * 10
        got = fast.sample(t, p, v)
        # the reference: CombinedWind.sample's array form
        target = ref.steady.wind_ned_mps
        if ref._t_s is not None and ref.tc_s > 0.0:
            a = math.exp(-max(t - ref._t_s, 0.0) / ref.tc_s)
            ref._mean_ned_mps = a * ref._mean_ned_mps + (1.0 - a) * target
        elif ref.tc_s <= 0.0:
            ref._mean_ned_mps = target
        ref._t_s = t
        want = ref._mean_ned_mps.copy()
        ref.turbulence.mean_wind_ned_mps = ref._mean_ned_mps
        ref.turbulence.mean_from_deg = ref.steady.from_deg
        want = want + _dryden_reference(ref.turbulence, t, p, v, dryden_low_altitude)
        ref.gusts._generate_until(t)
        g = np.zeros(3)
        for e in ref.gusts.events:
            g += e.value(t)
        want = want + g
        assert np.array_equal(got, want), (k, got, want)
    assert len(fast.gusts.events) > 0
