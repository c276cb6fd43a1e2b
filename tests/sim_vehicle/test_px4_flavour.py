"""sim-vehicle's PX4 flavour: identity and modes, parameters, the OFFBOARD rules and failsafe over
UDP (lockstep, so every time is exact), the velocity response against the real SITL's recorded
step test, and the signing refusals (vehicle and ground station).

The expected values are the real PX4 SITL's, measured by tools/px4_sequence.py
(tests/data/px4/sequence_real.json) and in ../shared/px4-sitl/README.md, not this code's.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from sim_vehicle_harness import Gcs, free_udp_port

from sim_vehicle import cli
from sim_vehicle.modes import ARDUCOPTER, PX4, Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.px4_params import PX4_VIEW
from sim_vehicle.px4_response import Px4VelocityResponse
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint
from sim_vehicle.simulation import Simulation

DATA = Path(__file__).resolve().parents[1] / "data" / "px4" / "sequence_real.json"
HOLD, OFFBOARD, POSCTL, LAND_MODE, TAKEOFF = (
    0x03040000,
    0x00060000,
    0x00030000,
    0x06040000,
    0x02040000,
)


def test_px4_custom_modes_and_base_mode_as_the_sitl_sends_them():
    assert PX4.number(Mode.LOITER) == HOLD  # boots in AUTO.LOITER
    assert PX4.boot_mode == Mode.LOITER and PX4.autopilot == 12
    assert PX4.number(Mode.GUIDED) == OFFBOARD and PX4.number(Mode.TAKEOFF) == TAKEOFF
    assert PX4.number_from_command(4, 6) == LAND_MODE  # DO_SET_MODE param2 main, param3 sub
    assert PX4.mode_from_number(POSCTL) == Mode.POSHOLD
    assert PX4.mode_from_number(4) is None  # ArduCopter's GUIDED is no PX4 mode
    # measured: 0x1d disarmed in Hold, 0x9d armed in AUTO, 0x91 armed OFFBOARD
    assert PX4.base_mode(Mode.LOITER, False) == 0x1D
    assert PX4.base_mode(Mode.TAKEOFF, True) == 0x9D
    assert PX4.base_mode(Mode.GUIDED, True) == 0x91
    assert PX4.system_status(airborne=False, failsafe=False, armed=False, ready=False) == 0
    assert PX4.system_status(airborne=False, failsafe=False, armed=True) == 4  # ACTIVE armed
    # ArduCopter's numbers and bits unchanged
    assert ARDUCOPTER.number(Mode.GUIDED) == 4 and ARDUCOPTER.base_mode(Mode.GUIDED, True) == 217
    assert ARDUCOPTER.mode_from_number(TAKEOFF) is None and ARDUCOPTER.mode_from_number(100) is None


def test_px4_parameters_are_px4s_names_over_the_internal_table():
    real = json.loads(DATA.read_text())["params"]
    p = ParamStore(view=PX4_VIEW)
    for name, value in real.items():  # the defaults the real SITL reports
        if name.startswith(("MPC_", "MIS_", "COM_")):
            assert p[name] == pytest.approx(value, abs=1e-4), name
    assert p.index_of("WPNAV_SPEED") == -1 and p.index_of("MPC_XY_VEL_MAX") == 0
    assert "SIM_WIND_SPD" in set(p.names())
    p.set("MPC_TILTMAX_AIR", 60.0)
    p.set("MPC_Z_V_AUTO_UP", 5.0)
    assert p["ANGLE_MAX"] == 6000 and p["WPNAV_SPEED_UP"] == 500.0
    with pytest.raises(ValueError, match="MPC_XY_VEL_MAX"):
        p.set("MPC_XY_VEL_MAX", 50.0)


def _fly_steps(steps: np.ndarray, params: dict | None = None) -> np.ndarray:
    """The real SITL's step commands (sim time, commanded north m/s) flown in-process from a
    hover at 20 m; the north velocity at the real samples' times."""
    ps = ParamStore({"SIM_GPS1_DISABLE": 1, **(params or {})}, view=PX4_VIEW)
    sim = Simulation(ps, flavour=PX4, response=Px4VelocityResponse(ps))
    ap = sim.autopilot
    assert ap.arm(True, False, 0.0, sim.state) == 0
    assert ap.takeoff(20.0, 0.0, sim.state) == 0
    while ap.mode != Mode.LOITER:
        sim.tick()
    for _ in range(200):
        sim.tick()

    def sp(v: float):
        req = SetpointRequest(frame=1, type_mask=3527, vx_mps=v)
        return decode_setpoint(req, p_ned_m=sim.state.p_ned_m, yaw_rad=sim.state.yaw_rad)

    ap.setpoint(sp(0.0), sim.t_s, sim.state)
    assert ap.set_mode(OFFBOARD, sim.t_s, sim.state) == 0
    t = steps[:, 0] - steps[0, 0]
    out = []
    for i in range(int(t[-1] * 100) + 1):
        c = steps[min(np.searchsorted(t, i * 0.01, side="right") - 1, len(steps) - 1), 1]
        if i % 10 == 0:  # 10 Hz, as the tool sent them
            ap.setpoint(sp(float(c)), sim.t_s, sim.state)
        sim.tick()
        out.append(sim.state.v_ned_mps[0])
    return np.interp(t, np.arange(1, len(out) + 1) * 0.01, out)


