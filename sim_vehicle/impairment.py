"""Link impairment: loss, latency, jitter, duplication, reordering and a scheduled blackout of the
datagrams the vehicle sends and receives. Pure: no sockets, no wall clock; times are the
VEHICLE's (sim seconds), so a lockstep flight through an impaired link stays deterministic.

Parameters (``params.py``), named after ArduPilot SITL's link impairments: ``SIM_UART_LOSS``
("percentage of outgoing byte loss on UARTs", libraries/SITL/SITL.cpp) and the per-serial-port
``SIM_Sn_PKT_LOSS`` (percent) / ``SIM_Sn_DELAY`` of ArduPilot's "radio link simulator" scripting
example. Ours work on whole datagrams, in both directions, with their own names:
``SIM_LINK_LOSS`` %, ``SIM_LINK_LAT_MS``, ``SIM_LINK_JIT_MS``, ``SIM_LINK_DUP`` %,
``SIM_LINK_REORD`` %, and a blackout ``SIM_LINK_OUT_T`` / ``SIM_LINK_OUT_S`` (like
``SIM_GPS1_OUT_T`` / ``SIM_GPS1_OUT_S``).

Each datagram, per direction (a :class:`Channel`):
- lost with probability LOSS (and always during the blackout [OUT_T, OUT_T + OUT_S));
- else delivered LAT + U(0, JIT) later; with probability REORD held REORDER_HOLD_S longer, so the
  datagrams after it overtake it;
- with probability DUP delivered twice (the copy with its own jitter).

Clock traffic (the lockstep SIM_STEP and its ACK: the simulator's clock, not radio traffic) is
only lost or duplicated (``clock_copies``): no latency (sim time does not pass while they wait)
and no blackout (a blacked-out clock would never reach the blackout's end).

Randomness: every draw is a keyed hash of (seed, direction, the datagram's class, the count of
datagrams of that class so far), the class being the MAVLink message id. So the telemetry's and
the setpoints' fates do not depend on how many heartbeats or retried SIM_STEPs (wall-clock
driven) went before them.
"""

from __future__ import annotations

import hashlib
import heapq
import struct
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

REORDER_HOLD_S = 0.05  # a reordered datagram's extra delay (half a ground-station control period)
_U64 = float(2**64)

# MAVLink 2 framing, for the class of a datagram (first frame only): magic, len, incompat, compat,
# seq, sysid, compid, msgid (3 bytes, little endian), payload.
_MAGIC_V2 = 0xFD
_MAGIC_V1 = 0xFE
MSG_ID_COMMAND_LONG = 76
CMD_SIM_STEP = 31010  # MAV_CMD_USER_1


@dataclass(frozen=True, kw_only=True)
class ImpairmentParams:
    """One link's impairment, SI. All zero: a perfect link."""

    loss_pct: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    dup_pct: float = 0.0
    reorder_pct: float = 0.0
    outage_start_s: float = 0.0
    outage_s: float = 0.0

    @classmethod
    def from_params(cls, p: Mapping[str, float] | Any) -> ImpairmentParams:
        """From the vehicle's parameter store (``SIM_LINK_*``)."""
        return cls(
            loss_pct=float(p["SIM_LINK_LOSS"]),
            latency_s=float(p["SIM_LINK_LAT_MS"]) * 1e-3,
            jitter_s=float(p["SIM_LINK_JIT_MS"]) * 1e-3,
            dup_pct=float(p["SIM_LINK_DUP"]),
            reorder_pct=float(p["SIM_LINK_REORD"]),
            outage_start_s=float(p["SIM_LINK_OUT_T"]),
            outage_s=float(p["SIM_LINK_OUT_S"]),
        )

    @property
    def active(self) -> bool:
        return any(
            x > 0
            for x in (
                self.loss_pct,
                self.latency_s,
                self.jitter_s,
                self.dup_pct,
                self.reorder_pct,
                self.outage_s,
            )
        )

    def blacked_out(self, t_s: float) -> bool:
        return (
            self.outage_s > 0 and self.outage_start_s <= t_s < self.outage_start_s + self.outage_s
        )


@dataclass
class ChannelCounts:
    """What one direction did to the datagrams offered to it."""

    offered: int = 0
    delivered: int = 0  # copies handed on (duplicates included)
    lost: int = 0  # random loss
    blacked_out: int = 0  # lost in the blackout
    duplicated: int = 0
    reordered: int = 0
    exempt: int = 0  # instrumentation: delayed by the latency alone, never lost
    lost_by_class: Counter = field(default_factory=Counter)  # message id (or "clock") -> lost

    def line(self) -> str:
        return (
            f"offered {self.offered}, delivered {self.delivered}, lost {self.lost}, "
            f"blackout {self.blacked_out}, duplicated {self.duplicated}, reordered {self.reordered}"
        )


