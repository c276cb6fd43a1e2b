"""Wind replans (flight/replanning.py with flight/wind_watch.py's protocol): a watch that says the
wind moved makes the Replanner replan the rest of the mission at once in the watch's problem,
within that problem's own bounds, through the same replanning path (the real planner)."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from groundstation.control.reference import resample_plan
from groundstation.flight.replanning import Replanner
from groundstation.flight.types import StateEstimate
from groundstation.mission import load_mission
from groundstation.planning import plan, problem_from_mission
from groundstation.planning.dynamics import problem_in_wind
from groundstation.planning.replan import replan
from tests.flying import ROOT

ARDUCOPTER = ROOT / "missions" / "arducopter.toml"


class Controller:
    def __init__(self, reference):
        self.reference = reference

    def set_reference(self, reference):
        self.reference = reference


class Watch:
    """The WindWatch protocol: ``sample`` every tick, ``due`` a problem once, at ``at_k``."""

    def __init__(self, problem, at_k: int):
        self.problem, self.at_k, self.samples, self.asked = problem, at_k, [], []

    def sample(self, k, estimate):
        self.samples.append(k)

    def due(self, k, estimate, from_slot):
        self.asked.append((k, from_slot))
        return self.problem if k == self.at_k else None


@pytest.fixture(scope="module")
def still_air():
    m = load_mission(ARDUCOPTER, ["planner.wind=learned"])
    problem = problem_from_mission(m)
    return m, problem, plan(problem, clock=time.perf_counter)


def test_a_moved_wind_replans_the_rest_in_its_envelope(still_air):
    m, problem, first = still_air
    # the wind's problem: 5.66 m/s from 120 (8 m/s at 30 m on the flavour), bounds lowered
    windy = problem_in_wind(problem, (2.83, -4.90))
    windy = dataclasses.replace(windy, vmax_mps=4.6, accel_max_mps2=3.4)
    c = m.control
    ctl = Controller(
        resample_plan(first.time_s, first.position_m, c.dt_s, interpolation=c.interpolation)
    )
    calls, events = [], []

    def solve(*args, **kw):  # the real replan; what it was asked with, kept
        calls.append((args, kw))
        return replan(*args, **kw)

    watch = Watch(windy, at_k=150)
    r = Replanner(
        problem, first.position_m, first.power_w, controller=ctl, dt_s=c.dt_s,
        interpolation=c.interpolation, period_s=math.inf, wait=True, event=events.append,
        clock=time.perf_counter, catch_up_accel_mps2=9.8, solve=solve, wind_watch=watch,
    )  # fmt: skip
    ref0 = ctl.reference
    for k in range(200):  # the vehicle exactly on its reference
        i = min(k, ref0.n_samples - 1)
        est = StateEstimate(
            t_s=k * c.dt_s, p_ne_m=ctl.reference.p_m[i], v_ne_mps=ctl.reference.v_mps[i],
            drift_ne_mps=np.zeros(2), down_m=-30.0,
        )  # fmt: skip
        r.on_tick(k, est, None)
    r.close()
    assert watch.samples == list(range(200))  # every tick sampled
    assert len(calls) == 1  # only the wind's replan: no periodic one (period inf)
    args, kw = calls[0]
    assert args[0] is windy and r.problem is windy  # replanned in the wind's problem
    assert kw["min_gain_bps_hz"] == -math.inf and kw["catch_up_accel_mps2"] is None
    assert args[3] == 32  # the slot of 150 * 0.1 s + 1 s latency
    assert watch.asked[0] == (0, 2) and (150, 32) in watch.asked
    assert r.causes == ["wind"] and len(r.applied) == 1 and r.applied[0].cause == "wind"
    res = r.results[0]
    assert res.accepted, res.reason
    assert any(e.startswith("wind replan at t=16.0 s") for e in events), events
    # independent: the flown plan's remainder satisfies the windy problem's exact constraints
    rem = r.position_m[32:]
    v = np.diff(rem, axis=0) / problem.slot_s
    assert np.hypot(*v.T).max() <= windy.vmax_mps * (1 + 1e-6)
    a = np.diff(v, axis=0) / problem.slot_s
    assert np.hypot(*a.T).max() <= windy.accel_max_mps2 * (1 + 1e-6)  # not the catch-up 9.8
    assert np.hypot(*np.diff(first.position_m, axis=0).T).max() / problem.slot_s > 4.6  # was faster
    assert np.array_equal(r.position_m[:32], first.position_m[:32])  # the past kept
    assert not np.array_equal(ctl.reference.p_m, ref0.p_m)  # the reference spliced