@pytest.mark.parametrize(
    ("record", "params", "rms_max"),
    [
        ("sequence_real.json", {}, 0.25),  # the identification run: 0.19 m/s
        ("sequence_real_2.json", {}, 0.25),  # held out: another run of the same sequence
        # held out: MPC_TILTMAX_AIR 60, MPC_XY_VEL_MAX 20 (top speed 16.9 m/s): 0.29 m/s
        ("sequence_real_tilt60.json", {"MPC_TILTMAX_AIR": 60.0, "MPC_XY_VEL_MAX": 20.0}, 0.35),
    ],
)
def test_offboard_velocity_response_matches_the_real_sitl_step_test(record, params, rms_max):
    rec = json.loads((DATA.parent / record).read_text())
    assert rec["set_params"] == params
    steps = np.array([(s[0], s[1], s[2]) for s in rec["steps"]])
    v = _fly_steps(steps, params)
    rms = math.sqrt(float(np.mean((v - steps[:, 2]) ** 2)))
    assert rms < rms_max, rms  # PX4's nominal gains without the lag: 0.73 m/s on the first
    thirty = steps[:, 1] == 30.0
    assert v[thirty].max() == pytest.approx(steps[thirty, 2].max(), rel=0.02)  # 9.87, 16.87 m/s
    five = np.flatnonzero(steps[:, 1] == 5.0)[-1]
    # 4.39 m/s after 10 s at 5 m/s on the SITL; the model: 4.61 (its integrator is faster)
    assert abs(v[five] - steps[five, 2]) < 0.3


@pytest.fixture
def px4_vehicle():
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_vehicle", "--flavour", "px4", "--clock", "lockstep",
         "--out", f"127.0.0.1:{port}", "--lockstep-timeout", "600"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    gcs = Gcs(port)
    try:
        assert gcs.wait("HEARTBEAT", 10.0) is not None
        yield gcs
    finally:
        gcs.close()
        proc.terminate()
        proc.wait(10)


def _hb(msgs):
    return [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]


def _run(gcs: Gcs, seconds: float, setpoint_v: float | None = None):
    """Step `seconds` of sim time in 0.1 s steps (a velocity setpoint before each if given)."""
    out = []
    for _ in range(round(seconds * 10)):
        if setpoint_v is not None:
            gcs.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 3527, 0, 0, 0, setpoint_v, 0, 0, 0, 0, 0, 0, 0
            )
        out += gcs.step(0.1)
    return out


