"""The frame-by-frame parser (mavlink_wire/parse.py, shared by both processes) against pymavlink's own parser: the same
fields with the same values for every scalar-only message of the dialect, and None (pymavlink's
path) for anything that is not a clean datagram."""

from __future__ import annotations

import math
import os
import random
import struct

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

import mavlink_wire as wire

PARSER = wire.FrameParser(mavlink2.mavlink_map)
_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def _numeric_classes():
    """Messages of numbers: scalars and numeric arrays (no strings, no byte arrays)."""
    return [mc for mc in mavlink2.mavlink_map.values() if "s" not in mc.unpacker.format]


def _random_value(rng: random.Random, ftype: str):
    if ftype in ("float", "double"):
        x = rng.choice([0.0, -0.0, math.inf, -math.nan, 1e-40, rng.uniform(-1e6, 1e6)])
        return struct.unpack("<f", struct.pack("<f", x))[0] if ftype == "float" else x
    if rng.random() < 0.3:
        return 0  # zeros at the payload's end are trimmed by MAVLink 2
    lo, hi = _RANGES[ftype.replace("_mavlink_version", "")]
    return rng.randint(lo, hi)


def _value(rng: random.Random, mc, i: int):
    """A random value of field i (a list for an array field)."""
    n = mc.lengths[mc.orders[i]]
    if n == 1:
        return _random_value(rng, mc.fieldtypes[i])
    return [_random_value(rng, mc.fieldtypes[i]) for _ in range(n)]


def _pymavlink_parse(data: bytes):
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    return mav.parse_buffer(data) or []


def _same(a, b) -> bool:
    if isinstance(a, list) and isinstance(b, list):  # a numeric array
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)  # NaN and -0.0 bit for bit
    return type(a) is type(b) and a == b


def _frames(rng: random.Random, classes, n: int, sysid: int = 1, compid: int = 1):
    sender = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out = b""
    for _ in range(n):
        mc = rng.choice(classes)
        msg = mc(*(_value(rng, mc, i) for i in range(len(mc.fieldnames))))
        out += msg.pack(sender)
        sender.seq = (sender.seq + 1) % 256
    return out


def test_every_numeric_message_decodes_as_pymavlink_does():
    rng = random.Random(14)
    classes = _numeric_classes()
    assert len(classes) > 100
    arrays = [mc.msgname for mc in classes if sum(mc.lengths) != len(mc.lengths)]
    assert "HOME_POSITION" in arrays  # q: float[4]
    for mc in classes:  # each message alone, several times (random values, trimmed payloads)
        for _ in range(4):
            data = _frames(rng, [mc], 1)
            ours, theirs = PARSER.parse(data), _pymavlink_parse(data)
            assert ours is not None and len(ours) == len(theirs) == 1, mc.msgname
            a, b = ours[0], theirs[0]
            assert a.get_type() == b.get_type() and a.get_msgId() == b.get_msgId()
            assert (a.get_srcSystem(), a.get_srcComponent(), a.get_seq()) == (
                b.get_srcSystem(), b.get_srcComponent(), b.get_seq(),
            )  # fmt: skip
            for name in mc.fieldnames:
                assert _same(getattr(a, name), getattr(b, name)), (mc.msgname, name)


def test_datagrams_of_several_frames_keep_their_order():
    rng = random.Random(7)
    classes = _numeric_classes()
    for _ in range(200):
        data = _frames(rng, classes, rng.randint(1, 8), sysid=rng.randint(1, 254))
        ours, theirs = PARSER.parse(data), _pymavlink_parse(data)
        assert [m.get_type() for m in ours] == [m.get_type() for m in theirs]
        assert [m.get_seq() for m in ours] == [m.get_seq() for m in theirs]


def test_a_newer_dialects_longer_payload_is_cut_to_the_known_fields():
    """A frame longer than this dialect's message (extensions it does not know): pymavlink keeps
    the known length; so does the parser."""
    mc = mavlink2.MAVLink_command_ack_message
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    payload = mc(31010, 0, 7, 123, 255, 190).pack(sender)[10:-2] + b"\x01\x02\x03"
    header = struct.pack(
        "<BBBBBBBHB", 0xFD, len(payload), 0, 0, 5, 1, 1, mc.id & 0xFFFF, mc.id >> 16
    )
    crc = mavlink2.x25crc(header[1:] + payload + bytes((mc.crc_extra,))).crc
    data = header + payload + struct.pack("<H", crc)
    (a,), (b,) = PARSER.parse(data), _pymavlink_parse(data)
    assert b.get_type() == "COMMAND_ACK"
    assert [getattr(a, n) for n in mc.fieldnames] == [getattr(b, n) for n in mc.fieldnames]


@pytest.mark.parametrize(
    "mangle",
    [
        lambda d: d[:-1],  # a cut frame
        lambda d: d + b"\x00",  # a byte after the frames
        lambda d: b"\x55" + d,  # junk before
        lambda d: d[:20] + bytes([d[20] ^ 0xFF]) + d[21:],  # a bad CRC
        lambda d: d[:2] + b"\x01" + d[3:],  # the signed flag (or any incompat flag)
        lambda d: b"\xfe" + d[1:],  # MAVLink 1 magic
    ],
)
def test_anything_but_a_clean_datagram_is_left_to_pymavlink(mangle):
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    good = mavlink2.MAVLink_global_position_int_message(1, 2, 3, 4, 5, 6, 7, 8, 9).pack(sender)
    assert PARSER.parse(good) is not None
    assert PARSER.parse(mangle(good)) is None


def test_messages_with_strings_or_byte_arrays_are_left_to_pymavlink():
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    text = sender.statustext_encode(6, b"hello").pack(sender)
    param = sender.param_value_encode(b"SIM_SPEEDUP", 1.0, 9, 10, 0).pack(sender)
    ack = sender.command_ack_encode(31010, 0, 0, 1, 255, 190).pack(sender)
    for data in (text, param, ack + text):
        assert PARSER.parse(data) is None
    assert not PARSER.supports(mavlink2.MAVLINK_MSG_ID_STATUSTEXT)
    assert PARSER.supports(mavlink2.MAVLINK_MSG_ID_COMMAND_ACK)
    assert PARSER.parse(b"") == []
