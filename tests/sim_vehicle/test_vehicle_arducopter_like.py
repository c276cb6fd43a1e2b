"""--streams requested and --boot arducopter: what ArduCopter SITL does that a ground station can
notice (measured with tools/arducopter_steps.py, docs/vehicle.md), over real UDP in lockstep."""

from sim_vehicle_harness import GUIDED, running_vehicle

LOCAL_POSITION_NED = 32
PREARM = 0x10000000


def _types(msgs):
    return {m.get_type() for m in msgs}


def test_requested_streams_send_nothing_but_heartbeats_until_asked():
    with running_vehicle("--streams", "requested") as (_, gcs):
        got = []
        for _ in range(3):
            got += gcs.step(1.0)
        assert _types(got) <= {"HEARTBEAT", "STATUSTEXT"}, _types(got)
        assert sum(m.get_type() == "HEARTBEAT" for m in got) >= 2
        ack, _ = gcs.command(511, LOCAL_POSITION_NED, 100_000)
        assert ack.result == 0
        got = gcs.step(1.0)
        assert sum(m.get_type() == "LOCAL_POSITION_NED" for m in got) == 10
        assert "GLOBAL_POSITION_INT" not in _types(got)  # only what was asked for
        gcs.mav.request_data_stream_send(1, 1, 6, 5, 1)  # POSITION group at 5 Hz (MAVProxy)
        gcs.step(0.2)
        got = gcs.step(1.0)
        assert sum(m.get_type() == "GLOBAL_POSITION_INT" for m in got) == 5


def test_default_streams_unchanged():
    with running_vehicle() as (_, gcs):
        got = gcs.step(1.0)
        assert {"GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "SYS_STATUS"} <= _types(got)


def test_arducopter_boot_timeline():
    with running_vehicle("--boot", "arducopter") as (_, gcs):
        ack, _ = gcs.command(176, 1, GUIDED)  # accepted, then overridden at "ArduPilot Ready"
        assert ack.result == 0
        got = gcs.step(1.0)
        assert [m.custom_mode for m in got if m.get_type() == "HEARTBEAT"][-1] == GUIDED
        got += gcs.step(1.0) + gcs.step(1.0)
        assert "ArduPilot Ready" in [m.text for m in got if m.get_type() == "STATUSTEXT"]
        assert [m.custom_mode for m in got if m.get_type() == "HEARTBEAT"][-1] == 0  # STABILIZE
        ack, _ = gcs.command(176, 1, GUIDED)
        assert ack.result == 0
        for _ in range(7):
            got += gcs.step(1.0)
        assert not {"GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HOME_POSITION"} & _types(got)
        assert all(
            not m.onboard_control_sensors_health & PREARM
            for m in got
            if m.get_type() == "SYS_STATUS"
        )
        ack, _ = gcs.command(410)  # no home yet: FAILED, as ArduCopter
        assert ack.result == 4
        ack, before = gcs.command(400, 1)
        assert ack.result == 4
        got = before
        for _ in range(11):  # to 21 s: origin and home
            got += gcs.step(1.0)
        texts = [m.text for m in got if m.get_type() == "STATUSTEXT"]
        assert "PreArm: Need Position Estimate" in texts and "EKF3 IMU0 origin set" in texts
        assert "HOME_POSITION" in _types(got) and "GLOBAL_POSITION_INT" in _types(got)
        ack, _ = gcs.command(410)
        assert ack.result == 0
        ack, _ = gcs.command(400, 1)
        assert ack.result == 4  # position estimate not yet usable
        got = []
        for _ in range(21):  # to 42 s
            got += gcs.step(1.0)
        assert "EKF3 IMU0 is using GPS" in [m.text for m in got if m.get_type() == "STATUSTEXT"]
        last = [m for m in got if m.get_type() == "SYS_STATUS"][-1]
        assert last.onboard_control_sensors_health & PREARM
        ack, _ = gcs.command(400, 1)
        assert ack.result == 0


def test_bad_flag_values_are_one_line_exit_2():
    import subprocess
    import sys

    for flag, value in (("--streams", "some"), ("--boot", "slow")):
        r = subprocess.run(
            [sys.executable, "-m", "sim_vehicle", flag, value],
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and flag in lines[0] and value in lines[0], r.stderr
