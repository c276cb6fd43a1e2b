"""Every FlightStatus, reached through the real flight core (preflight steps, tick policy, session,
landing rule) against a FakeLink with a fake wall clock: no vehicle process, no socket."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import FRAME, FakeClock, FakeLink, ListSink, StraightReference

from groundstation.adapters import GpsPassthrough, ProportionalTracker
from groundstation.flight import (
    FlightConfig,
    FlightLog,
    FlightStatus,
    Pacing,
    Session,
)
from groundstation.link import codec
from groundstation.wiring import fly_session

N_TICKS = 100  # a 10 s mission


class Flight:
    def __init__(self, tmp_path, **cfg):
        self.clock = FakeClock()
        self.link = FakeLink(self.clock)
        self.sink = ListSink()
        self.log = FlightLog()
        self.cfg = FlightConfig(**{"pacing": Pacing.LOCKSTEP, "altitude_m": 20.0, **cfg})
        self.session = Session(
            self.link, self.cfg, FRAME, self.sink, GpsPassthrough(), self.log, clock=self.clock
        )
        self.ref = StraightReference(N_TICKS)
        self.controller = ProportionalTracker(self.ref, kp_per_s=0.8)
        self.lines: list[str] = []
        self.tmp_path = tmp_path

    def fly(self, replanner=None):
        """The flight through fly_session; ``replanner``: a hook called at each mission tick."""
        return fly_session(
            self.session,
            self.controller,
            self.ref.state,
            N_TICKS,
            run_dir=self.tmp_path,
            say=self.lines.append,
            clock=self.clock,
            replanner=replanner,
        )

    def mission_ticks(self):
        return [t for t in self.sink.ticks if t.in_mission]


def test_completed_flies_the_reference_lands_and_disarms(tmp_path):
    f = Flight(tmp_path)
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED and out.reason == ""
    assert f.log.landed and f.log.disarmed
    assert not f.link.armed and f.link.p_ned_m[2] == 0.0
    # the named steps ran in order, then the mission
    ev = f.sink.texts()
    steps = [e for e in ev if e.startswith("pre-flight:")]
    assert steps == [
        f"pre-flight: {n} done"
        for n in (
            "connect",
            "streams",
            "params",
            "limits",
            "home",
            "ready",
            "mode",
            "arm",
            "take-off",
            "fixes",
            "control",
        )
    ]
    assert ev.index("mission start") < ev.index("mission end: settling on the end point")
    assert ev.index("mission end: settling on the end point") < ev.index("landing")
    # one setpoint per tick, the first N_TICKS in the mission, at 0.1 s of vehicle time
    ticks = f.sink.ticks
    assert len(f.mission_ticks()) == N_TICKS and len(ticks) > N_TICKS
    assert np.allclose(np.diff([t.t_s for t in ticks]), 0.1)
    # the perfect fake vehicle flies the reference: within 0.5 m at the end of the mission
    last = f.mission_ticks()[-1]
    assert np.hypot(*(last.truth_ned_m[:2] - last.ref[:2])) < 0.5
    # commands named, in the real order, and the link's counters reach the tick records
    kinds = f.link.sent_kinds()
    assert kinds.index("set_mode") < kinds.index("arm") < kinds.index("takeoff")
    assert kinds.index("takeoff") < kinds.index("velocity") < kinds.index("land")
    assert 0 < ticks[0].link_sent < ticks[-1].link_sent <= f.link.stats.sent_total
    assert 0 < ticks[0].link_received < ticks[-1].link_received


def test_vehicle_lost_when_sim_step_is_no_longer_acknowledged(tmp_path):
    f = Flight(tmp_path)
    f.link.step_ack_until_s = 12.0  # mid-mission (take-off ends near 2 s)
    wall0 = f.clock.t
    out = f.fly()
    assert out.status is FlightStatus.VEHICLE_LOST
    assert "did not acknowledge SIM_STEP within 2.0 s" in out.reason
    assert "land" not in f.link.sent_kinds()  # a lost vehicle is left to its failsafe
    assert f.clock.t - wall0 == pytest.approx(2.0, abs=0.2)  # found out on the wall clock


def test_vehicle_lost_when_no_heartbeat_arrives(tmp_path):
    f = Flight(tmp_path)
    f.link.heartbeats = False
    out = f.fly()
    assert out.status is FlightStatus.VEHICLE_LOST
    assert out.reason == "no vehicle heartbeat within 20 s"
    assert "set_mode" not in f.link.sent_kinds()


def test_command_rejected_names_the_command_result_and_status_text_and_lands(tmp_path):
    f = Flight(tmp_path)
    f.link.ack[codec.Cmd.COMPONENT_ARM_DISARM] = codec.AckResult.DENIED
    out = f.fly()
    assert out.status is FlightStatus.COMMAND_REJECTED
    assert out.reason == "arm: DENIED (PreArm: fake check failed)"
    assert "takeoff" not in f.link.sent_kinds()
    assert "land" in f.link.sent_kinds()  # the landing rule: a rejected command lands


def test_mode_changed_by_the_pilot_aborts_and_does_not_fight_them(tmp_path):
    f = Flight(tmp_path)
    f.link.mode_change_at_s = (8.0, "LOITER")
    out = f.fly()
    assert out.status is FlightStatus.MODE_CHANGED
    assert out.reason == "the vehicle left GUIDED (now LOITER)"
    assert "land" not in f.link.sent_kinds()  # the pilot keeps it
    assert 0 < len(f.mission_ticks()) < N_TICKS


def test_timeout_waiting_for_home_reports_progress_and_what_is_missing(tmp_path):
    f = Flight(tmp_path, ready_timeout_s=30.0)
    f.link.home_never = True
    out = f.fly()
    assert out.status is FlightStatus.TIMEOUT
    assert out.reason == "timed out after 30 s waiting for home (a 3D GPS fix)"
    progress = [ln for ln in f.lines if ln.startswith("waiting for home")]
    assert progress == [f"waiting for home (a 3D GPS fix): {s} s" for s in (10, 20)]
    # asked for home once per second of vehicle time, not once
    assert 25 <= f.link.sent_kinds().count("request_home") <= 32


def test_interrupted_mid_mission_lands_the_vehicle(tmp_path):
    f = Flight(tmp_path)
    inner = f.controller.command

    def command(k, est):
        if k == 30:
            f.session.request_interrupt()  # what the SIGINT handler does
        return inner(k, est)

    f.controller.command = command
    out = f.fly()
    assert out.status is FlightStatus.INTERRUPTED
    assert len(f.mission_ticks()) == 31  # acted on at the next step
    assert f.log.landed and f.log.disarmed
    assert out.status.exit_code == 130


def test_an_interrupt_after_the_last_step_is_reported_not_lost(tmp_path, monkeypatch):
    """Ctrl-C once the vehicle has landed and disarmed (here: while the parameters are put back,
    the loop's last words): no step is left to act on it, so fly_session reports it itself.
    A flight now lasts ~1 s, so this window is no longer rare (CI caught a Ctrl-C dropped)."""
    import groundstation.wiring as wiring

    f = Flight(tmp_path)
    restore = wiring.restore_params

    def restore_then_ctrl_c(session, **kw):
        restore(session, **kw)
        session.request_interrupt()

    monkeypatch.setattr(wiring, "restore_params", restore_then_ctrl_c)
    out = f.fly()
    assert out.status is FlightStatus.INTERRUPTED, out
    assert out.reason == "interrupted by the user after the flight had landed"
    assert f.log.landed and f.log.disarmed and not f.link.armed
    assert f"abort: interrupted: {out.reason}" in f.sink.texts()


def test_estimator_degraded_holds_then_aborts_after_the_hold_time_and_lands(tmp_path):
    f = Flight(tmp_path, degraded_hold_s=3.0)
    f.link.position_until_s = 6.0  # positions stop mid-mission
    out = f.fly()
    assert out.status is FlightStatus.ESTIMATOR_DEGRADED
    assert out.reason == "no usable position estimate for 3 s"
    held = [t for t in f.sink.ticks if t.held]
    # GpsPassthrough turns stale 1 s after the last position; then 3 s of hold, +1 tick
    assert len(held) == pytest.approx(31, abs=1)
    assert all(np.all(t.v_cmd_ned_mps[:2] == 0.0) for t in held)
    assert "hold: no usable estimate (zero velocity)" in f.sink.texts()
    assert any(e.startswith("abort: estimator_degraded") for e in f.sink.texts())
    assert "land" in f.link.sent_kinds()


def test_internal_error_lands_first_and_writes_the_traceback(tmp_path):
    f = Flight(tmp_path)

    def broken(k, est):
        if k == 20:
            raise ZeroDivisionError("a bug")
        return ProportionalTracker.command(f.controller, k, est)

    f.controller.command = broken
    out = f.fly()
    assert out.status is FlightStatus.INTERNAL_ERROR
    assert out.reason == "ZeroDivisionError: a bug"
    assert "ZeroDivisionError" in (tmp_path / "error.txt").read_text()
    assert f.log.landed and f.log.disarmed
    assert out.status.exit_code == 1


def test_the_landing_rule_on_the_status():
    lands = {s for s in FlightStatus if s.lands_vehicle}
    assert lands == {
        FlightStatus.TIMEOUT,
        FlightStatus.COMMAND_REJECTED,
        FlightStatus.ESTIMATOR_DEGRADED,
        FlightStatus.INTERRUPTED,
        FlightStatus.INTERNAL_ERROR,
    }
