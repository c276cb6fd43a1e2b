"""Exhaustive table: mode x armed x landed x setpoint (frame, type_mask, values) -> effect.

The oracle below restates ArduCopter's rules independently of sim_vehicle.setpoint.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim_vehicle.autopilot import Autopilot
from sim_vehicle.dynamics import VehicleState
from sim_vehicle.modes import ARDUCOPTER, Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint

YAW = math.radians(30.0)
P_AIR = (10.0, -5.0, -20.0)
PRIOR_V = np.array([1.0, 0.0, 0.0])  # velocity target before the setpoint under test

FRAMES = (1, 7, 8, 9, 0, 6, 11)
MASKS = {
    "vel": 3527,  # 0xDC7
    "vel+yaw": 2503,  # 0x9C7 (MAVSDK)
    "vel+yawrate": 1479,  # 0x5C7
    "vel+force": 4039,  # 0xFC7 (MAVProxy)
    "vel-partial-pos-bit": 0xDC1,  # one position bit set -> the position group is ignored
    "pos": 0xDF8,
    "pos+vel": 0xDC0,
    "acc": 0xC3F,
    "force+acc": 0xE3F,
    "nothing": 0xFFF,
}
VALUES = ("ok", "nan", "absurd")


def _request(frame: int, mask: int, values: str) -> SetpointRequest:
    v = {"ok": 2.0, "nan": math.nan, "absurd": 2000.0}[values]
    pos = {"ok": 3.0, "nan": math.nan, "absurd": 2.0e6}[values]
    return SetpointRequest(
        frame=frame,
        type_mask=mask,
        x_m=pos,
        y_m=1.0,
        z_m=-4.0,
        vx_mps=v,
        vy_mps=-1.0,
        vz_mps=0.5,
        yaw_rad=0.2,
        yaw_rate_radps=0.1,
    )


def _vehicle(mode: Mode, armed: bool, landed: bool):
    ap = Autopilot(ParamStore())
    ground = VehicleState(p_ned_m=(0.0, 0.0, 0.0), yaw_rad=YAW, landed=True)
    air = VehicleState(p_ned_m=P_AIR, yaw_rad=YAW, landed=False)
    assert ap.set_mode(int(Mode.GUIDED), 0.0, ground) == 0
    assert ap.arm(True, False, 0.0, ground) == 0
    state = ground
    if not landed:
        assert ap.takeoff(20.0, 0.0, ground) == 0
        state = air
        assert (
            ap.setpoint(
                decode_setpoint(
                    SetpointRequest(frame=1, type_mask=3527, vx_mps=1.0), p_ned_m=P_AIR, yaw_rad=YAW
                ),
                0.0,
                air,
            )
            == "accepted"
        )
    assert ap.set_mode(int(mode), 0.0, state) == 0
    if not armed:
        ap.arm(False, True, 0.0, state)
    return ap, state


def _oracle(mode, armed, landed, frame, mask, values):
    """(outcome, expected velocity command or None when not a pure velocity target)."""
    if mode != Mode.GUIDED:
        return "ignored-mode", None
    if not armed or landed:
        return "ignored-landed", None
    if frame not in (1, 7, 8, 9):
        return "hold", np.zeros(3)
    pos_used = (mask & 0b111) == 0
    vel_used = (mask & 0b111000) == 0
    acc_used = (mask & 0b111000000) == 0
    if mask & (1 << 9) and acc_used:
        return "ignored", PRIOR_V
    if values != "ok" and (pos_used or vel_used):
        return "hold", np.zeros(3)
    if not pos_used and not vel_used:
        return "hold", np.zeros(3)
    if pos_used and not vel_used and acc_used:
        return "hold", np.zeros(3)
    if vel_used and not pos_used:
        c, s = math.cos(YAW), math.sin(YAW)
        vx, vy = (2.0, -1.0) if frame in (1, 7) else (c * 2.0 + s * 1.0, s * 2.0 - c * 1.0)
        return "accepted", np.array([vx, vy, 0.5])
    return "accepted", None


AC_MODES = sorted(ARDUCOPTER.numbers)  # the ArduCopter flavour's modes
CASES = list(itertools.product(AC_MODES, (False, True), (False, True), FRAMES, MASKS, VALUES))


def test_table_size():
    assert len(CASES) == 6 * 2 * 2 * 7 * 10 * 3


@pytest.mark.parametrize("mode", AC_MODES, ids=lambda m: m.name)
def test_setpoint_table(mode):
    for m, armed, landed, frame, mask_name, values in CASES:
        if m != mode:
            continue
        ap, state = _vehicle(m, armed, landed)
        mask = MASKS[mask_name]
        sp = decode_setpoint(_request(frame, mask, values), p_ned_m=state.p_ned_m, yaw_rad=YAW)
        got = ap.setpoint(sp, 0.5, state)
        want, v_expected = _oracle(m, armed, landed, frame, mask, values)
        case = (m.name, armed, landed, frame, mask_name, values)
        assert got == want, case
        texts = [t.text for t in ap.drain_texts()]
        assert any("rejected" in t for t in texts) == (want == "hold"), (case, texts)
        if v_expected is not None:
            c = ap.update(0.5, state)
            assert np.allclose(c.v_cmd_ned_mps, v_expected, atol=1e-9), (case, c.v_cmd_ned_mps)
        if want == "accepted" and "yaw" in mask_name:
            c = ap.update(0.5, state)
            if mask_name == "vel+yaw":
                want_yaw = 0.2 + (YAW if frame in (8, 9) else 0.0)
                assert c.yaw_target_rad == pytest.approx(want_yaw) and c.yaw_rate_cmd_radps is None
            else:
                assert c.yaw_rate_cmd_radps == pytest.approx(0.1)


def test_position_targets_in_offset_and_body_frames():
    for frame, expected in (
        (1, [3.0, 1.0, -4.0]),
        (7, np.add(P_AIR, [3.0, 1.0, -4.0])),
        (
            8,
            np.add(
                P_AIR, [3 * math.cos(YAW) - math.sin(YAW), 3 * math.sin(YAW) + math.cos(YAW), -4]
            ),
        ),
    ):
        sp = decode_setpoint(_request(frame, MASKS["pos"], "ok"), p_ned_m=P_AIR, yaw_rad=YAW)
        assert np.allclose(sp.p_ned_m, expected), frame


def test_velocity_times_out_to_zero_but_position_does_not():
    ap, state = _vehicle(Mode.GUIDED, True, False)
    sp = decode_setpoint(_request(1, MASKS["vel"], "ok"), p_ned_m=P_AIR, yaw_rad=YAW)
    assert ap.setpoint(sp, 10.0, state) == "accepted"
    assert np.allclose(ap.update(12.9, state).v_cmd_ned_mps, [2.0, -1.0, 0.5])
    assert np.allclose(ap.update(13.1, state).v_cmd_ned_mps, 0.0)  # GUID_TIMEOUT = 3 s
    assert ap.mode == Mode.GUIDED
    sp = decode_setpoint(_request(1, MASKS["pos"], "ok"), p_ned_m=P_AIR, yaw_rad=YAW)
    assert ap.setpoint(sp, 20.0, state) == "accepted"
    v_late = ap.update(100.0, state).v_cmd_ned_mps
    assert np.linalg.norm(v_late) > 1.0  # still flying to the position target
