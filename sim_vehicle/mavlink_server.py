"""The MAVLink side of the vehicle: one UDP socket, links, streams, commands, ACKs, parameters.

The only module of sim_vehicle that imports pymavlink and sockets. Sim time comes from the
Simulation's tick counter; wall time (time.monotonic) only paces REALTIME/SPEEDUP and the
lockstep fall-back.

Both directions are pymavlink's: one ``MAVLink`` object parses what arrives (``parse_buffer``
on each datagram, the signing verifier's hook on it with a key), and each link's own
``MAVLink`` object packs what is sent to it (its sequence numbers, its signing link id): the
builders return pymavlink message objects, ``msg.pack(link.mav)`` makes the frame.
"""

from __future__ import annotations

import math
import resource
import select
import socket
import struct
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_signing import SignatureVerifier, VerifyingHook, signing_timestamp
from sim_vehicle import codec
from sim_vehicle.autopilot import (
    ACCEPTED,
    DENIED,
    FAILED,
    FORCE_ARM_MAGIC,
    FORCE_DISARM_MAGIC,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_NOTICE,
    UNSUPPORTED,
)
from sim_vehicle.boot import READY_TEXT, BootTimeline
from sim_vehicle.clock import ClockMode, FreeRunPacer, LockstepGate
from sim_vehicle.config import VehicleConfig
from sim_vehicle.impairment import (
    ImpairmentParams,
    LinkImpairment,
    datagram_class,
    split_frames,
)
from sim_vehicle.modes import FLAVOURS, Mode
from sim_vehicle.params import ParamError, ParamStore
from sim_vehicle.px4_params import PX4_VIEW
from sim_vehicle.px4_response import Px4VelocityResponse
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint
from sim_vehicle.simulation import TICK_US, Simulation
from sim_vehicle.streams import StreamSchedule
from sim_vehicle.wind import ned_to_wind_from

MAV_CMD_SIM_STEP = mavlink.MAV_CMD_USER_1  # lockstep: advance the clock by param1 seconds
MAX_CATCHUP_TICKS = 200
GPS_STALE_S = 1.0  # a fix older than this: GPS unhealthy, no position messages
FTP_OP_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ERR_FILE_NOT_FOUND = 10
SENSOR_GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS
SENSOR_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | SENSOR_GPS
    | SENSOR_PREARM
)
# healthy (no breach) though not present, as ArduPilot reports it
SENSOR_GEOFENCE = mavlink.MAV_SYS_STATUS_GEOFENCE
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
)
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255  # 4.5.7 official
PX4_FLIGHT_SW_VERSION = (1 << 24) | (16 << 16) | (0 << 8) | 0  # v1.16.0-dev
SIGNING_REPORT_PERIOD_S = 5.0  # wall seconds between signing-rejection reports (rate limit)
# Lockstep with an impaired link: radio datagrams wait for the vehicle's clock, which a lockstep
# vehicle holds between SIM_STEPs. A ground station that waits this long (wall) without granting
# time is waiting for an answer (a COMMAND_ACK, a first heartbeat): what is queued goes through.
# The vehicle's frames go at once before the first step (a ground station that has not heard the
# vehicle cannot step it); the ground station's only once they have waited that long, so that
# what it sends just before its first SIM_STEP takes effect on the vehicle's clock, not at a
# moment of the wall's choosing (its first TIMESYNC answered at boot would read a round trip of 0).
HELD_FLUSH_WALL_S = 0.3
# The simulator's instrumentation, not radio traffic: the TRUE state and wind (ground truth for
# the metrics, never for control) are never lost, so the metrics stay honest. Lockstep: not
# delayed either (the ground station's clock is the vehicle's); free-running: delayed by the
# latency alone, as the telemetry whose time the ground station's clock follows.
INSTRUMENTATION_IDS = frozenset((mavlink.MAVLINK_MSG_ID_SIM_STATE, mavlink.MAVLINK_MSG_ID_WIND))
# Lockstep: the frames one received datagram causes (a SIM_STEP's telemetry and its ACK) go out
# concatenated, up to this many bytes per datagram (under an Ethernet MTU), as ArduPilot packs
# its UDP output: one send and one wake-up of the ground station per step instead of ~10.
BATCH_MAX_BYTES = 1200


# The telemetry this vehicle streams and its default intervals (us), in the order one tick sends
# them. GPS_RAW_INT goes with each GPS fix by default (StreamSchedule's per_fix_id).
DEFAULT_INTERVALS_US: dict[int, int] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 500_000,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 200_000,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 100_000,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 100_000,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100_000,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1_000_000,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SIM_STATE: 100_000,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 100_000,
    mavlink.MAVLINK_MSG_ID_WIND: 1_000_000,
}
# REQUEST_DATA_STREAM groups (ArduCopter's assignment, restricted to what we send).
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mavlink.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
        mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    ),
    mavlink.MAV_DATA_STREAM_POSITION: (
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    mavlink.MAV_DATA_STREAM_EXTRA1: (
        mavlink.MAVLINK_MSG_ID_ATTITUDE,
        mavlink.MAVLINK_MSG_ID_SIM_STATE,
    ),
    mavlink.MAV_DATA_STREAM_EXTRA3: (
        mavlink.MAVLINK_MSG_ID_WIND,
        mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    ),
}
DATA_STREAM_GROUPS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    m for g in DATA_STREAM_GROUPS.values() for m in g
)


