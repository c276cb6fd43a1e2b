"""The ground station's MAVLink 2 link: with ``codec`` (named numbers), the only module that
imports pymavlink.

A thin adapter over ``pymavlink.mavutil``: it sends commands and setpoints, and turns whatever arrives
into SI records (``codec.decode``), tracking the vehicle's clock (the latest ``time_boot_ms``) and
the link's statistics. Waiting, sequencing and failsafes belong to the flight loop, not here.

Addresses are pymavlink's: ``udpin:127.0.0.1:0`` (listen on an ephemeral port: the vehicle sends to
us), ``udpin:0.0.0.0:14550`` (a vehicle or MAVProxy sending to the usual GCS port),
``udpout:HOST:PORT``, ``tcp:HOST:PORT`` (ArduPilot SITL's 5760).

Over UDP each datagram is parsed on its own (a truncated frame at its end is dropped, never
spliced with the next datagram) and its source address is known: once the vehicle is identified
(its first heartbeat), messages claiming its system id from another address are dropped, and
the link sends only to the vehicle's address. Every decoded sample passes ``sanity`` first; what
cannot be true is counted by reason (``stats.dropped``) and ignored.

With a signing key (``signing_key``) everything sent is signed (link id ``GCS_LINK_ID``,
timestamps strictly increasing from the wall clock, or the vehicle's newest, or the stored one) and everything received is verified by the
verifier the vehicle uses too (``mavlink_signing``): unsigned, badly signed, replayed and stale
frames are counted by reason (``stats.signing_rejected``) and ignored. A key that cannot work is
reported within a few seconds (``SigningMismatch``): the vehicle does not sign, every frame
fails the check (a wrong key), or, without a key, the vehicle signs.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2 framing; must precede the pymavlink import

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from mavlink_signing import (  # noqa: E402
    MAVLINK_IFLAG_SIGNED,
    REJECT_REASONS,
    SignatureVerifier,
    VerifyingHook,
    load_timestamp,
    save_timestamp,
)

from ..flight.types import FlightAborted, FlightStatus  # noqa: E402
from . import codec, sanity  # noqa: E402
from .sequence import SequenceTracker  # noqa: E402
from .stats import LinkStats  # noqa: E402
from .udp import UDP_RCVBUF_BYTES  # noqa: E402

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190
GCS_LINK_ID = 0  # the signing link id of what we send
MAX_DATAGRAM_BYTES = 16 * 280  # 16 of the largest MAVLink 2 frames (signed, 255-byte payload)
# One poll reads at most this many datagrams: a vehicle that streams faster than this process
# decodes (PX4 SITL at speed-up 10 sends ~4000 messages per wall second unasked) must not keep
# poll from returning, or nothing could be sent to quiet it.
MAX_DATAGRAMS_PER_POLL = 256
MISMATCH_AFTER_WALL_S = 2.0  # a signing mismatch is reported after this long with no good frame
MISMATCH_MIN_FRAMES = 3
TIMESTAMP_SAVE_PERIOD_S = 60.0  # the spec: store the signing timestamp at least once a minute
FOREIGN_SOURCE = "foreign_source"
OVERSIZED_DATAGRAM = "oversized_datagram"
TRUNCATED_DATAGRAM = "truncated_datagram"
DROP_REASONS = (FOREIGN_SOURCE, OVERSIZED_DATAGRAM, TRUNCATED_DATAGRAM)  # besides sanity's


class LinkError(OSError):
    """The link cannot be opened (bad address, port in use, ...)."""


class SigningMismatch(FlightAborted):
    """The two ends cannot talk: one signs and the other does not, or the keys differ. Nothing
    trusted can be said to the vehicle: the flight ends as VEHICLE_LOST (no LAND sent)."""

    def __init__(self, reason: str):
        super().__init__(FlightStatus.VEHICLE_LOST, reason)


class MavlinkLink:
    """One MAVLink 2 connection to one vehicle (the first autopilot whose heartbeat we hear)."""

    def __init__(
        self,
        address: str,
        *,
        vehicle_sysid: int | None = None,
        signing_key: bytes | None = None,
        timestamp_file=None,
        udp_socket: socket.socket | None = None,
    ):
        """``timestamp_file``: with a key, where the signing timestamp is kept across runs
        (read at start: we sign from max(wall clock, stored); written every minute and at
        close). A bad file raises ValueError naming it. ``udp_socket``: a bound UDP socket to
        listen on instead of opening ``address`` (which then only names it)."""
        stored_ts = 0
        if signing_key is not None and timestamp_file is not None:
            stored_ts = load_timestamp(timestamp_file)  # before anything is opened
        try:
            self._conn = mavutil.mavlink_connection(
                address if udp_socket is None else "udpin:127.0.0.1:0",  # swapped below
                source_system=GCS_SYSTEM_ID,
                source_component=GCS_COMPONENT_ID,
                dialect="ardupilotmega",
                autoreconnect=True,
            )
        except (OSError, ValueError) as e:
            raise LinkError(f"--connect {address!r}: cannot open the link ({e})") from None
        if udp_socket is not None:
            # a port bound before the link (fly starts its child with it while it plans): what
            # the child sent meanwhile waits in that socket's buffer, in order
            own, self._conn.port = self._conn.port, udp_socket
            udp_socket.setblocking(False)
            self._conn.fd = udp_socket.fileno()
            own.close()
        self.address = address
        self.vehicle_sysid = vehicle_sysid
        self.vehicle_compid = 1
        self.vehicle_addr: tuple[str, int] | None = None
        self.latest_t_s: float | None = None
        self._latest_wall_s = 0.0
        self.stats = LinkStats()
        self.last_heartbeat_wall_s: float | None = None
        # our own datagram reading for UDP (per-datagram parsing and source addresses)
        self._udp = isinstance(self._conn, mavutil.mavudp)
        if self._udp:  # a burst of junk must not push the vehicle's datagrams out of the buffer
            with contextlib.suppress(OSError):
                self._conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
        self._held: _HeldFrames | None = None  # hold_sends
        self.verifier: SignatureVerifier | None = None
        self._hook: VerifyingHook | None = None
        self.signed_seen = 0  # signed frames from the vehicle while we have no key
        self._first_reject_wall_s: float | None = None
        self._sequence = SequenceTracker()  # the vehicle's frames: lost, duplicated, reordered
        if signing_key is not None:
            self.stats.signed = True
            self.verifier = SignatureVerifier(signing_key)
            self._timestamp_file = timestamp_file
            self._hook = VerifyingHook(
                self._conn.mav,
                self.verifier,
                signing_key,
                sign_outgoing=True,
                link_id=GCS_LINK_ID,
                initial_timestamp=stored_ts,
            )
            self._hook.wrap_send()
            self._saved_wall_s = time.monotonic()

    # ---------------------------------------------------------------- receive
    @property
    def local_port(self) -> int | None:
        port = getattr(self._conn, "port", None)
        try:
            return int(port.getsockname()[1])
        except (AttributeError, OSError):
            return None

    def poll(self, timeout_s: float = 0.0) -> list[codec.Telemetry]:
        """What has arrived (at most ``MAX_DATAGRAMS_PER_POLL`` datagrams), decoded; waits up to
        ``timeout_s`` for the first message.
        Raises ``SigningMismatch`` when signing cannot work (see the module's docstring)."""
        out: list[codec.Telemetry] = []
        deadline = time.monotonic() + timeout_s
        datagrams = 0
        while datagrams < MAX_DATAGRAMS_PER_POLL:
            batch = self._read()
            if batch is None:
                self._check_signing(time.monotonic())
                if out or time.monotonic() >= deadline:
                    return out
                self._conn.select(min(0.005, max(deadline - time.monotonic(), 0.0)))
                continue
            datagrams += 1
            try:
                for msg, addr in batch:
                    rec = self._accept(msg, addr)
                    if rec is not None:
                        out.append(rec)
            finally:  # the datagram's frames in the counters, once per datagram
                self._sync_sequence_stats()
        self._check_signing(time.monotonic())
        return out

    def discard_pending(self) -> int:
        """Drop every datagram waiting in the socket, unparsed; returns how many. For a vehicle
        that streamed faster than this process decodes before it was quieted (PX4 SITL at
        speed-up 10): what waits is seconds old, and the answers to what we send next would
        queue behind it. The vehicle's clock then jumps forwards by what was dropped, faster
        than ``sanity.boot_time_implausible`` allows for the wall time since the last stamp:
        the next stamp is taken as it comes, as the first one is. UDP only (0 elsewhere)."""
        if not self._udp:
            return 0
        n = 0
        while True:
            try:
                self._conn.port.recvfrom(65535)
            except (BlockingIOError, InterruptedError, OSError):
                break
            n += 1
        if n:
            self._latest_wall_s = 0.0  # as before the first stamp: any forward jump is plausible
        return n

    def _read(self) -> list | None:
        """The next datagram's messages (UDP) or the next message (TCP, serial), each with its
        source address (None if unknown); None when nothing is waiting."""
        if not self._udp:
            msg = self._conn.recv_match(blocking=False)
            return None if msg is None else [(msg, None)]
        try:
            data, addr = self._conn.port.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:  # ICMP port unreachable from an earlier send
            return []
        if len(data) > MAX_DATAGRAM_BYTES:
            self.stats.dropped[OVERSIZED_DATAGRAM] += 1
            return []
        mav = self._conn.mav
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - hostile bytes must not end the flight; counted
            msgs = []
            self.stats.bad_frames += 1
        if mav.buf_len() > 0:  # a frame cut short: never spliced with the next datagram
            self.stats.dropped[TRUNCATED_DATAGRAM] += 1
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return [(m, addr) for m in msgs]

    def _drop(self, reason: str) -> None:
        self.stats.dropped[reason] += 1

    def _accept(self, msg, addr=None) -> codec.Telemetry | None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.stats.bad_frames += 1  # corrupt, or (with a key) rejected by the verifier
            if self.verifier is not None and self.vehicle_sysid is None:
                _refuse_px4_signing(msg)
            return None
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT" and self.vehicle_sysid is None:
            if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
                return None  # another ground station
            self.vehicle_sysid, self.vehicle_compid = src, msg.get_srcComponent()
        if src != self.vehicle_sysid:
            return None
        if addr is not None:
            if self.vehicle_addr is None:
                self._lock_vehicle_addr(addr)
            elif addr != self.vehicle_addr:  # a second source claiming the vehicle's id
                self._drop(FOREIGN_SOURCE)
                return None
        # the vehicle's frames only, so junk from elsewhere does not count as lost telemetry
        if not self._count_sequence(msg):
            return None  # a duplicate frame: the same message again (counted)
        if self.verifier is None and _is_signed(msg):
            self.signed_seen += 1
        now = time.monotonic()
        t_boot_ms = getattr(msg, "time_boot_ms", None)
        boot_s = None
        if t_boot_ms is not None:
            boot_s = codec.unwrap_boot_ms(int(t_boot_ms), self.latest_t_s)
            why = sanity.boot_time_implausible(boot_s, self.latest_t_s, now - self._latest_wall_s)
            if why is not None:
                self._drop(why)
                return None
        latest = self.latest_t_s
        if boot_s is not None:
            latest = boot_s if latest is None else max(latest, boot_s)
        rec = codec.decode(msg, latest, boot_s=boot_s)
        why = sanity.implausible(rec) or sanity.gps_time_implausible(rec, self.latest_t_s)
        if why is not None:
            self._drop(why)
            return None
        self.stats.received[kind] += 1
        self.stats.received_ids[msg.get_msgId()] += 1
        if latest != self.latest_t_s:
            self.latest_t_s, self._latest_wall_s = latest, now
        if kind == "HEARTBEAT":
            if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
                return None
            self.last_heartbeat_wall_s = now
        return rec

    def _count_sequence(self, msg) -> bool:
        """Count the frame by its sender's sequence number (``sequence``: lost, duplicated,
        reordered per system and component); False for a duplicate. The stats follow in
        ``_sync_sequence_stats``, after each datagram."""
        kind = self._sequence.on_frame(
            msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq(), msg.get_crc()
        )
        return kind != "duplicate"

    def _sync_sequence_stats(self) -> None:
        """The vehicle's sequence counts (summed over its components) into ``stats``."""
        if self.vehicle_sysid is None:
            return
        st, c = self.stats, self._sequence.counts(self.vehicle_sysid)
        st.frames_received, st.lost = c.received, c.lost
        st.duplicated, st.reordered = c.duplicated, c.reordered

    def _lock_vehicle_addr(self, addr: tuple[str, int]) -> None:
        """From now on only this address speaks for the vehicle, and we send only to it."""
        self.vehicle_addr = addr
        conn = self._conn
        if getattr(conn, "udp_server", False):
            conn.clients = {addr}
            conn.clients_last_alive = {addr: time.time()}

    def _save_timestamp(self, now_wall_s: float) -> None:
        self._saved_wall_s = now_wall_s
        if self._timestamp_file is not None:
            self._hook.stamp()
            with contextlib.suppress(OSError):  # a full disk must not end the flight
                save_timestamp(self._timestamp_file, self._hook.timestamp)

    def _sync_signing_stats(self):
        r = self.verifier.rejects
        for reason in REJECT_REASONS:
            self.stats.signing_rejected[reason] = getattr(r, reason)
        self.stats.signing_accepted = self.verifier.accepted
        return r

    def _check_signing(self, now_wall_s: float) -> None:
        """One clear line within a few seconds when signing cannot work (not a timeout)."""
        if self.verifier is None:
            if self.signed_seen >= MISMATCH_MIN_FRAMES:
                raise SigningMismatch(
                    f"the vehicle signs its messages ({self.signed_seen} signed packets seen): "
                    "give --signing-key-file"
                )
            return
        r = self._sync_signing_stats()
        if now_wall_s - self._saved_wall_s >= TIMESTAMP_SAVE_PERIOD_S:
            self._save_timestamp(now_wall_s)
        if self._first_reject_wall_s is None and r.total():
            self._first_reject_wall_s = now_wall_s
        if self.verifier.accepted or self._first_reject_wall_s is None:
            return
        if now_wall_s - self._first_reject_wall_s < MISMATCH_AFTER_WALL_S:
            return
        if r.total() < MISMATCH_MIN_FRAMES:
            return
        if r.bad_signature == 0 and r.unsigned > 0:
            raise SigningMismatch(
                f"the vehicle's telemetry is unsigned ({r.unsigned} unsigned packets, none "
                "signed) but --signing-key-file was given"
            )
        if r.bad_signature > 0:
            raise SigningMismatch(
                f"every packet failed the signature check ({r.bad_signature} packets): wrong key?"
            )

    # ---------------------------------------------------------------- send
    def hold_sends(self) -> None:
        """Keep what is sent from now on (each frame packed, signed and numbered as it is sent)
        until ``release_sends``, which sends it all in one datagram, frames in order: a lockstep
        step's setpoint and its SIM_STEP as one. Any MAVLink parser reads a datagram as a byte
        stream (pymavlink, ArduPilot); sim_vehicle over an impaired link splits it into its
        frames first, so each still has its own fate. UDP only (elsewhere: sent at once)."""
        if self._udp and self._held is None:
            self._held = _HeldFrames()
            self._conn.mav.file = self._held

    def release_sends(self) -> None:
        """Send what ``hold_sends`` kept, as one datagram (nothing if nothing was held)."""
        held, self._held = self._held, None
        if held is None:
            return
        self._conn.mav.file = self._conn
        if held.frames:
            self._conn.write(b"".join(held.frames))

    def _target(self) -> tuple[int, int]:
        return (self.vehicle_sysid or 1, self.vehicle_compid or 1)

    def send_heartbeat(self) -> None:
        self._conn.mav.heartbeat_send(
            mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE
        )
        self.stats.sent["HEARTBEAT"] += 1

    def command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self._conn.mav.command_long_send(*self._target(), command, confirmation, *p)
        self.stats.sent["COMMAND_LONG"] += 1

    def request_message_interval(self, msg_id: int, interval_s: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``msg_id`` every ``interval_s`` (-1 stops it)."""
        interval_us = -1.0 if interval_s < 0 else interval_s * 1e6
        self.command_long(codec.Cmd.SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def request_data_stream(self, stream_id: int, rate_hz: float) -> None:
        """REQUEST_DATA_STREAM (what MAVProxy's --streamrate sends): a whole group at a rate;
        ``rate_hz`` 0 stops the group."""
        on = rate_hz > 0
        self._conn.mav.request_data_stream_send(
            *self._target(), stream_id, max(1, round(rate_hz)) if on else 0, 1 if on else 0
        )
        self.stats.sent["REQUEST_DATA_STREAM"] += 1

    def request_home(self) -> None:
        self.command_long(codec.Cmd.GET_HOME_POSITION)

    def param_read(self, name: str) -> None:
        self._conn.mav.param_request_read_send(*self._target(), name.encode("ascii"), -1)
        self.stats.sent["PARAM_REQUEST_READ"] += 1

    def param_set(self, name: str, value: float) -> None:
        self._conn.mav.param_set_send(
            *self._target(), name.encode("ascii"), float(value), codec.MAV_PARAM_TYPE_REAL32
        )
        self.stats.sent["PARAM_SET"] += 1

    def set_mode(self, name: str) -> None:
        """DO_SET_MODE with ArduCopter's custom mode number."""
        self.command_long(
            codec.Cmd.DO_SET_MODE,
            codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            codec.COPTER_MODES[name],
        )

    def arm(self, arm: bool = True, *, force: bool = False) -> None:
        magic = (codec.FORCE_ARM_MAGIC if arm else codec.FORCE_DISARM_MAGIC) if force else 0
        self.command_long(codec.Cmd.COMPONENT_ARM_DISARM, 1 if arm else 0, magic)

    def takeoff(self, altitude_m: float) -> None:
        self.command_long(codec.Cmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m)

    def land(self) -> None:
        self.command_long(codec.Cmd.NAV_LAND)

    def sim_step(self, dt_s: float, seq: int = 0) -> None:
        """Lockstep only: ask the simulated vehicle to advance its clock by ``dt_s``. ``seq``
        (param2, >= 1) numbers the step: a repeat of the last one executed is re-ACKed (seq in
        COMMAND_ACK.result_param2) without stepping again, so a lost ACK can be retried."""
        self.command_long(codec.SIM_STEP_COMMAND, dt_s, seq)

    def send_timesync(self, ts1_ns: int) -> None:
        """A TIMESYNC request (tc1 = 0): the vehicle answers with its clock and echoes ts1."""
        self._conn.mav.timesync_send(0, int(ts1_ns))
        self.stats.sent["TIMESYNC"] += 1

    def send_velocity(self, t_s: float, v_ned_mps) -> None:
        """A velocity-only SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED frame, yaw ignored)."""
        self._conn.mav.set_position_target_local_ned_send(
            target_system=self._target()[0],
            target_component=self._target()[1],
            **codec.velocity_setpoint_fields(t_s, v_ned_mps),
        )
        self.stats.sent["SET_POSITION_TARGET_LOCAL_NED"] += 1

    def close(self) -> None:
        if self.verifier is not None:
            self._sync_signing_stats()
            self._save_timestamp(time.monotonic())
        try:
            self._conn.close()
        except OSError:
            pass


class _HeldFrames:
    """Stands in for the connection as pymavlink's ``mav.file`` while sends are held."""

    __slots__ = ("frames",)

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf) -> None:
        self.frames.append(bytes(buf))


def _refuse_px4_signing(bad) -> None:
    """A signed link to PX4 cannot work: it never signs and has no SETUP_SIGNING (its MAVLink
    module, src/modules/mavlink/). The verifier's rejected frame, parsed without a key: a PX4
    HEARTBEAT ends the connection in one line at once instead of the generic mismatch later."""
    try:
        frames = mavlink2.MAVLink(None).parse_buffer(bytes(bad.data)) or []
    except mavlink2.MAVError:
        return
    for m in frames:
        if m.get_type() == "HEARTBEAT" and m.autopilot == mavlink2.MAV_AUTOPILOT_PX4:
            raise SigningMismatch(
                "the vehicle is PX4 (HEARTBEAT autopilot 12), which does not support MAVLink "
                "signing: fly it without --signing-key-file"
            )


def _is_signed(msg) -> bool:
    return bool(msg.get_header().incompat_flags & MAVLINK_IFLAG_SIGNED)