def test_px4_sequence_over_udp(px4_vehicle):
    """The real SITL's sequence (tools/px4_sequence.py): ACK results, modes, system_status."""
    gcs = px4_vehicle
    msgs = _run(gcs, 1.0)
    hb = _hb(msgs)
    assert (hb.autopilot, hb.custom_mode, hb.system_status) == (12, HOLD, 0)  # UNINIT at boot
    msgs = _run(gcs, 3.5)
    assert _hb(msgs).system_status == 3  # STANDBY once ready (3.95 s on the SITL)
    assert {m.get_type() for m in msgs} >= {"ATTITUDE_QUATERNION", "VFR_HUD", "ALTITUDE"}
    assert "SIM_STATE" not in {m.get_type() for m in msgs}  # PX4 has no truth on this link
    ack, _ = gcs.command(176, 1, 6, 0)
    assert ack.result == 0  # OFFBOARD disarmed without setpoints: accepted ...
    ack, _ = gcs.command(400, 1)
    assert ack.result == 1  # ... and arming in it TEMPORARILY_REJECTED
    assert _hb(_run(gcs, 1.0)).system_status == 0  # not armable: UNINIT, as the SITL
    assert gcs.command(176, 1, 4, 3)[0].result == 0  # Hold
    assert gcs.command(400, 1)[0].result == 0
    ack, _ = gcs.command(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert ack.result == 0  # param7 NaN: MIS_TAKEOFF_ALT (2.5 m)
    msgs = _run(gcs, 1.0)
    assert _hb(msgs).custom_mode == TAKEOFF and _hb(msgs).base_mode == 0x9D
    msgs = _run(gcs, 10.0)
    assert _hb(msgs).custom_mode == HOLD  # AUTO.LOITER after take-off
    alt = [m.relative_alt for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"][-1] / 1000
    assert abs(alt - 2.5) < 3 * 1.5  # GPS noise sigma 1.5 m
    assert gcs.command(176, 1, 6, 0)[0].result == 1  # OFFBOARD in the air without setpoints
    _run(gcs, 1.0, setpoint_v=0.0)
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3527, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0)
    assert gcs.command(176, 1, 6, 0)[0].result == 0
    msgs = _run(gcs, 1.0, setpoint_v=2.0)
    assert (_hb(msgs).custom_mode, _hb(msgs).base_mode) == (OFFBOARD, 0x91)
    steps = 0  # setpoints stop: the failsafe after COM_OF_LOSS_T (1 s; the SITL within 1.0 s)
    while not any(m.get_type() == "STATUSTEXT" and "Failsafe" in m.text for m in gcs.step(0.1)):
        steps += 1
        assert steps < 30
    assert steps in (9, 10)  # 1.0 s after the last setpoint, which came 0-0.1 s into its step
    msgs = _run(gcs, 1.2)
    assert (_hb(msgs).custom_mode, _hb(msgs).system_status) == (POSCTL, 5)
    assert gcs.command(21)[0].result == 0
    msgs = _run(gcs, 1.0)
    assert (_hb(msgs).custom_mode, _hb(msgs).system_status) == (LAND_MODE, 4)
    msgs = _run(gcs, 20.0)
    hb = _hb(msgs)
    assert not hb.base_mode & 128 and hb.custom_mode == OFFBOARD  # back to the last selected
    assert gcs.command(400, 1)[0].result == 1  # ... which is not armable


def test_px4_parameter_protocol_lists_px4_names(px4_vehicle):
    gcs = px4_vehicle
    gcs.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
    pv = gcs.wait("PARAM_VALUE", 5.0, cond=lambda m: m.param_id == "COM_OF_LOSS_T")
    assert pv.param_value == pytest.approx(1.0) and pv.param_count == len(PX4_VIEW.specs)
    gcs.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
    assert gcs.wait("PARAM_VALUE", 1.0, cond=lambda m: m.param_id == "WPNAV_SPEED") is None


def test_cli_flavour_errors_are_one_line(tmp_path, capsys):
    key = tmp_path / "key"
    key.write_text("0" * 64 + "\n")
    key.chmod(0o600)
    cases = (
        (["--flavour", "px4", "--signing-key-file", str(key)], "does not support MAVLink signing"),
        (["--flavour", "betaflight"], "--flavour 'betaflight': expected one of arducopter, px4"),
        (["--flavour", "px4", "--param", "WPNAV_SPEED=500"], "'WPNAV_SPEED': unknown name"),
        (["--param", "MPC_XY_VEL_MAX=5"], "'MPC_XY_VEL_MAX': unknown name"),
    )
    for argv, text in cases:
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert text in err and err.count("\n") == 1, err


def test_ground_station_refuses_a_signed_link_to_px4_in_one_line():
    """The ground station with a key hears a PX4 heartbeat (unsigned): one line naming PX4, not
    the generic 'telemetry is unsigned' mismatch."""
    from groundstation.link.mavlink_link import MavlinkLink, SigningMismatch

    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_vehicle", "--flavour", "px4", "--out", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", signing_key=bytes(range(32)))
    try:
        t0 = time.monotonic()
        with pytest.raises(SigningMismatch, match=r"PX4 .*does not support MAVLink signing"):
            while time.monotonic() - t0 < 10.0:
                link.poll(0.1)
    finally:
        link.close()
        proc.terminate()
        proc.wait(10)


def test_sih_display_link_carries_the_truth_at_25_hz():
    """--sih-out: HIL_STATE_QUATERNION (the true state) at 25 Hz to its own endpoint, and nothing
    else there, as PX4 SITL's SIH display link (to 19410+N)."""
    port, port_sih = free_udp_port(), free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_vehicle", "--flavour", "px4", "--clock", "lockstep",
         "--out", f"127.0.0.1:{port}", "--sih-out", f"127.0.0.1:{port_sih}",
         "--lockstep-timeout", "600"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    gcs, sih = Gcs(port), Gcs(port_sih)
    try:
        assert gcs.wait("HEARTBEAT", 10.0) is not None
        for _ in range(10):
            gcs.step(0.1)
        got = []
        while (m := sih.recv(0.3)) is not None:
            got.append(m)
        assert {m.get_type() for m in got} == {"HIL_STATE_QUATERNION"}
        t_us = [m.time_usec for m in got]
        assert len(t_us) >= 25 and all(
            b - a == 40_000 for a, b in itertools.pairwise(t_us[1:])
        )  # 1st: the 1st tick
        assert all(m.alt == got[0].alt and m.vz == 0 for m in got)  # at rest on the ground
    finally:
        gcs.close()
        sih.close()
        proc.terminate()
        proc.wait(10)