# PX4's API link ("onboard" mode, src/modules/mavlink/mavlink_main.cpp
# configure_streams_to_default), restricted to what this vehicle builds; measured on the SITL at
# speed-up 1 (tools/px4_sequence.py). GPS_RAW_INT with each new fix, never repeated (PX4's
# stream sends on a sensor_gps update; 8 Hz with missions/px4.toml's 8 Hz GPS). No truth
# message: PX4 carries it only on SIH's display link.
PX4_INTERVALS_US: dict[int, int] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 200_000,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 200_000,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 125_000,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 20_000,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 33_333,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 10_000,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 20_000,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 100_000,
    mavlink.MAVLINK_MSG_ID_ALTITUDE: 100_000,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 100_000,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 2_500_000,
}
NO_PER_FIX = -1  # a message id that never exists: every stream on its grid
# PX4 SITL's SIH display link (src/modules/simulation/simulator_sih/sih.cpp): the simulated
# truth as HIL_STATE_QUATERNION at 25 Hz, on its own link, to nobody else
SIH_DISPLAY_INTERVALS_US: dict[int, int] = {mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: 40_000}


def _schedule(intervals_us: dict[int, int] = DEFAULT_INTERVALS_US) -> StreamSchedule:
    # GPS_RAW_INT with each fix; asked faster than the GPS, ArduCopter repeats its latest fix
    # and PX4 does not
    return StreamSchedule(
        intervals_us,
        per_fix_id=mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
        repeat_fix=intervals_us is DEFAULT_INTERVALS_US,
    )


@dataclass
class Link:
    """One remote endpoint: its own sequence numbers and stream rates, like an ArduPilot channel."""

    addr: tuple[str, int]
    mav: mavlink.MAVLink
    streams: StreamSchedule = field(default_factory=_schedule)


