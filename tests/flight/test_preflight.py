"""The pre-flight steps against a FakeLink: streams and their fallback, parameters set, verified
and restored, the limits refusal, readiness with progress lines, and the boot mode change."""

from __future__ import annotations

import pytest
from fakes import ACCEPTED, FakeLink
from test_statuses import Flight

from groundstation.flight import Envelope, FlightStatus
from groundstation.link import codec

ENVELOPE = Envelope(
    accel_mps2=("vehicle.accel_max_mps2", 4.0),
    climb_mps=("vehicle.climb_mps", 2.5),
    dt_s=("control.dt_s", 0.1),
)


def test_a_mission_above_the_vehicles_acceleration_is_refused_before_arming(tmp_path):
    f = Flight(tmp_path, envelope=ENVELOPE)  # 4 m/s^2 against WPNAV_ACCEL = 250
    out = f.fly()
    assert out.status is FlightStatus.REFUSED and out.status.exit_code == 2
    assert out.reason == (
        "vehicle.accel_max_mps2 = 4: above the vehicle's WPNAV_ACCEL = 250 cm/s^2 (2.5 m/s^2); "
        "lower it or set autopilot_params.WPNAV_ACCEL"
    )
    assert "arm" not in f.link.sent_kinds() and "land" not in f.link.sent_kinds()


def test_the_tilt_limit_and_climb_and_timeout_are_checked_too(tmp_path):
    f = Flight(
        tmp_path,
        envelope=ENVELOPE,
        autopilot_params=(("WPNAV_ACCEL", 500.0),),  # acceleration now allowed by WPNAV ...
    )
    out = f.fly()  # ... but g tan(30 deg) = 5.66 m/s^2 > 4: passes; so make the tilt bind
    assert out.status is FlightStatus.COMPLETED, out.reason
    f = Flight(
        tmp_path,
        envelope=ENVELOPE,
        autopilot_params=(("WPNAV_ACCEL", 500.0), ("ANGLE_MAX", 1500.0)),
    )
    out = f.fly()
    assert out.status is FlightStatus.REFUSED
    assert out.reason.startswith("vehicle.accel_max_mps2 = 4: above g tan(ANGLE_MAX) = 2.63 m/s^2")
    assert f.link.params["ANGLE_MAX"] == 3000.0  # restored after the refusal


def test_autopilot_params_are_set_verified_recorded_and_restored(tmp_path):
    f = Flight(tmp_path, autopilot_params=(("ANGLE_MAX", 4500.0), ("WPNAV_ACCEL", 500.0)))
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED
    ev = f.sink.texts()
    assert "param ANGLE_MAX: 3000 -> 4500" in ev and "param WPNAV_ACCEL: 250 -> 500" in ev
    assert ev.index("param WPNAV_ACCEL: 250 -> 500") < ev.index("pre-flight: arm done")
    assert ev.index("param WPNAV_ACCEL: restored 250") > ev.index("landing")
    assert f.link.params["WPNAV_ACCEL"] == 250.0 and f.link.params["ANGLE_MAX"] == 3000.0
    assert f.log.vehicle_limits["WPNAV_ACCEL"] == 500.0  # the limits read after setting


def test_a_parameter_the_vehicle_does_not_take_is_a_rejected_command(tmp_path):
    f = Flight(tmp_path, autopilot_params=(("WPNAV_ACCEL", 500.0),))
    f.link.param_set_refused = {"WPNAV_ACCEL"}
    out = f.fly()
    assert out.status is FlightStatus.COMMAND_REJECTED
    assert out.reason == "autopilot_params.WPNAV_ACCEL = 500: the vehicle kept 250"
    f = Flight(tmp_path, autopilot_params=(("NO_SUCH_PARAM", 1.0),))
    out = f.fly()
    assert out.reason == "autopilot_params.NO_SUCH_PARAM: the vehicle has no such parameter"


def test_streams_fall_back_to_request_data_stream_when_intervals_are_refused(tmp_path):
    f = Flight(tmp_path)
    f.link.interval_result = codec.AckResult.UNSUPPORTED
    f.link.streaming = set()  # nothing until asked, as ArduCopter on its SERIAL0
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    requests = [a for k, a in f.link.sent if k == "data_stream"]
    assert {a[0] for a in requests} == {codec.DataStream.EXTENDED_STATUS, codec.DataStream.POSITION}
    # A group request resets every message of the group: one per group, at the fastest rate its
    # messages need (GPS_RAW_INT at 5 Hz, not SYS_STATUS's 2 Hz or EXTENDED_SYS_STATE's 1 Hz).
    pre = requests[:2]
    assert sorted((int(g), r) for g, r in pre) == sorted(
        [(int(codec.DataStream.EXTENDED_STATUS), 5.0), (int(codec.DataStream.POSITION), 10.0)]
    )
    assert f.log.streams["GLOBAL_POSITION_INT"] == "data stream group"
    assert f.log.streams["SIM_STATE"] == "not available"
    assert any(
        ln.startswith("streams: REQUEST_DATA_STREAM for GLOBAL_POSITION_INT") for ln in f.lines
    )


def test_a_group_fallback_keeps_the_rate_of_the_groups_accepted_intervals(tmp_path):
    """SYS_STATUS's interval refused, GPS_RAW_INT's (same group, 5 Hz) accepted: the group
    request that SYS_STATUS falls back to resets GPS_RAW_INT too, so it asks for 5 Hz, not
    SYS_STATUS's 2 Hz (at 2 Hz the estimator starves over a lossy link)."""
    f = Flight(tmp_path)
    link: FakeLink = f.link
    inner = link.request_message_interval

    def picky(msg_id, interval_s):
        link.interval_result = (
            codec.AckResult.UNSUPPORTED if msg_id == codec.MsgId.SYS_STATUS else ACCEPTED
        )
        inner(msg_id, interval_s)

    link.request_message_interval = picky
    assert f.fly().status is FlightStatus.COMPLETED
    requests = [a for k, a in link.sent if k == "data_stream"]
    assert requests[0] == (int(codec.DataStream.EXTENDED_STATUS), 5.0)
    assert f.log.streams["GPS_RAW_INT"] == "interval 0.2 s"
    assert f.log.streams["SYS_STATUS"] == "data stream group"


