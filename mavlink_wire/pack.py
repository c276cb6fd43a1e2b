"""MAVLink 2 frames packed without pymavlink's message objects: the same bytes as its ``pack``.

Sending with pymavlink takes two steps per message: the ``*_encode`` constructor builds a
message object (a header object, the field attributes, string fields decoded), and ``pack``
builds a second header object, packs the payload and the header with ``struct``, and runs the CRC
through an ``x25crc`` object. ``FramePacker.frame(msg_id, seq, sysid, compid, *fields)`` does
what ``mavlink_map[msg_id](*fields).pack(mav)`` does for an unsigned MAVLink 2 link, in one
generated function per message id:

- the payload: the message's own ``struct`` (``unpacker``) on the fields in wire order, a numeric
  array as its elements, a char array as the bytes given (pymavlink packs ``_<name>_raw``, the
  argument as given), the constructor's defaults for trailing fields left out;
- the trailing zero bytes of the payload cut, keeping at least one (pymavlink's ``_pack``);
- the 10-byte header (magic 0xFD, length, incompat 0, compat 0, seq, system, component, the
  24-bit id), then the CRC-16/MCRF4XX over header (without the magic) + payload + the message's
  ``crc_extra``, with ``fastcrc`` (the function pymavlink's ``x25crc`` calls).

Signed frames are not made here: a signing link packs with pymavlink (its signature, link id and
timestamp handling). ``tests/sim_vehicle/test_vio_pack.py`` compares the bytes with pymavlink's
for every message of the dialect with random field values.

Pure: no sockets, no pymavlink import (the dialect's message table is passed in).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from fastcrc import crc16

_crc = crc16.mcrf4xx  # CRC-16/MCRF4XX: MAVLink's X.25 checksum, init 0xFFFF


def _framer(msg_id: int, mc) -> Callable[..., bytes]:
    """``frame(seq, sysid, compid, *fields)`` for pymavlink message class ``mc``: generated code
    whose payload expression is the one in pymavlink's ``pack`` for that message."""
    declared = list(mc.fieldnames)
    wire = []
    for j, name in enumerate(mc.ordered_fieldnames):
        n = mc.array_lengths[j]  # wire order
        ftype = mc.fieldtypes[declared.index(name)]  # declared order
        if n == 0 or ftype == "char":  # a scalar, or a char array packed as the bytes given
            wire.append(f"f_{name}")
        else:
            wire.extend(f"f_{name}[{k}]" for k in range(n))
    params = ", ".join(f"f_{name}" for name in declared)
    header = f"0, 0, seq, sysid, compid, {msg_id & 0xFF}, {msg_id >> 8 & 0xFF}, {msg_id >> 16}"
    src = (
        f"def frame(seq, sysid, compid, {params}):\n"
        f"    raw = pack({', '.join(wire)})\n"
        "    payload = raw.rstrip(b'\\0') or raw[:1]\n"
        f"    body = bytes((len(payload), {header})) + payload\n"
        "    return b'\\xfd' + body + crc(body + crc_extra, 0xFFFF).to_bytes(2, 'little')\n"
    )
    ns: dict = {"pack": mc.unpacker.pack, "crc": _crc, "crc_extra": bytes((mc.crc_extra,))}
    exec(src, ns)  # noqa: S102 - generated from the dialect's field names only
    frame = ns["frame"]
    frame.__defaults__ = mc.__init__.__defaults__  # the constructor's, for trailing fields
    return frame


class FramePacker:
    """Packs unsigned MAVLink 2 frames of the messages in a pymavlink dialect's ``mavlink_map``
    (msg id -> message class); the function for an id is generated on its first frame."""

    def __init__(self, mavlink_map: Mapping[int, type]):
        self._map = mavlink_map
        self._framers: dict[int, Callable[..., bytes]] = {}

    def framer(self, msg_id: int) -> Callable[..., bytes]:
        """``frame(seq, sysid, compid, *fields)`` for this id (KeyError: not in the dialect)."""
        f = self._framers.get(msg_id)
        if f is None:
            f = self._framers[msg_id] = _framer(msg_id, self._map[msg_id])
        return f

    def frame(self, msg_id: int, seq: int, sysid: int, compid: int, *fields) -> bytes:
        """The frame ``mavlink_map[msg_id](*fields).pack(mav)`` gives for an unsigned MAVLink 2
        ``mav`` with this ``seq``, ``srcSystem`` and ``srcComponent`` (``fields`` in the
        constructor's order, as the ``*_encode`` functions take them)."""
        f = self._framers.get(msg_id) or self.framer(msg_id)
        return f(seq, sysid, compid, *fields)