class VehicleServer:
    """Runs one vehicle: call run(should_stop) or drive poll_once() yourself."""

    def __init__(self, config: VehicleConfig) -> None:
        self.cfg = config
        self.flavour = FLAVOURS[config.flavour]
        px4 = config.flavour == "px4"
        self._intervals = PX4_INTERVALS_US if px4 else DEFAULT_INTERVALS_US
        self._sw_version = PX4_FLIGHT_SW_VERSION if px4 else FLIGHT_SW_VERSION
        self.params = ParamStore(dict(config.params), view=PX4_VIEW if px4 else None)
        if config.clock == ClockMode.SPEEDUP:
            self.params.set("SIM_SPEEDUP", config.speedup)
        self.sim = Simulation(
            self.params,
            seed=config.seed,
            yaw_rad=math.radians(config.home.heading_deg),
            flavour=self.flavour,
            response=Px4VelocityResponse(self.params) if px4 else None,
        )
        self.home = config.home
        self.boot = BootTimeline.named(config.boot)
        self._home_announced = self.boot.origin_set(0.0)
        self.sysid = config.sysid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(config.bind)
        self.sock.setblocking(False)
        self.verifier: SignatureVerifier | None = None
        if config.signing_key is None:
            self.parser = mavlink.MAVLink(None, srcSystem=255, srcComponent=0)
        else:
            # the shared verifier checks the signature before it stores anything (mavlink_signing)
            self.verifier = SignatureVerifier(config.signing_key)
            self.parser = mavlink.MAVLink(None, srcSystem=255, srcComponent=0)
            VerifyingHook(self.parser, self.verifier, config.signing_key, now_ts=_signing_timestamp)
        self.parser.robust_parsing = True
        self._batch_len: dict[tuple[str, int], int] = {}
        self._imp_params: ImpairmentParams | None = None  # _impaired()'s memo
        self._imp_active = False
        self._link_ids = 0
        self._reported_rejects = 0
        self._last_report_wall = -math.inf
        self.links: dict[tuple[str, int], Link] = {}
        for addr in config.outs:
            self._link(addr)
        self.display: Link | None = None  # PX4's SIH display link (--sih-out), truth only
        if config.sih_out is not None:
            mav = mavlink.MAVLink(
                None, srcSystem=self.sysid, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1
            )
            sched = StreamSchedule(SIH_DISPLAY_INTERVALS_US, per_fix_id=NO_PER_FIX)
            self.display = Link(addr=config.sih_out, mav=mav, streams=sched)
        self.clock = config.clock
        self.pacer = FreeRunPacer(self.params["SIM_SPEEDUP"])
        self.gate = LockstepGate(config.lockstep_timeout_s)
        self._last_idle_hb_wall = -math.inf
        self._up_held_since_wall: float | None = None  # since when the uplink queue holds frames
        self._step_target_us = 0
        self._batch: dict[tuple[str, int], list[bytes]] | None = None  # see BATCH_MAX_BYTES
        self.pacer.anchor(0, time.monotonic())
        # Link impairment (SIM_LINK_*) and the lockstep step sequence (SIM_STEP param2).
        link_seed = int(self.params["SIM_LINK_SEED"]) or config.seed
        self.link_imp = LinkImpairment(ImpairmentParams.from_params(self.params), seed=link_seed)
        self._last_step_seq = 0  # the last SIM_STEP sequence number executed
        self._in_step = False
        self.steps_executed = 0
        self.steps_repeated = 0  # repeats of the last seq: re-ACKed, not stepped
        self.setpoints_received = 0  # distinct ones (_count_setpoint)
        self._recent_setpoints: deque[int] = deque(maxlen=16)

    # ------------------------------------------------------------------ links and sending
    @property
    def local_addr(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def _link(self, addr: tuple[str, int]) -> Link:
        link = self.links.get(addr)
        if link is None:
            mav = mavlink.MAVLink(
                None, srcSystem=self.sysid, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1
            )
            if self.cfg.signing_key is not None:
                mav.signing.secret_key = self.cfg.signing_key
                mav.signing.sign_outgoing = True
                mav.signing.link_id = self._link_ids & 0xFF
                mav.signing.timestamp = _signing_timestamp()
                self._link_ids += 1
            link = Link(addr=addr, mav=mav, streams=_schedule(self._intervals))
            now = self.sim.t_us
            requested = self.cfg.streams == "requested"  # ArduCopter: nothing until asked
            for m in self._intervals:
                off = requested and m != mavlink.MAVLINK_MSG_ID_HEARTBEAT
                link.streams.set_interval(m, -1 if off else 0, now)
            self.links[addr] = link
        return link

    def _impaired(self) -> bool:
        """``link_imp.params.active`` (SIM_LINK_*), recomputed only when the (frozen) parameters
        are replaced: it is asked for every frame sent."""
        p = self.link_imp.params
        if p is not self._imp_params:
            self._imp_params, self._imp_active = p, p.active
        return self._imp_active

    def _send(
        self, link: Link, msg: mavlink.MAVLink_message, *, clock: bool = False, fate: str = ""
    ) -> None:
        """``fate``: the impairment's class for the frame's draws when not its message id (a
        frame sent by the wall clock must not shift the fates of its id's frames sent by the
        vehicle's)."""
        buf = msg.pack(link.mav)  # signed by pymavlink on a signing link
        # pack() does not advance the sequence number (MAVLink.send() would): receivers count
        # gaps in it as lost messages.
        link.mav.seq = (link.mav.seq + 1) % 256
        imp = self.link_imp
        if not self._impaired() and not len(imp.down):
            self._sendto(buf, link.addr)
        elif msg.id in INSTRUMENTATION_IDS:
            if self.clock == ClockMode.LOCKSTEP or imp.params.latency_s <= 0:
                self._sendto(buf, link.addr)
            else:
                imp.down.offer_latency_only(self.sim.t_s, (buf, link.addr))
                self._flush_down(self.sim.t_s)
        elif clock:  # the SIM_STEP ACK: lost or duplicated, never delayed
            for _ in range(imp.down.clock_copies()):
                self._sendto(buf, link.addr)
        else:
            imp.down.offer(self.sim.t_s, (buf, link.addr), fate or msg.id)
            self._flush_down(self.sim.t_s)

    def _sendto(self, buf: bytes, addr) -> None:
        if self._batch is not None:  # lockstep: coalesced, sent by _flush_batch
            frames = self._batch.setdefault(addr, [])
            frames.append(buf)
            total = self._batch_len.get(addr, 0) + len(buf)  # sum(map(len, frames))
            if total < BATCH_MAX_BYTES:
                self._batch_len[addr] = total
                return
            buf = b"".join(frames)
            frames.clear()
            self._batch_len[addr] = 0
        try:
            self.sock.sendto(buf, addr)
        except OSError:
            pass  # nobody listening (ICMP refused) or unreachable: UDP is fire and forget

    def _flush_down(self, t_s: float | None) -> None:
        for buf, addr in self.link_imp.down.due(t_s):
            self._sendto(buf, addr)

    def _deliver_up(self, t_s: float | None) -> None:
        if len(self.link_imp.up):
            for data, addr in self.link_imp.up.due(t_s):
                self._handle_datagram(data, addr)
            if not len(self.link_imp.up):
                self._up_held_since_wall = None

    def _flush_batch(self) -> None:
        """Send what _sendto coalesced: one datagram per address, in order (the ACK stays last)."""
        batch, self._batch = self._batch, None
        self._batch_len.clear()
        for addr, frames in (batch or {}).items():
            if frames:
                self._sendto(b"".join(frames), addr)

    def _send_all(self, msg, *, fate: str = "") -> None:
        for link in list(self.links.values()):
            self._send(link, msg, fate=fate)

    def statustext(self, severity: int, text: str) -> None:
        """Send a STATUSTEXT to every endpoint and print it (the vehicle's console log)."""
        self._send_all(mavlink.MAVLink_statustext_message(severity, text.encode()[:50]))
        print(f"[{self.sim.t_s:9.2f} s] {text}", flush=True)

    def _flush_texts(self) -> None:
        for t in self.sim.autopilot.drain_texts():
            self.statustext(t.severity, t.text)

    # ------------------------------------------------------------------ message builders
    def _time_boot_ms(self) -> int:
        return codec.s_to_ms(self.sim.t_s)

    def build(self, msg_id: int) -> mavlink.MAVLink_message | None:
        """Build a telemetry message of this id from the current sim state (None if n/a)."""
        sim, ap, st = self.sim, self.sim.autopilot, self.sim.state
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            fl = ap.flavour
            return mavlink.MAVLink_heartbeat_message(
                fl.mav_type,
                fl.autopilot,
                fl.base_mode(ap.mode, ap.armed),
                fl.number(ap.mode),
                fl.system_status(
                    airborne=not st.landed,
                    failsafe=ap.failsafe,
                    armed=ap.armed,
                    ready=self.boot.ekf_ready(sim.t_s) and ap.prearm_ok(sim.t_s),
                ),
                3,
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            health = SENSORS | SENSOR_GEOFENCE
            fix = sim.latest_fix
            if fix is None or sim.t_s - fix.t_available_s > GPS_STALE_S:
                health &= ~SENSOR_GPS
            if not self.boot.ekf_ready(sim.t_s):
                health &= ~SENSOR_PREARM
            return mavlink.MAVLink_sys_status_message(
                SENSORS, SENSORS, health, 100, 12600, -1, -1, 0, 0, 0, 0, 0, 0
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT:
            fix = sim.latest_fix
            if fix is None or not self.boot.gps_ok(sim.t_s):
                return None
            lat, lon, alt = self.home.ned_to_geodetic(fix.p_ned_m)
            vn, ve = float(fix.v_ned_mps[0]), float(fix.v_ned_mps[1])
            stamp_s = fix.t_available_s if self.params["SIM_GPS1_STAMP"] else fix.t_sample_s
            return mavlink.MAVLink_gps_raw_int_message(
                codec.s_to_us(stamp_s),
                fix.fix_type,
                codec.deg_to_e7(lat),
                codec.deg_to_e7(lon),
                codec.m_to_mm(alt),
                codec.m_to_cm(fix.pos_sigma_h_m),  # HDOP*100 with a 1 m UERE: sigma in cm
                codec.m_to_cm(fix.pos_sigma_v_m),
                codec.mps_to_cmps(math.hypot(vn, ve)),
                codec.rad_to_cdeg_heading(math.atan2(ve, vn)),
                fix.num_sats,
                codec.m_to_mm(alt),
                codec.m_to_mm(fix.pos_sigma_h_m),
                codec.m_to_mm(fix.pos_sigma_v_m),
                codec.m_to_mm(fix.vel_sigma_h_mps),
                0,
                0,
            )
        if msg_id in (
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        ):
            fix = sim.latest_fix
            if fix is None or sim.t_s - fix.t_available_s > GPS_STALE_S:
                return None  # no estimator: no position without a recent fix
            if not self.boot.origin_set(sim.t_s):
                return None  # no EKF origin yet
            p, v = fix.p_ned_m, fix.v_ned_mps
            if msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                return mavlink.MAVLink_local_position_ned_message(
                    self._time_boot_ms(), *_floats3(p), *_floats3(v)
                )
            lat, lon, alt = self.home.ned_to_geodetic(p)
            return mavlink.MAVLink_global_position_int_message(
                self._time_boot_ms(),
                codec.deg_to_e7(lat),
                codec.deg_to_e7(lon),
                codec.m_to_mm(alt),
                codec.m_to_mm(-float(p[2])),
                codec.mps_to_cmps(float(v[0])),
                codec.mps_to_cmps(float(v[1])),
                codec.mps_to_cmps(float(v[2])),
                codec.rad_to_cdeg_heading(st.yaw_rad),
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch, yaw = st.attitude_rad()
            return mavlink.MAVLink_attitude_message(
                self._time_boot_ms(), roll, pitch, yaw, 0.0, 0.0, st.yaw_rate_radps
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:  # TRUE state, SIH's units
            roll, pitch, _ = st.attitude_rad()
            lat, lon, alt = self.home.ned_to_geodetic(st.p_ned_m)
            vn, ve, vd = _floats3(st.v_ned_mps)
            a = st.a_cmd_ned_mps2
            return mavlink.MAVLink_hil_state_quaternion_message(
                codec.s_to_us(sim.t_s),
                list(_euler_to_quat(roll, pitch, st.yaw_rad)),
                0.0,
                0.0,
                st.yaw_rate_radps,
                codec.deg_to_e7(lat),
                codec.deg_to_e7(lon),
                codec.m_to_mm(alt),
                codec.mps_to_cmps(vn),
                codec.mps_to_cmps(ve),
                codec.mps_to_cmps(vd),
                codec.mps_to_cmps(math.hypot(vn, ve)),
                codec.mps_to_cmps(math.hypot(vn, ve)),
                codec.mps2_to_mg(float(a[0])),
                codec.mps2_to_mg(float(a[1])),
                codec.mps2_to_mg(float(a[2]) - codec.G_MPS2),
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            q = _euler_to_quat(*st.attitude_rad())
            return mavlink.MAVLink_attitude_quaternion_message(
                self._time_boot_ms(), *q, 0.0, 0.0, st.yaw_rate_radps, [0.0] * 4
            )
        if msg_id in (mavlink.MAVLINK_MSG_ID_VFR_HUD, mavlink.MAVLINK_MSG_ID_ALTITUDE):
            fix = sim.latest_fix
            if fix is None or sim.t_s - fix.t_available_s > GPS_STALE_S:
                return None
            alt_rel = -float(fix.p_ned_m[2])
            alt_amsl = self.home.alt_amsl_m + alt_rel
            if msg_id == mavlink.MAVLINK_MSG_ID_ALTITUDE:
                return mavlink.MAVLink_altitude_message(
                    codec.s_to_us(sim.t_s), alt_amsl, alt_amsl, alt_rel, alt_rel, math.nan, math.nan
                )
            vn, ve, vd = _floats3(fix.v_ned_mps)
            gs = math.hypot(vn, ve)
            hdg = round(math.degrees(st.yaw_rad)) % 360
            return mavlink.MAVLink_vfr_hud_message(gs, gs, hdg, 0, alt_amsl, -vd)
        if msg_id == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mavlink.MAVLink_extended_sys_state_message(0, ap.landed_state(st))
        if msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            if not self.boot.origin_set(sim.t_s):
                return None
            h = self.home
            return mavlink.MAVLink_home_position_message(
                codec.deg_to_e7(h.lat_deg),
                codec.deg_to_e7(h.lon_deg),
                codec.m_to_mm(h.alt_amsl_m),
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                codec.s_to_us(sim.t_s),
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_SIM_STATE:
            roll, pitch, yaw = st.attitude_rad()
            lat, lon, alt = self.home.ned_to_geodetic(st.p_ned_m)
            q = _euler_to_quat(roll, pitch, yaw)
            a = st.a_cmd_ned_mps2
            return mavlink.MAVLink_sim_state_message(
                *q,
                roll,
                pitch,
                yaw,
                float(a[0]),
                float(a[1]),
                float(a[2]) - 9.80665,
                0.0,
                0.0,
                st.yaw_rate_radps,
                lat,
                lon,
                alt,
                0.0,
                0.0,
                *_floats3(st.v_ned_mps),
                codec.deg_to_e7(lat),
                codec.deg_to_e7(lon),
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            t = ap.target_echo(st)
            if t is None:
                return None
            return mavlink.MAVLink_position_target_local_ned_message(
                self._time_boot_ms(),
                1,
                t.type_mask,
                *_floats3(t.p_ned_m),
                *_floats3(t.v_ned_mps),
                0.0,
                0.0,
                0.0,
                t.yaw_rad,
                t.yaw_rate_radps,
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_WIND:
            direction, speed, down = ned_to_wind_from(sim.wind_ned_mps)
            return mavlink.MAVLink_wind_message(direction, speed, down)
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink.MAVLink_autopilot_version_message(
                CAPABILITIES,
                self._sw_version,
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                0,
                0,
                self.sysid,
            )
        return None

    # ------------------------------------------------------------------ time advance
    def _tick_and_emit(self) -> None:
        sim, boot = self.sim, self.boot
        t0 = sim.t_s
        if len(self.link_imp.up):
            self._deliver_up(t0)  # impaired link: what has reached the vehicle by now
        sim.tick()
        self._flush_texts()
        t1 = sim.t_s
        for text in boot.events(t0, t1):
            self.statustext(SEV_INFO, text)
            if text == READY_TEXT and not sim.autopilot.armed:  # ArduCopter's boot mode
                ap = sim.autopilot
                ap.set_mode(ap.flavour.number(ap.flavour.boot_mode), t1, sim.state)
                self._flush_texts()
        if not self._home_announced and boot.origin_set(t1):
            self._home_announced = True  # ArduPilot sends HOME_POSITION once home is set
            self._send_all(self.build(mavlink.MAVLINK_MSG_ID_HOME_POSITION))
        now = sim.t_us
        gps_msg = None
        # GPS_RAW_INT with each fix, and (ArduCopter) again at a faster asked rate while the fix
        # is the GPS's latest (not through an outage)
        fix_iv_us = round(1e6 / self.params["SIM_GPS1_HZ"])
        fix = sim.latest_fix
        fresh_fix = fix is not None and t1 - fix.t_available_s < fix_iv_us * 1e-6
        for link in list(self.links.values()):
            for m in link.streams.due(now):
                msg = self.build(m)
                if msg is not None:
                    self._send(link, msg)
            if (
                fresh_fix
                and boot.gps_ok(t1)
                and link.streams.gps_due(
                    now, TICK_US, new_fix=bool(sim.new_fixes), fix_interval_us=fix_iv_us
                )
            ):
                if gps_msg is None:
                    gps_msg = self.build(mavlink.MAVLINK_MSG_ID_GPS_RAW_INT)
                self._send(link, gps_msg)
        if self.display is not None:  # instrumentation: never impaired
            for m in self.display.streams.due(now):
                self._sendto(self.build(m).pack(self.display.mav), self.display.addr)
                self.display.mav.seq = (self.display.mav.seq + 1) % 256
        if len(self.link_imp.down):
            self._flush_down(t1)

    def advance_to(self, t_target_us: int) -> None:
        """Run physics ticks (emitting due streams) until sim time reaches t_target_us."""
        while self.sim.t_us + TICK_US <= t_target_us:
            self._tick_and_emit()

    # ------------------------------------------------------------------ receiving
    def _drain_socket(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from a previous send
                continue
            imp = self.link_imp
            if not self._impaired() and not len(imp.up):
                self._handle_datagram(data, addr)
                continue
            # each frame its own fate; in lockstep what they cause is coalesced as on a clean
            # link: the step's telemetry that got through and its ACK in one datagram, sent as
            # soon as the step is executed, then the re-ACKs of the SIM_STEP's other copies
            batch = self.clock == ClockMode.LOCKSTEP and self._batch is None
            if batch:
                self._batch = {}
            try:
                for piece in split_frames(data):  # a setpoint sent with its SIM_STEP: apart
                    cls = datagram_class(piece)
                    if cls == "clock":  # SIM_STEP: lost or duplicated, never delayed
                        for _ in range(imp.up.clock_copies()):
                            executed = self.steps_executed
                            self._handle_datagram(piece, addr)
                            if batch and self.steps_executed != executed:
                                self._flush_batch()
                                self._batch = {}
                    else:
                        if not len(imp.up):
                            self._up_held_since_wall = time.monotonic()
                        imp.up.offer(self.sim.t_s, (piece, addr), cls)
                        self._deliver_up(self.sim.t_s)
            finally:
                if batch:
                    self._flush_batch()

    def _handle_datagram(self, data: bytes, addr) -> None:
        try:
            msgs = self.parser.parse_buffer(data) or []
        except mavlink.MAVError:
            return
        # lockstep: what this datagram causes goes out as one (BATCH_MAX_BYTES), unless it is a
        # frame of an impaired link's datagram, batched whole (_drain_socket)
        batch = self.clock == ClockMode.LOCKSTEP and self._batch is None
        if batch:
            self._batch = {}
        try:
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":  # corrupt, or unsigned/badly signed
                    continue
                if (
                    msg.get_srcSystem() == self.sysid
                    and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
                ):
                    continue
                link = self._link(addr)
                self.handle(msg, link)
        finally:
            if batch:
                self._flush_batch()

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        return ts in (0, self.sysid)

    def _ack(self, link: Link, msg, command: int, result: int, result_param2: int = 0) -> None:
        self._send(
            link,
            mavlink.MAVLink_command_ack_message(
                command,
                result,
                0,
                result_param2,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
            ),
            clock=command == MAV_CMD_SIM_STEP,
        )

    def handle(self, msg, link: Link) -> None:
        """Handle one incoming message from link."""
        t = msg.get_type()
        sim, ap = self.sim, self.sim.autopilot
        if t == "HEARTBEAT":
            if msg.get_srcSystem() != self.sysid and msg.type == mavlink.MAV_TYPE_GCS:
                ap.gcs_heartbeat(sim.t_s)
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._for_us(msg):
                return
            if t == "COMMAND_LONG":
                p = (
                    msg.param1,
                    msg.param2,
                    msg.param3,
                    msg.param4,
                    msg.param5,
                    msg.param6,
                    msg.param7,
                )
            else:
                p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            self._command(msg, link, msg.command, p)
        elif t == "SET_MODE":
            if not self._for_us(msg):
                return
            if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = DENIED
            else:
                result = ap.set_mode(msg.custom_mode, sim.t_s, sim.state)
            self._ack(link, msg, mavlink.MAVLINK_MSG_ID_SET_MODE, result)
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            if not self._for_us(msg):
                return
            req = SetpointRequest.from_message(msg)
            self._count_setpoint(int(msg.time_boot_ms))
            sp = decode_setpoint(req, p_ned_m=sim.state.p_ned_m, yaw_rad=sim.state.yaw_rad)
            ap.setpoint(sp, sim.t_s, sim.state)
        elif t == "PARAM_REQUEST_LIST":
            if self._for_us(msg):
                for i, name in enumerate(self.params.names()):
                    self._send_param(link, name, i)
        elif t == "PARAM_REQUEST_READ":
            if self._for_us(msg):
                self._param_read(link, msg)
        elif t == "PARAM_SET":
            if self._for_us(msg):
                self._param_set(link, msg)
        elif t == "REQUEST_DATA_STREAM":
            if self._for_us(msg):
                self._request_data_stream(link, msg)
        elif t == "FILE_TRANSFER_PROTOCOL":
            if msg.target_system in (0, self.sysid):
                self._ftp_nak(link, msg)
        elif t == "TIMESYNC":
            if msg.tc1 == 0:  # a request; tc1 = 0 would read as one, so never 0 (at boot)
                tc1_ns = max(1, sim.t_us * 1000)
                self._send(link, mavlink.MAVLink_timesync_message(tc1_ns, msg.ts1))
        self._flush_texts()

    # ------------------------------------------------------------------ commands
    def _command(self, msg, link: Link, cmd: int, p: tuple) -> None:
        sim, ap = self.sim, self.sim.autopilot
        now, st = sim.t_s, sim.state
        result = UNSUPPORTED
        after: Callable[[], None] | None = None
        if cmd == MAV_CMD_SIM_STEP:
            self._sim_step(msg, link, p[0], p[1])
            return
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = p[0] > 0.5
            force = int(_nz(p[1])) in (FORCE_ARM_MAGIC, FORCE_DISARM_MAGIC)
            if arm and not force and not ap.armed and not self.boot.ekf_ready(now):
                result = FAILED
                self.statustext(SEV_CRITICAL, ap.flavour.prearm_text)
            else:
                result = ap.arm(arm, force, now, st)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(_nz(p[0])) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = DENIED
            else:
                number = ap.flavour.number_from_command(_nz(p[1]), _nz(p[2]))
                result = ap.set_mode(number, now, st)
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            result = ap.takeoff(self._takeoff_alt_m(p[6]), now, st)
        elif cmd == mavlink.MAV_CMD_NAV_LAND:
            result = ap.land(now, st)
        elif cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = ap.set_mode(ap.flavour.number(Mode.RTL), now, st)
        elif cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            result = ap.set_mode(ap.flavour.number(Mode.LOITER), now, st)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_message_interval(link, int(_nz(p[0])), _nz(p[1]))
        elif cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(_nz(p[0]))
            result = ACCEPTED

            def after() -> None:
                self._send(
                    link,
                    mavlink.MAVLink_message_interval_message(mid, link.streams.interval_us(mid)),
                )
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            mid = int(_nz(p[0]))
            if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION or mid in self._intervals:
                out = self.build(mid)
                result = ACCEPTED if out is not None else FAILED
                if out is not None:
                    after = lambda: self._send(link, out)  # noqa: E731
            else:
                result = DENIED
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = ACCEPTED
            out = self.build(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            after = lambda: self._send(link, out)  # noqa: E731
        elif cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            out = self.build(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
            result = FAILED if out is None else ACCEPTED  # ArduCopter: FAILED until home is set
            if out is not None:
                after = lambda: self._send(link, out)  # noqa: E731
        self._ack(link, msg, cmd, result)
        if after is not None:
            after()

    def _takeoff_alt_m(self, param7: float) -> float:
        """NAV_TAKEOFF param7 -> altitude above home: ArduCopter's is relative; PX4's is AMSL,
        NaN meaning MIS_TAKEOFF_ALT (navigator's takeoff.cpp)."""
        if self.flavour.takeoff_mode is None:
            return float(_nz(param7))
        if param7 is None or math.isnan(param7):
            return self.params["MIS_TAKEOFF_ALT"]
        return float(param7) - self.home.alt_amsl_m

    def _set_message_interval(self, link: Link, mid: int, interval_us: float) -> int:
        if mid not in self._intervals:
            return DENIED
        iv = -1 if interval_us < 0 else int(interval_us)
        link.streams.set_interval(mid, iv, self.sim.t_us)
        return ACCEPTED

    def _request_data_stream(self, link: Link, msg) -> None:
        group = DATA_STREAM_GROUPS.get(msg.req_stream_id, ())
        for mid in (m for m in group if m in self._intervals):
            if msg.start_stop == 0 or msg.req_message_rate == 0:
                link.streams.set_interval(mid, -1, self.sim.t_us)
            else:
                iv = codec.rate_hz_to_interval_us(msg.req_message_rate)
                link.streams.set_interval(mid, iv, self.sim.t_us)

    def _sim_step(self, msg, link: Link, dt_s: float, seq_param: float = 0.0) -> None:
        """SIM_STEP(param1 = dt, param2 = sequence number). A sequence number (an integer >= 1,
        exact in float32 up to 2^24) that is not newer than the last one executed is a repeat
        (the ground station's retry after a lost ACK, or a duplicate): re-ACKed with that
        number in result_param2, not stepped. 0 (or none): step unconditionally (older clients)."""
        seq = int(_nz(seq_param)) if math.isfinite(_nz(seq_param)) else 0
        if self._in_step:  # never nested (a SIM_STEP that came through a delayed path)
            return
        if self.clock != ClockMode.LOCKSTEP and self.gate.first_step_wall_s is None:
            self._ack(link, msg, MAV_CMD_SIM_STEP, DENIED, seq)
            return
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
            self._ack(link, msg, MAV_CMD_SIM_STEP, DENIED, seq)
            return
        if seq > 0 and seq <= self._last_step_seq:
            self.steps_repeated += 1
            self.gate.stepped(time.monotonic())
            self._ack(link, msg, MAV_CMD_SIM_STEP, ACCEPTED, seq)
            return
        if self.clock != ClockMode.LOCKSTEP:
            self.clock = ClockMode.LOCKSTEP
            self.statustext(SEV_NOTICE, "Lockstep resumed")
        self.gate.stepped(time.monotonic())
        self._step_target_us = max(self._step_target_us, self.sim.t_us) + codec.s_to_us(dt_s)
        self._in_step = True
        try:
            self.advance_to(self._step_target_us)
        finally:
            self._in_step = False
        self.steps_executed += 1
        if seq > 0:
            self._last_step_seq = seq
        self._ack(link, msg, MAV_CMD_SIM_STEP, ACCEPTED, seq)

    def _ftp_nak(self, link: Link, msg) -> None:
        """No MAVFTP server: NAK every request (FileNotFound for opens) so that clients such as
        MAVProxy fall back to PARAM_REQUEST_LIST at once instead of after their timeout."""
        raw = bytes(msg.payload)
        seq, session, opcode = struct.unpack_from("<HBB", raw, 0)
        err = FTP_ERR_FILE_NOT_FOUND if opcode in (4, 5, 6, 7) else FTP_ERR_UNKNOWN_COMMAND
        hdr = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_OP_NAK, 1, opcode, 0, 0, 0)
        data = hdr + bytes([err])
        payload = list(data) + [0] * (251 - len(data))
        self._send(
            link,
            mavlink.MAVLink_file_transfer_protocol_message(
                0,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                payload,
            ),
        )

    # ------------------------------------------------------------------ parameters
    def _send_param(self, link: Link, name: str, index: int) -> None:
        spec = self.params.spec(name)
        self._send(
            link,
            mavlink.MAVLink_param_value_message(
                name.encode(),
                float(self.params[name]),
                spec.mav_type,
                len(self.params),
                index,
            ),
        )

    def _param_read(self, link: Link, msg) -> None:
        if msg.param_index >= 0:
            names = list(self.params.names())
            if msg.param_index < len(names):
                self._send_param(link, names[msg.param_index], msg.param_index)
            return
        name = _param_name(msg.param_id)
        idx = self.params.index_of(name)
        if idx >= 0:
            self._send_param(link, name, idx)

    def _param_set(self, link: Link, msg) -> None:
        name = _param_name(msg.param_id)
        idx = self.params.index_of(name)
        if idx < 0:
            self.statustext(4, f"Unknown parameter {name}")
            return
        try:
            self.params.set(name, msg.param_value)
        except ParamError as e:
            self.statustext(4, str(e)[:50])
        self.sim.params_changed()
        if name.startswith("SIM_LINK_"):
            self.link_imp.set_params(ImpairmentParams.from_params(self.params))
        if name == "SIM_SPEEDUP":
            self.pacer.set_speedup(self.params["SIM_SPEEDUP"])
            self.pacer.anchor(self.sim.t_us, time.monotonic())
        # Echo the (possibly unchanged) value to every link, as ArduPilot does.
        for lk in list(self.links.values()):
            self._send_param(lk, name, idx)

    # ------------------------------------------------------------------ main loop
    def poll_once(self, max_wait_s: float = 0.05) -> None:
        """Receive what is there, advance free-running time, handle lockstep idling."""
        now = time.monotonic()
        if self.clock == ClockMode.LOCKSTEP:
            if self.gate.timed_out(now):
                self.clock = ClockMode.REALTIME
                self.pacer.set_speedup(1.0)
                self.pacer.anchor(self.sim.t_us, now)
                self.statustext(
                    SEV_NOTICE, f"Lockstep: no SIM_STEP for {self.gate.timeout_s:g}s, realtime"
                )
            elif self.gate.idle(now) and now - self._last_idle_hb_wall >= 1.0:
                self._last_idle_hb_wall = now
                hb = self.build(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
                self._send_all(hb, fate="idle heartbeat")  # by the wall clock: a class apart
            last = self.gate.last_step_wall_s
            held = last is None or now - last >= HELD_FLUSH_WALL_S  # the clock is held
            if held and len(self.link_imp.down):  # and the ground station waits: let it through
                self._flush_down(None)
            since = self._up_held_since_wall  # the ground station's own: once they waited too
            if held and since is not None and now - since >= HELD_FLUSH_WALL_S:
                self._deliver_up(None)
            wait = max_wait_s
        else:
            target = self.pacer.target_us(now)
            n = (target - self.sim.t_us) // TICK_US
            if n > MAX_CATCHUP_TICKS:  # overloaded: drop wall time rather than spiral
                n = MAX_CATCHUP_TICKS
                self.pacer.anchor(self.sim.t_us + n * TICK_US, now)
            for _ in range(max(n, 0)):
                self._tick_and_emit()
            wait = min(max_wait_s, max(0.0, self.pacer.wall_at(self.sim.t_us + TICK_US) - now))
        r, _, _ = select.select([self.sock], [], [], wait)
        if r:
            self._drain_socket()
        self._report_signing(time.monotonic())

    def _report_signing(self, now_wall_s: float) -> None:
        """New signing rejections: a log line and a STATUSTEXT, at most once per period."""
        v = self.verifier
        if v is None or v.rejects.total() == self._reported_rejects:
            return
        if now_wall_s - self._last_report_wall < SIGNING_REPORT_PERIOD_S:
            return
        self._last_report_wall = now_wall_s
        self._reported_rejects = v.rejects.total()
        print(f"[{self.sim.t_s:9.2f} s] {v.summary()}", flush=True)
        self._send_all(mavlink.MAVLink_statustext_message(SEV_NOTICE, v.statustext().encode()))

    def _count_setpoint(self, time_boot_ms: int) -> None:
        """Distinct setpoints received: copies of one (the same time_boot_ms, a ground station's
        redundancy over a lossy link, or a duplicate) count once; time 0 always counts."""
        if time_boot_ms and time_boot_ms in self._recent_setpoints:
            return
        self._recent_setpoints.append(time_boot_ms)
        self.setpoints_received += 1

    def link_report(self) -> str:
        """The vehicle log's last line about its link (tools/link_table.py reads it)."""
        return (
            f"link: setpoints received {self.setpoints_received}; lockstep steps executed "
            f"{self.steps_executed}, repeats re-ACKed {self.steps_repeated}, last seq "
            f"{self._last_step_seq}; {self.link_imp.summary()}"
        )

    def run(self, should_stop: Callable[[], bool]) -> None:
        if self.cfg.flavour == "px4":
            self.statustext(SEV_INFO, "sim_vehicle PX4 v1.16 (simulated)")
        else:
            self.statustext(SEV_INFO, "sim_vehicle ArduCopter V4.5.7 (simulated)")
        while not should_stop():
            self.poll_once()

    def close(self) -> None:
        if self.verifier is not None:  # the final counts, in the vehicle log
            print(f"[{self.sim.t_s:9.2f} s] {self.verifier.summary()}", flush=True)
        print(f"[{self.sim.t_s:9.2f} s] {self.link_report()}", flush=True)
        ru = resource.getrusage(resource.RUSAGE_SELF)  # what a flight costs the vehicle
        print(
            f"[{self.sim.t_s:9.2f} s] cpu: user {ru.ru_utime:.3f} s, system {ru.ru_stime:.3f} s "
            "(this process, start-up included)",
            flush=True,
        )
        self.sock.close()


def _signing_timestamp() -> int:
    """MAVLink 2 signing timestamp: 10 us units since 2015-01-01 (wall clock, as required)."""
    return signing_timestamp(time.time())


def _floats3(a) -> tuple[float, float, float]:
    """A 3-vector's elements as Python floats (the values ``float(x) for x in a`` gives)."""
    return float(a[0]), float(a[1]), float(a[2])


def _nz(x: float) -> float:
    """NaN (PX4-style unused param) -> 0."""
    return 0.0 if x is None or (isinstance(x, float) and math.isnan(x)) else x


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00", 1)[0].strip()


def _euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


__all__ = ["VehicleServer", "MAV_CMD_SIM_STEP"]
