"""The in-flight wind watch (flight/wind_watch.py): when it asks for a wind replan, and with
which problem (the learner's, within the new wind's envelope), from synthetic attitudes."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from groundstation.drag import G_MPS2
from groundstation.estimation.wind import HoverWind
from groundstation.flight.types import StateEstimate
from groundstation.flight.wind_step import WindLearner, drag_law_for
from groundstation.flight.wind_watch import MIN_INTERVAL_S, WINDOW_S, WindWatch
from groundstation.link import codec
from groundstation.mission import load_mission
from groundstation.planning import problem_from_mission
from groundstation.planning.dynamics import GUST_MARGIN, wind_envelope
from groundstation.planning.problem import wind_ne_mps
from tests.flying import ROOT

DT = 0.1


def _hover_attitude(law, w_ne, yaw=0.3):
    """(roll, pitch) of a hover in the wind ``w_ne``: thrust against the drag of ``-w``."""
    s = float(np.hypot(*w_ne))
    f = -law.accel_mps2(s) * np.asarray(w_ne) / s
    c, sn = math.cos(yaw), math.sin(yaw)
    pitch = -math.atan((c * f[0] + sn * f[1]) / G_MPS2)
    roll = math.atan((-sn * f[0] + c * f[1]) * math.cos(pitch) / G_MPS2)
    return roll, pitch, yaw


class Flight:
    """What the watch reads of a session: the latest ATTITUDE, the vehicle time, events."""

    def __init__(self):
        self.events = []
        self.view = SimpleNamespace(attitude=None, wind_ned_mps=None)
        self.steps = SimpleNamespace(t_s=0.0)

    def event(self, text):
        self.events.append(text)


def _setup(threshold=1.0):
    m = load_mission(ROOT / "missions" / "arducopter.toml", ["planner.wind=learned"])
    learner = WindLearner(m, problem_from_mission(m), apply=lambda p, r: None)
    session = Flight()
    return m, learner, session, WindWatch(learner, session, threshold_mps=threshold, dt_s=DT)


def _fly(watch, session, law, wind_of_k, ks, from_slot=lambda k: 40):
    """Hover ticks ``ks`` in ``wind_of_k(k)``; returns {k: due's problem} where not None."""
    due = {}
    for k in ks:
        session.steps.t_s = k * DT
        roll, pitch, yaw = _hover_attitude(law, wind_of_k(k))
        session.view.attitude = codec.Attitude(
            t_s=k * DT, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw
        )
        est = StateEstimate(
            t_s=k * DT, p_ne_m=np.array([45.0, -7.5]), v_ne_mps=np.zeros(2),
            drift_ne_mps=np.zeros(2), down_m=-30.0,
        )  # fmt: skip
        watch.sample(k, est)
        p = watch.due(k, est, from_slot(k))
        if p is not None:
            due[k] = p
    return due


def test_a_moved_wind_asks_once_per_interval_with_its_envelope():
    m, learner, session, watch = _setup()
    law = drag_law_for(m)
    w = np.array(wind_ne_mps(4.0, 120.0))
    due = _fly(watch, session, law, lambda k: w, range(400))
    first = min(due)
    # not before the window is (nearly) full, then at once (planned for still air: 4 m/s moved)
    assert first * DT == pytest.approx(0.9 * WINDOW_S + 1.0, abs=0.25)
    assert len(due) == 1  # the plan's wind is now the estimate: no second ask in steady air
    p = due[first]
    e = watch.requests[0]["estimated"]
    assert math.dist(e["wind_ne_mps"], w) < 0.01 and e["gust_mps"] < 0.01
    # independent: the envelope of that wind from the mission's own (still-air) bounds
    env = wind_envelope(
        vmax_mps=learner.first_problem.vmax_mps, accel_max_mps2=learner.first_problem.accel_max_mps2,
        wind_ne_mps=w, drag=law, tilt_max_rad=math.radians(30.0),
    )  # fmt: skip
    assert p.vmax_mps == pytest.approx(env.vmax_mps, abs=0.01)
    assert p.wind_ne_mps == pytest.approx(tuple(w), abs=0.01)
    assert learner.planned_wind_ne_mps == pytest.approx(tuple(w), abs=0.01)
    assert session.events and session.events[0].startswith("wind moved: 4.00 m/s from 120 deg")
    assert watch.facts()["wind_replans"] == 1


def test_below_the_threshold_nothing_and_a_lull_keeps_its_allowance():
    m, learner, session, watch = _setup(threshold=1.0)
    law = drag_law_for(m)
    strong, lull = np.array(wind_ne_mps(4.0, 120.0)), np.array(wind_ne_mps(3.5, 120.0))
    learner.planned_wind_ne_mps = tuple(strong)  # the plan is for 4 m/s
    # the hover saw 4 m/s: the long mean since then
    hover = HoverWind(law)
    for _ in range(200):
        hover.add_attitude(*_hover_attitude(law, strong), (0.0, 0.0))
    learner.hover = hover
    assert _fly(watch, session, law, lambda k: lull, range(300)) == {}  # 0.5 m/s: below 1
    lull = np.array(wind_ne_mps(2.5, 120.0))  # 1.5 m/s weaker: asks
    due = _fly(watch, session, law, lambda k: lull, range(300, 600))
    k0 = min(due)
    entry = watch.requests[0]
    assert entry["moved_mps"] > 1.0
    # the allowance covers the lull: the window's spread plus how far its mean is below the
    # long mean (the hover's 4 m/s samples and the weaker ones since)
    long = float(np.hypot(*entry["long_mean_ne_mps"]))
    e = entry["estimated"]
    assert long > e["speed_mps"] + 0.5
    allowance = e["gust_mps"] + long - e["speed_mps"]
    assert entry["gust_allowance_mps"] == pytest.approx(allowance, abs=1e-3)
    # independent: the envelope of a steady wind of |w| + GUST_MARGIN allowance
    strength = e["speed_mps"] + GUST_MARGIN * allowance
    env = wind_envelope(
        vmax_mps=8.0, accel_max_mps2=4.0, wind_ne_mps=(strength, 0.0), drag=law,
        tilt_max_rad=math.radians(30.0),
    )  # fmt: skip
    assert due[k0].vmax_mps == pytest.approx(env.vmax_mps, abs=1e-3)
    assert all(
        b - a >= MIN_INTERVAL_S / DT - 1 for a, b in zip(sorted(due), sorted(due)[1:], strict=False)
    )


def test_an_end_out_of_reach_gives_up_the_margins():
    m, learner, session, watch = _setup()
    law = drag_law_for(m)
    w = np.array(wind_ne_mps(6.0, 120.0))
    # from slot 100 of 120 at (45, -7.5): 100 m to the end in 9.5 s needs > 10 m/s, beyond even
    # the top air speed less the wind
    due = _fly(watch, session, law, lambda k: w, range(300), from_slot=lambda k: 100)
    assert due == {}
    assert watch.requests[0]["outcome"].startswith(
        "no problem in that wind (the end is out of reach"
    )
    # from slot 60 (29.5 s left, 3.6 m/s needed): the air-speed margin's envelope reaches it
    _, learner, session, watch = _setup()
    due = _fly(watch, session, law, lambda k: w, range(300), from_slot=lambda k: 60)
    (p,) = due.values()
    assert 3.6 <= p.vmax_mps
