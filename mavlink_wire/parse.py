"""MAVLink 2 datagrams parsed frame by frame, without pymavlink's per-byte parser.

pymavlink's ``parse_buffer`` walks a datagram through its byte-stream state machine and builds a
full message object per frame (~14 us per frame here); in a lockstep flight the ground station
receives ~5600 frames and the vehicle ~2600. A datagram of either side is a sequence of whole
frames (neither splits one, as ArduPilot does not), so it can be cut at the frames' own lengths,
each frame's CRC checked (``fastcrc``, the function pymavlink itself uses) and its payload
unpacked with the message's own ``struct`` format into a light message object with the same
field names and values (~1.5 us per frame).

Only clean datagrams take this path: every frame MAVLink 2, unsigned, no other incompat flag, a
message of numbers (scalars or numeric arrays; no strings or byte arrays), a good CRC, nothing
before, between or after the frames. Anything else (junk, a cut frame, a signed frame, MAVLink 1,
STATUSTEXT, PARAM_VALUE, ...) returns None and the caller parses the whole datagram with pymavlink as before,
so what is accepted, counted as bad or dropped does not change. The same payload bytes give the
same field values as pymavlink's ``decode`` (zero-extended when MAVLink 2 trimmed trailing
zeros, cut to the known length when a newer dialect sent extensions): tests/link/test_wire.py
compares them field by field.

Pure: no sockets, no pymavlink import (the dialect's message table is passed in: by the ground
station's ``groundstation/link/mavlink_link.py``, the only module there that imports pymavlink,
and by the vehicle's ``sim_vehicle/mavlink_server.py``).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping

from fastcrc import crc16

MAGIC_V2 = 0xFD
HEADER_LEN = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
CRC_LEN = 2
_MIN_FRAME = HEADER_LEN + CRC_LEN
_crc = crc16.mcrf4xx  # CRC-16/MCRF4XX: MAVLink's X.25 checksum, init 0xFFFF


class LightMessage:
    """A decoded frame: its fields as attributes (pymavlink's names), and the accessors the link
    uses on pymavlink messages. Never signed (signed frames are left to pymavlink)."""

    __slots__ = ("_src_system", "_src_component", "_seq")
    _type = ""
    _id = -1
    _header = None  # pymavlink's MAVLink_header; absent here (no signature to report)

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self._id

    def get_srcSystem(self) -> int:  # noqa: N802
        return self._src_system

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._src_component

    def get_seq(self) -> int:
        return self._seq

    def get_signed(self) -> bool:
        return False

    def to_dict(self) -> dict:
        d = {"mavpackettype": self._type}
        d.update((n, getattr(self, n)) for n in self._fieldnames)
        return d

    def __repr__(self) -> str:
        fields = ", ".join(f"{n}={getattr(self, n)!r}" for n in self._fieldnames)
        return f"{self._type} {{{fields}}}"


def _light_class(name: str, msg_id: int, mc) -> type:
    """A LightMessage subclass for pymavlink message class ``mc`` whose ``_make(values, sysid,
    compid, seq)`` sets the fields from the payload's unpacked values as pymavlink's ``decode``
    does (field i from wire position ``orders[i]``; a numeric array as a list), in generated
    code: for a message of scalars one tuple assignment, like a dataclass's ``__init__``."""
    fieldnames = list(mc.fieldnames)
    cls = type(
        f"Light_{name}",
        (LightMessage,),
        {"__slots__": tuple(fieldnames), "_type": name, "_id": msg_id,
         "_fieldnames": tuple(fieldnames)},
    )  # fmt: skip
    lengths, orders = list(mc.lengths), list(mc.orders)
    if sum(lengths) == len(lengths):  # scalars: wire position j holds field i, orders[i] == j
        wire = [""] * len(fieldnames)
        for i, j in enumerate(orders):
            wire[j] = fieldnames[i]
        body = f"    {', '.join(f'm.{n}' for n in wire)}, = values\n"
    else:  # pymavlink's decode: L = lengths[order], tip = sum(lengths[:order])
        lines = []
        for i, name_i in enumerate(fieldnames):
            order = orders[i]
            n, tip = lengths[order], sum(lengths[:order])
            rhs = f"values[{tip}]" if n == 1 else f"list(values[{tip}:{tip + n}])"
            lines.append(f"    m.{name_i} = {rhs}\n")
        body = "".join(lines)
    src = (
        "def _make(values, sysid, compid, seq):\n"
        "    m = new(cls)\n"
        f"{body}"
        "    m._src_system, m._src_component, m._seq = sysid, compid, seq\n"
        "    return m\n"
    )
    ns: dict = {"new": object.__new__, "cls": cls}
    exec(src, ns)  # noqa: S102 - generated from the dialect's field names only
    cls._make = staticmethod(ns["_make"])
    return cls


class FrameParser:
    """Parses clean datagrams of the messages in a pymavlink dialect's ``mavlink_map`` (msg id ->
    message class): ``parse(data)`` -> the frames as (light message, raw frame length), or None
    when the datagram is not clean (see the module docstring)."""

    def __init__(self, mavlink_map: Mapping[int, type]):
        self._map = mavlink_map
        self._info: dict[int, tuple | None] = {}  # built on a message id's first frame

    def _build(self, msg_id: int) -> tuple | None:
        mc = self._map.get(msg_id)
        if mc is None or "s" in mc.unpacker.format:
            info = None  # unknown, or strings and byte arrays (pymavlink strips their zeros)
        else:
            unpacker: struct.Struct = mc.unpacker
            light = _light_class(mc.msgname, msg_id, mc)
            info = (bytes((mc.crc_extra,)), unpacker.unpack, unpacker.size, light._make)
        self._info[msg_id] = info
        return info

    def supports(self, msg_id: int) -> bool:
        info = self._info[msg_id] if msg_id in self._info else self._build(msg_id)
        return info is not None

    def parse(self, data: bytes) -> list[LightMessage] | None:
        out = []
        i, n = 0, len(data)
        info = self._info
        while i < n:
            if n - i < _MIN_FRAME or data[i] != MAGIC_V2 or data[i + 2] != 0:
                return None  # junk, MAVLink 1, a cut frame, or signed / unknown incompat flags
            ln = data[i + 1]
            end = i + HEADER_LEN + ln + CRC_LEN
            if end > n:
                return None
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            inf = info[msg_id] if msg_id in info else self._build(msg_id)
            if inf is None:
                return None
            crc_extra, unpack, size, make = inf
            if (
                _crc(data[i + 1 : end - 2] + crc_extra, 0xFFFF)
                != data[end - 2] | data[end - 1] << 8
            ):
                return None
            p0 = i + HEADER_LEN
            if ln >= size:
                values = unpack(data[p0 : p0 + size])
            else:  # MAVLink 2 trims trailing zero bytes of the payload
                values = unpack(data[p0 : p0 + ln] + bytes(size - ln))
            out.append(make(values, data[i + 5], data[i + 6], data[i + 4]))
            i = end
        return out