class Channel:
    """One direction of the link: a queue of (deliver_at_s, n, payload) on the vehicle's clock."""

    def __init__(self, params: ImpairmentParams, *, seed: int, direction: str) -> None:
        self.params = params
        self._key = hashlib.blake2b(f"{seed}/{direction}".encode(), digest_size=16).digest()
        self._n_by_class: Counter = Counter()
        self._queue: list[tuple[float, int, Any]] = []
        self._n = 0  # tie-break: equal delivery times keep the offer order
        self.counts = ChannelCounts()

    def _draws(self, cls: int | str) -> tuple[float, float, float, float, float]:
        n = self._n_by_class[cls]
        self._n_by_class[cls] = n + 1
        h = hashlib.blake2b(f"{cls}/{n}".encode(), key=self._key, digest_size=40).digest()
        return tuple(x / _U64 for x in struct.unpack("<5Q", h))  # type: ignore[return-value]

    def _lose(self, cls: int | str, t_s: float, u_loss: float, *, blackout: bool) -> bool:
        self.counts.offered += 1
        if blackout and self.params.blacked_out(t_s):
            self.counts.blacked_out += 1
            self.counts.lost_by_class[cls] += 1
            return True
        if u_loss * 100.0 < self.params.loss_pct:
            self.counts.lost += 1
            self.counts.lost_by_class[cls] += 1
            return True
        return False

    # ---------------------------------------------------------------- radio traffic
    def offer(self, t_s: float, payload: Any, cls: int | str) -> None:
        """A datagram handed to the link at vehicle time ``t_s`` (its fate is drawn now)."""
        p = self.params
        u_loss, u_dup, u_jit, u_reord, u_jit2 = self._draws(cls)
        if self._lose(cls, t_s, u_loss, blackout=True):
            return
        delay = p.latency_s + u_jit * p.jitter_s
        if u_reord * 100.0 < p.reorder_pct:
            delay += REORDER_HOLD_S
            self.counts.reordered += 1
        self._push(t_s + delay, payload)
        if u_dup * 100.0 < p.dup_pct:
            self.counts.duplicated += 1
            self._push(t_s + p.latency_s + u_jit2 * p.jitter_s, payload)

    def offer_latency_only(self, t_s: float, payload: Any) -> None:
        """Instrumentation (the simulator's truth): never lost, delayed by the latency alone
        (no jitter, so never reordered), to stay aligned with the telemetry it accompanies."""
        self.counts.exempt += 1
        self._push(t_s + self.params.latency_s, payload)

    def _push(self, at_s: float, payload: Any) -> None:
        heapq.heappush(self._queue, (at_s, self._n, payload))
        self._n += 1

    def due(self, t_s: float | None) -> list[Any]:
        """Pop, in delivery order, everything due at vehicle time ``t_s`` (None: everything)."""
        out = []
        q = self._queue
        while q and (t_s is None or q[0][0] <= t_s + 1e-9):
            out.append(heapq.heappop(q)[2])
        self.counts.delivered += len(out)
        return out

    def __len__(self) -> int:
        return len(self._queue)

    # ---------------------------------------------------------------- clock traffic
    def clock_copies(self) -> int:
        """How many copies of a clock datagram (SIM_STEP or its ACK) get through: 0, 1 or 2.
        Loss and duplication only: no latency, jitter, reordering or blackout."""
        u_loss, u_dup, *_ = self._draws("clock")
        if self._lose("clock", 0.0, u_loss, blackout=False):
            return 0
        copies = 2 if u_dup * 100.0 < self.params.dup_pct else 1
        self.counts.duplicated += copies - 1
        self.counts.delivered += copies
        return copies


def datagram_class(data: bytes) -> int | str:
    """The MAVLink message id of a datagram's first frame ("clock" for a SIM_STEP COMMAND_LONG,
    -1 if it is not MAVLink): what the impairment draws per."""
    if len(data) >= 10 and data[0] == _MAGIC_V2:
        msg_id = data[7] | data[8] << 8 | data[9] << 16
        payload_len, off = data[1], 10
    elif len(data) >= 6 and data[0] == _MAGIC_V1:
        msg_id, payload_len, off = data[5], data[1], 6
    else:
        return -1
    if msg_id == MSG_ID_COMMAND_LONG and payload_len >= 30 and len(data) >= off + 30:
        # COMMAND_LONG payload: param1..7 (7 x float32), then command (uint16) at offset 28
        (command,) = struct.unpack_from("<H", data, off + 28)
        if command == CMD_SIM_STEP:
            return "clock"
    return msg_id


def split_frames(data: bytes) -> list[bytes]:
    """A datagram of several whole MAVLink frames (a ground station's setpoint and SIM_STEP sent
    as one) as one datagram per frame, so that each frame meets its own fate as when it came
    alone; anything else (one frame, junk, a cut frame) stays one datagram."""
    pieces, i, n = [], 0, len(data)
    while i < n:
        if data[i] == _MAGIC_V2 and n - i >= 10:
            end = i + 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)  # + signature
        elif data[i] == _MAGIC_V1 and n - i >= 6:
            end = i + 8 + data[i + 1]
        else:
            return [data]
        if end > n:
            return [data]
        pieces.append(data[i:end])
        i = end
    return pieces if len(pieces) > 1 else [data]


class LinkImpairment:
    """Both directions of one vehicle's link: ``up`` (ground station -> vehicle, what it
    receives) and ``down`` (vehicle -> ground station, what it sends)."""

    def __init__(self, params: ImpairmentParams, *, seed: int) -> None:
        self.params = params
        self.up = Channel(params, seed=seed, direction="up")
        self.down = Channel(params, seed=seed, direction="down")

    def set_params(self, params: ImpairmentParams) -> None:
        self.params = self.up.params = self.down.params = params

    def summary(self) -> str:
        return f"link impairment: received {self.up.counts.line()}; sent {self.down.counts.line()}"


__all__ = [
    "Channel",
    "ChannelCounts",
    "ImpairmentParams",
    "LinkImpairment",
    "REORDER_HOLD_S",
    "datagram_class",
]
