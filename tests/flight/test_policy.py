"""The pure tick policy (``flight.policy``): mode abort, hold and its timer, the speed clip and
the altitude loop, and the settling rule, each against numbers worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.flight import (
    ControlOutput,
    FlightConfig,
    FlightStatus,
    Pacing,
    StateEstimate,
    TickPolicy,
    settled,
)

CFG = FlightConfig(
    pacing=Pacing.LOCKSTEP,
    altitude_m=20.0,
    vmax_mps=10.0,
    climb_mps=2.0,
    altitude_gain_per_s=0.5,
    degraded_hold_s=3.0,
    settle_tol_m=2.0,
    settle_timeout_s=5.0,
)


def estimate(*, p=(0.0, 0.0), v=(0.0, 0.0), down_m=-20.0, status="ok") -> StateEstimate:
    return StateEstimate(
        t_s=0.0,
        p_ne_m=np.array(p, float),
        v_ne_mps=np.array(v, float),
        drift_ne_mps=np.zeros(2),
        down_m=down_m,
        status=status,
    )


def command_of(v_ne):
    calls = []

    def command(est):
        calls.append(est)
        return ControlOutput(v_cmd_ne_mps=np.array(v_ne, float))

    return command, calls


def test_out_of_guided_aborts_mode_changed_and_sends_nothing_moving():
    command, calls = command_of((1.0, 0.0))
    d = TickPolicy(CFG).decide(t_s=5.0, mode="LOITER", estimate=estimate(), command=command)
    assert d.abort == (FlightStatus.MODE_CHANGED, "the vehicle left GUIDED (now LOITER)")
    assert not calls and np.all(d.v_cmd_ned_mps == 0.0) and d.held


def test_the_command_is_clipped_to_vmax_keeping_its_direction():
    command, _ = command_of((30.0, 40.0))  # 50 m/s, 5 x vmax
    d = TickPolicy(CFG).decide(t_s=0.0, mode="GUIDED", estimate=estimate(), command=command)
    assert d.abort is None and not d.held and not d.hold_started
    assert d.v_cmd_ned_mps[:2] == pytest.approx([6.0, 8.0])
    assert np.hypot(*d.v_cmd_ned_mps[:2]) == pytest.approx(CFG.vmax_mps)


def test_a_command_within_vmax_is_sent_as_is():
    command, calls = command_of((3.0, -4.0))
    est = estimate()
    d = TickPolicy(CFG).decide(t_s=0.0, mode="GUIDED", estimate=est, command=command)
    assert calls == [est] and list(d.v_cmd_ned_mps[:2]) == [3.0, -4.0]
    assert d.control is not None and list(d.control.v_cmd_ne_mps) == [3.0, -4.0]


@pytest.mark.parametrize(
    ("down_m", "v_down_mps"),
    [
        (-20.0, 0.0),  # at 20 m: nothing to correct
        (-18.0, -1.0),  # 2 m low: climb at 0.5/s * 2 m = 1 m/s (NED: up is negative)
        (-10.0, -2.0),  # 10 m low: 5 m/s wanted, clipped to climb_mps
        (-30.0, 2.0),  # 10 m high: descend, clipped the same
    ],
)
def test_the_altitude_loop_is_proportional_and_clipped(down_m, v_down_mps):
    command, _ = command_of((0.0, 0.0))
    d = TickPolicy(CFG).decide(
        t_s=0.0, mode="GUIDED", estimate=estimate(down_m=down_m), command=command
    )
    assert d.v_cmd_ned_mps[2] == pytest.approx(v_down_mps)


def test_without_an_estimate_it_holds_at_the_mission_altitude():
    command, calls = command_of((5.0, 0.0))
    d = TickPolicy(CFG).decide(t_s=1.0, mode="GUIDED", estimate=None, command=command)
    assert not calls and d.held and d.hold_started and d.control is None
    assert list(d.v_cmd_ned_mps) == [0.0, 0.0, 0.0]  # no horizontal speed, no climb


def test_the_hold_timer_aborts_after_degraded_hold_s_and_resets_on_a_good_estimate():
    policy = TickPolicy(CFG)
    command, _ = command_of((1.0, 0.0))
    bad = estimate(status="degraded")
    first = policy.decide(t_s=10.0, mode="GUIDED", estimate=bad, command=command)
    assert first.hold_started and first.held and first.abort is None
    later = policy.decide(t_s=13.0, mode="GUIDED", estimate=bad, command=command)
    assert not later.hold_started and later.abort is None  # 3 s: not more than the hold
    over = policy.decide(t_s=13.1, mode="GUIDED", estimate=bad, command=command)
    assert over.abort == (FlightStatus.ESTIMATOR_DEGRADED, "no usable position estimate for 3 s")
    # a usable estimate in between resets the timer: a new hold starts from its own time
    policy = TickPolicy(CFG)
    policy.decide(t_s=10.0, mode="GUIDED", estimate=bad, command=command)
    good = policy.decide(t_s=12.0, mode="GUIDED", estimate=estimate(), command=command)
    assert not good.held and policy.degraded_since_s is None
    again = policy.decide(t_s=14.0, mode="GUIDED", estimate=bad, command=command)
    assert again.hold_started and again.abort is None
    assert policy.decide(t_s=17.0, mode="GUIDED", estimate=bad, command=command).abort is None


END = np.array([100.0, 50.0, 0.0, 0.0])


def test_settled_within_the_tolerance_and_slow():
    close_slow = estimate(p=(101.2, 51.5), v=(0.3, 0.4))  # 1.92 m off, 0.5 m/s
    assert settled(ticks_after=3, cfg=CFG, estimate=close_slow, end_ref=END) == (True, False)
    far = estimate(p=(101.3, 51.6), v=(0.0, 0.0))  # 2.02 m off
    assert settled(ticks_after=3, cfg=CFG, estimate=far, end_ref=END) == (False, False)
    fast = estimate(p=(100.0, 50.0), v=(0.7, 0.8))  # on the point, 1.06 m/s
    assert settled(ticks_after=3, cfg=CFG, estimate=fast, end_ref=END) == (False, False)
    assert settled(ticks_after=3, cfg=CFG, estimate=None, end_ref=END) == (False, False)


def test_settling_times_out_after_settle_timeout_s():
    far = estimate(p=(0.0, 0.0))
    assert settled(ticks_after=49, cfg=CFG, estimate=far, end_ref=END) == (False, False)
    assert settled(ticks_after=50, cfg=CFG, estimate=far, end_ref=END) == (True, True)  # 5 s
