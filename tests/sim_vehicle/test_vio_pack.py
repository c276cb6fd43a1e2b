"""The frame packer (mavlink_wire/pack.py) against pymavlink's own ``pack``: byte for byte, for
every message of the dialect (the ones the vehicle sends among them) with random field values,
random sequence numbers and source ids, trailing zeros (trimmed to at least one byte), NaN and
-0.0, full and short strings, and the constructor's defaults for fields left out."""

from __future__ import annotations

import inspect
import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_wire import FramePacker, FrameParser

PACKER = FramePacker(mavlink.mavlink_map)
# What sim_vehicle/mavlink_server.py sends (streams, replies, texts, parameters, FTP NAKs).
VEHICLE_SENDS = (
    "HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
    "ATTITUDE", "EXTENDED_SYS_STATE", "HOME_POSITION", "SIM_STATE", "POSITION_TARGET_LOCAL_NED",
    "WIND", "AUTOPILOT_VERSION", "COMMAND_ACK", "STATUSTEXT", "TIMESYNC", "MESSAGE_INTERVAL",
    "FILE_TRANSFER_PROTOCOL", "PARAM_VALUE",
)  # fmt: skip


def _scalar(rng: random.Random, ftype: str, zeros: float):
    if ftype in ("float", "double"):
        x = rng.choice([0.0, -0.0, math.inf, -math.inf, math.nan, 1e-40, rng.uniform(-1e6, 1e6)])
        return x if rng.random() > zeros else 0.0
    if ftype == "char":
        return bytes((rng.randint(1, 127),))
    if rng.random() < zeros:
        return 0
    lo, hi = _int_range(ftype)
    return rng.choice([lo, hi, rng.randint(lo, hi)])


def _int_range(ftype: str) -> tuple[int, int]:
    """uint8_t -> (0, 255), int16_t -> (-32768, 32767), ... (uint8_t_mavlink_version too)."""
    bits = int(ftype.removeprefix("u").removeprefix("int").split("_")[0])
    if ftype.startswith("u"):
        return 0, 2**bits - 1
    return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1


def _fields(rng: random.Random, mc, zeros: float) -> list:
    """Random constructor arguments (declared order) for message class ``mc``."""
    out = []
    for name, ftype in zip(mc.fieldnames, mc.fieldtypes, strict=True):
        n = mc.array_lengths[mc.ordered_fieldnames.index(name)]
        if n == 0:
            out.append(_scalar(rng, ftype, zeros))
        elif ftype == "char":  # a string: empty, short, full, or longer (struct cuts it)
            k = rng.choice([0, 1, rng.randint(0, n), n, n + 3])
            out.append(bytes(rng.randint(32, 126) for _ in range(k)))
        else:
            out.append([_scalar(rng, ftype, zeros) for _ in range(n)])
    return out


def _pymavlink(mc, fields, seq: int, sysid: int, compid: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return mc(*fields).pack(mav)


def test_the_vehicles_messages_are_in_the_dialect():
    names = {mc.msgname for mc in mavlink.mavlink_map.values()}
    assert set(VEHICLE_SENDS) <= names


@pytest.mark.parametrize("msg_id", sorted(mavlink.mavlink_map))
def test_every_message_packs_to_pymavlinks_bytes(msg_id):
    mc = mavlink.mavlink_map[msg_id]
    rng = random.Random(msg_id)
    rounds = 60 if mc.msgname in VEHICLE_SENDS else 8
    for k in range(rounds):
        zeros = (0.0, 0.3, 0.9, 1.0)[k % 4]  # 1.0: an all-zero payload, trimmed to one byte
        fields = _fields(rng, mc, zeros)
        seq, sysid, compid = rng.randint(0, 255), rng.randint(0, 255), rng.randint(0, 255)
        want = _pymavlink(mc, fields, seq, sysid, compid)
        got = PACKER.frame(msg_id, seq, sysid, compid, *fields)
        assert got == want, (mc.msgname, fields)
        # and it is a frame: the length byte says how long, the CRC checks (parser's view)
        assert len(got) == 10 + got[1] + 2


def test_trailing_zeros_are_trimmed_to_one_byte_as_pymavlink_does():
    ack = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
    frame = PACKER.frame(ack, 0, 1, 1, 0, 0, 0, 0, 0, 0)
    assert frame[1] == 1 and frame[10] == 0  # one zero byte of payload
    assert frame == _pymavlink(mavlink.mavlink_map[ack], [0] * 6, 0, 1, 1)
    full = PACKER.frame(ack, 0, 1, 1, 31010, 0, 0, 7, 255, 190)
    assert full[1] == struct.calcsize("<HBBiBB")


def test_fields_left_out_take_the_constructors_defaults():
    """AUTOPILOT_VERSION's uid2 and STATUSTEXT's id / chunk_seq are extensions with defaults."""
    sv = mavlink.mavlink_map[mavlink.MAVLINK_MSG_ID_STATUSTEXT]
    assert PACKER.frame(253, 5, 1, 1, 4, b"Lockstep resumed") == _pymavlink(
        sv, [4, b"Lockstep resumed"], 5, 1, 1
    )
    av = mavlink.mavlink_map[mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION]
    args = [0xE4FF, 0x04050701, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1]
    assert PACKER.frame(av.id, 9, 1, 1, *args) == _pymavlink(av, args, 9, 1, 1)


def test_the_encode_functions_take_the_constructors_arguments():
    """The vehicle's Outgoing holds a *_encode function's arguments and the signing path builds
    the message with the class itself: the two take the same arguments with the same defaults
    (HEARTBEAT's encode alone defaults mavlink_version to 3; the vehicle passes it)."""
    differ = []
    for mc in mavlink.mavlink_map.values():
        enc = getattr(mavlink.MAVLink, mc.msgname.lower() + "_encode")
        a = [(p.name, p.default) for p in list(inspect.signature(enc).parameters.values())[1:]]
        b = [
            (p.name, p.default)
            for p in list(inspect.signature(mc.__init__).parameters.values())[1:]
        ]
        if a != b:
            differ.append(mc.msgname)
    assert differ == ["HEARTBEAT"]


def test_packed_frames_parse_back_to_the_fields():
    """Round trip through the other half of mavlink_wire and through pymavlink."""
    parser = FrameParser(mavlink.mavlink_map)
    rng = random.Random(7)
    for name in VEHICLE_SENDS:
        mc = next(m for m in mavlink.mavlink_map.values() if m.msgname == name)
        fields = _fields(rng, mc, 0.3)
        frame = PACKER.frame(mc.id, 3, 1, 1, *fields)
        mav = mavlink.MAVLink(None)
        (msg,) = mav.parse_buffer(frame)
        assert msg.get_type() == name
        if parser.supports(mc.id):
            (light,) = parser.parse(frame)
            assert repr(light.to_dict()) == repr(msg.to_dict())  # NaN-safe, bit-faithful reprs


def test_unknown_ids_are_refused():
    with pytest.raises(KeyError):
        PACKER.frame(40_000, 0, 1, 1)