def test_a_lost_interval_answer_is_asked_again_not_taken_for_a_refusal(tmp_path):
    f = Flight(tmp_path)
    link: FakeLink = f.link
    inner = link.request_message_interval
    unanswered = {codec.MsgId.GLOBAL_POSITION_INT}

    def lossy(msg_id, interval_s):  # the first answer for GLOBAL_POSITION_INT is lost
        link.interval_result = None if msg_id in unanswered else ACCEPTED
        unanswered.discard(msg_id)
        inner(msg_id, interval_s)

    link.request_message_interval = lossy
    assert f.fly().status is FlightStatus.COMPLETED
    asked = [a[0] for k, a in link.sent if k == "interval" and a[1] > 0]
    assert asked.count(codec.MsgId.GLOBAL_POSITION_INT) == 2
    assert not [a for k, a in link.sent if k == "data_stream"]
    assert f.log.streams["GLOBAL_POSITION_INT"] == "interval 0.1 s (asked 2 times)"


def test_a_silent_stream_is_requested_again(tmp_path):
    f = Flight(tmp_path)
    link: FakeLink = f.link
    inner = link.request_message_interval

    def forgetful(msg_id, interval_s):  # accepts GLOBAL_POSITION_INT the first time, sends none
        inner(msg_id, interval_s)
        if msg_id == codec.MsgId.GLOBAL_POSITION_INT and link.t_s == 0.0:
            link.streaming.discard(int(msg_id))

    link.request_message_interval = forgetful
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.log.streams["GLOBAL_POSITION_INT"] == "interval 0.1 s (asked 2 times)"
    asked = [
        (t, a[0])
        for (k, a), t in zip(link.sent, link.sent_at_s, strict=True)
        if k == "interval" and a[1] > 0
    ]
    again = [t for t, m in asked if m == codec.MsgId.GLOBAL_POSITION_INT]
    # asked again after one confirmation round: 3 x the slowest interval asked for (1 s) after
    # the last first request (each request waits for its ACK: one step of the vehicle's clock)
    last_first = max(t for t, m in asked if t < again[1])
    assert len(again) == 2 and again[1] == pytest.approx(last_first + 3.0 + 0.1, abs=0.15)


def test_ready_waits_for_the_ekf_and_the_prearm_checks_with_progress_lines(tmp_path):
    f = Flight(tmp_path)
    f.link.ekf_flags = codec.EKF_ATTITUDE | codec.EKF_CONST_POS_MODE  # no GPS yet
    f.link.ekf_ready_at_s = 23.0
    f.link.prearm_ok_at_s = 33.0  # the ready step starts at ~1.2 s (the streams' ACKs take steps)
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    waits = [ln for ln in f.lines if ln.startswith("waiting for")]
    assert waits == [
        "waiting for the EKF to use GPS: 10 s",
        "waiting for the EKF to use GPS: 20 s",
        "waiting for the pre-arm checks: 30 s",
    ]
    assert f.log.ready_s == pytest.approx(33.0, abs=0.15)
    assert f.link.first_sent_at_s("arm") >= 33.0


def test_guided_waits_for_the_boot_mode_change_to_be_over(tmp_path):
    f = Flight(tmp_path)  # ready at once: the uptime rule holds GUIDED back until 3 s
    assert f.fly().status is FlightStatus.COMPLETED
    assert f.link.first_sent_at_s("set_mode") == pytest.approx(3.0, abs=0.11)
    f = Flight(tmp_path)
    f.link._queue.append(codec.StatusText(severity=6, text="ArduPilot Ready"))
    assert f.fly().status is FlightStatus.COMPLETED
    # it said so: no wait beyond the pre-flight's own exchanges (each ACK: one step)
    assert f.link.first_sent_at_s("set_mode") < 3.0 - 1.0


def test_the_thrust_models_bound_is_checked_against_the_tilt_limit_not_wpnav_accel():
    """planner.model = "thrust" bounds the specific force |a + k (v - w)|, which the tilt caps
    (g tan(ANGLE_MAX)); WPNAV_ACCEL caps the kinematic acceleration ArduCopter's GUIDED shaping
    allows, which binds the "accel" model."""
    from groundstation.flight.limits import ARDUCOPTER, refusals

    params = {"WPNAV_ACCEL": 800.0, "ANGLE_MAX": 4500.0}  # 8 m/s^2; g tan 45 deg = 9.81 m/s^2
    base = dict(climb_mps=("vehicle.climb_mps", 5.0), dt_s=("control.dt_s", 0.1))
    thrust = Envelope(
        accel_mps2=("planner.accel_max_mps2", 9.0), accel_is_specific_force=True, **base
    )
    assert refusals(thrust, params, ARDUCOPTER) == []
    accel = Envelope(accel_mps2=("planner.accel_max_mps2", 9.0), **base)
    (line,) = refusals(accel, params, ARDUCOPTER)
    assert line.startswith("planner.accel_max_mps2 = 9: above the vehicle's WPNAV_ACCEL = 800")
    too_much = Envelope(
        accel_mps2=("planner.accel_max_mps2", 10.0), accel_is_specific_force=True, **base
    )
    (line,) = refusals(too_much, params, ARDUCOPTER)
    assert "above g tan(ANGLE_MAX) = 9.81 m/s^2" in line
