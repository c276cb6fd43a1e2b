"""PX4's way (../shared/px4-sitl/README.md, observed on PX4 SITL with SIH; PX4's source as cited
there): it streams on its own from boot, so the streams step checks that the needed ones arrive
and asks (SET_MESSAGE_INTERVAL) only for those that do not; its limits are MPC_* parameters; it
is ready when its heartbeat says STANDBY (the pre-flight checks, EKF2 and GPS among them, pass:
system_status 0 until then) and SYS_STATUS's pre-arm bit is healthy; it arms in Hold
(AUTO.LOITER, its boot mode), takes off through MAV_CMD_NAV_TAKEOFF with param7 the AMSL
altitude (AUTO.TAKEOFF, then AUTO.LOITER at the altitude), refuses OFFBOARD until setpoints
stream, and falls back to position hold COM_OF_LOSS_T after they stop. So velocity setpoints
stream (``Session.start_setpoint_stream``) before OFFBOARD (main mode 6) is asked for, and keep
streaming through every wait until LAND (AUTO.LAND, MAV_CMD_NAV_LAND)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ...link import codec, px4
from ..limits import PX4 as PX4_LIMITS
from ..types import FlightAborted, FlightStatus
from .base import Say, climb_step_s

if TYPE_CHECKING:
    from ..session import Session

MAV_STATE_STANDBY = 3
MAV_STATE_CRITICAL = 5
HOLD = "LOITER"  # AUTO.LOITER: PX4's Hold, its boot mode; armable
TAKEOFF = "TAKEOFF"  # AUTO.TAKEOFF
# PX4 accepts OFFBOARD once setpoints have streamed for a while (1 s at 20 Hz observed):
# stream this long (vehicle time) before the first request.
SETPOINTS_BEFORE_OFFBOARD_S = 1.0
OFFBOARD_TRIES = 4
LISTEN_WALL_S = 1.0  # the streams step: how long to listen for what arrives unasked
DRAIN_AFTER_WALL_S = 0.05  # on_connect: how long PX4 has the stream requests before the drain
TAKEOFF_TRIES = 3
# a heartbeat this long (vehicle time) after the arming and the take-off says how they are now
# (1 Hz heartbeats; the receiver stamps one with its latest vehicle time)
HEARTBEAT_AFTER_S = 1.5


def disarmed_on_the_ground(
    texts: list[str], heartbeat: codec.Heartbeat | None, told_s: float
) -> bool:
    """PX4 disarmed before it climbed: it said so in ``texts`` (its STATUSTEXTs since the
    take-off was sent), or ``heartbeat`` (the latest) came ``HEARTBEAT_AFTER_S`` or more of
    vehicle time after ``told_s`` (when it was armed and told to take off) and says disarmed."""
    if any("auto preflight disarm" in t for t in texts):
        return True
    if heartbeat is None or heartbeat.t_s is None:
        return False
    return heartbeat.t_s >= told_s + HEARTBEAT_AFTER_S and not heartbeat.armed


class Px4:
    name = "PX4"
    flight_mode = "OFFBOARD"
    limits = PX4_LIMITS
    # ATTITUDE at 100 Hz, HIGHRES_IMU, ODOMETRY, ... unasked: at speed-up 10 thousands of
    # messages per wall second the loop does not use, so they are stopped
    quiet_unused_streams = True
    # its GPS_RAW_INT stream sends on a sensor_gps update (src/modules/mavlink/streams/
    # GPS_RAW_INT.hpp): asked for 20 Hz, its SITL sends each fix once (measured)
    repeats_fixes = False

    # ---------------------------------------------------------------- streams
    def streams(self, session: Session, say: Say) -> None:
        """``on_connect`` has asked for each needed stream at the loop's rate (PX4 streams
        GLOBAL_POSITION_INT at 50 Hz unasked: 500 messages per wall second at speed-up 10, five
        times what the loop reads). Listen, and measure what arrives: a needed stream that
        does not is asked for again, waiting for its ACK. The rates are measured rather than
        taken from the ACKs, which carry no message id. The simulator's truth is not on this
        link: it comes from SIH's display link (``on_connect``)."""
        received = session.link.stats.received
        before = {r.msg_id.name: received[r.msg_id.name] for r in session.cfg.streams}
        t0, deadline = session.link.latest_t_s or 0.0, session.clock() + LISTEN_WALL_S
        while session.clock() < deadline:
            session.pump(0.02)
        span_s = max((session.link.latest_t_s or 0.0) - t0, 1e-9)  # vehicle time
        missing: list[str] = []
        for req in session.cfg.streams:
            name = req.msg_id.name
            n = received[name] - before[name]
            if not (n or req.required or req.msg_id == codec.MsgId.HOME_POSITION):
                session.log.streams[name] = "not sent by PX4"
                continue
            if n:
                session.log.streams[name] = (
                    f"interval {req.interval_s:g} s asked; {n} arrived in {span_s:.1f} s of "
                    "vehicle time"
                )
                continue
            missing.append(name)
            ack = session.commands.result(
                lambda req=req: session.link.request_message_interval(req.msg_id, req.interval_s),
                codec.Cmd.SET_MESSAGE_INTERVAL,
            )
            session.log.streams[name] = f"silent; interval {req.interval_s:g} s asked again: " + (
                "unanswered" if ack is None else ack.result_name
            )
        if missing:
            say(f"streams: {', '.join(missing)} silent, asked again")
        session.streams.watch([r for r in session.cfg.streams if r.required], session.t_s)

    def on_connect(self, session: Session) -> None:
        """Stop the fast streams the loop never reads (at speed-up 10 they are more than this
        process decodes on a loaded machine), then listen to SIH's display link
        (HIL_STATE_QUATERNION at 25 Hz) on 127.0.0.1:19410 + N, N = MAV_SYS_ID - 1; say why not
        where that fails."""
        for req in session.cfg.streams:  # the needed ones at the loop's rates
            if req.required or req.msg_id == codec.MsgId.HOME_POSITION:
                session.link.request_message_interval(req.msg_id, req.interval_s)
        for msg_id in px4.UNUSED_FAST_STREAMS:
            session.link.request_message_interval(msg_id, -1)
        # What waits in the socket was sent before that, at full rate: seconds old on a loaded
        # machine, and every answer would queue behind it. Dropped, once PX4 has had the
        # requests (a few ms; its streams then slow to the rates asked).
        end = session.clock() + DRAIN_AFTER_WALL_S
        while session.clock() < end:
            pass
        dropped = session.link.discard_pending()
        session.log.events.append(f"connect: {dropped} datagrams of the unasked streams dropped")
        sysid = getattr(session.link, "vehicle_sysid", None) or 1
        port = session.cfg.truth_port or px4.truth_port(sysid)
        try:
            session.truth = px4.TruthListener(port)
        except OSError as e:
            session.log.truth_unavailable = f"cannot listen on udp 127.0.0.1:{port} ({e})"
            return
        session.log.truth_source = f"PX4 SIH display link, udp 127.0.0.1:{port}"

    # ---------------------------------------------------------------- limits, readiness

    def not_ready(self, session: Session) -> list[str]:
        v, out = session.view, []
        if v.gps is None or v.gps.fix_type < 3:
            out.append("a 3D GPS fix")
        if v.global_pos is None:
            out.append("a position (GLOBAL_POSITION_INT: EKF2's global position)")
        if v.heartbeat is None or v.heartbeat.system_status < MAV_STATE_STANDBY:
            out.append("the pre-flight checks (EKF2, GPS: the heartbeat's STANDBY)")
        if v.sys_status is None or not v.sys_status.prearm_ok:
            out.append("the pre-arm checks (SYS_STATUS)")
        return out

    # ---------------------------------------------------------------- modes
    def _set_mode(self, session: Session, name: str) -> codec.CommandAck | None:
        main, sub = px4.mode_numbers(name)
        return session.commands.result(
            lambda: session.link.command_long(
                codec.Cmd.DO_SET_MODE, codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub
            ),
            codec.Cmd.DO_SET_MODE,
        )

    def select_mode(self, session: Session, say: Say) -> None:
        """Hold (AUTO.LOITER) unless it is in it already: after a landing PX4 returns to the
        last mode asked for (OFFBOARD), which cannot arm."""
        if session.view.mode == HOLD:
            return
        session.commands.command(
            "mode Hold (AUTO.LOITER)",
            lambda: session.link.command_long(
                codec.Cmd.DO_SET_MODE,
                codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                *px4.mode_numbers(HOLD),
            ),
            codec.Cmd.DO_SET_MODE,
        )
        session.steps.wait_until(
            lambda: session.view.mode == HOLD,
            sim_timeout_s=session.commands.confirm_wait_s(),
            what="Hold in the heartbeat",
        )

    def check_armable_mode(self, session: Session) -> None:
        if session.view.mode not in (HOLD, TAKEOFF):
            raise FlightAborted(
                FlightStatus.MODE_CHANGED,
                f"the vehicle left Hold before take-off (now {session.view.mode})",
            )

    def arm(self, session: Session) -> None:
        """COMPONENT_ARM_DISARM, confirmed by its ACK only (PX4 acknowledges once armed): the
        take-off must follow within COM_DISARM_PRFLT (10 s of vehicle time, 1 s of wall time at
        speed-up 10), and the heartbeat says so a heartbeat period (1 s) and the link's delay
        later."""
        self.check_armable_mode(session)
        session.commands.command(
            "arm", lambda: session.link.arm(True), codec.Cmd.COMPONENT_ARM_DISARM
        )

    def takeoff(self, session: Session, say: Say) -> None:
        """MAV_CMD_NAV_TAKEOFF, param7 = home's AMSL altitude + the mission's, param4-6 NaN;
        AUTO.TAKEOFF climbs, then AUTO.LOITER holds there. Armed, PX4 disarms after
        COM_DISARM_PRFLT (10 s of vehicle time, 1 s of wall time at speed-up 10) unless it has
        taken off: on a loaded machine it sometimes stayed on the ground in AUTO.TAKEOFF until
        then ("Disarmed by auto preflight disarming"); the ground station then selects Hold,
        sends the take-off first (PX4 accepts it disarmed: AUTO.TAKEOFF) and arms in it, up
        to ``TAKEOFF_TRIES`` times in all. It knows PX4 disarmed from its STATUSTEXT or from a
        heartbeat that says disarmed ``HEARTBEAT_AFTER_S`` after the take-off was accepted: the
        text can be lost when a slow ground station's socket overflows, or come before the
        take-off command when the ground station took over 1 s (wall) to send it."""
        cfg = session.cfg
        amsl_m = session.view.home.alt_msl_m + cfg.altitude_m
        target_m = cfg.altitude_m - 1.5  # there: within 1.5 m

        def take_off() -> None:
            session.commands.command(
                f"take off to {cfg.altitude_m:.0f} m ({amsl_m:.1f} m AMSL)",
                # yaw, latitude, longitude NaN: "here, as it is" (as MAVSDK sends it)
                lambda: session.link.command_long(
                    codec.Cmd.NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, amsl_m
                ),
                codec.Cmd.NAV_TAKEOFF,
                done=lambda: (session.view.rel_alt_m or 0.0) > 0.5,
            )

        for attempt in range(TAKEOFF_TRIES):
            n_texts = len(session.view.status_texts)
            if attempt:  # AUTO.TAKEOFF first, then arm: it climbs as it arms
                session.log.events.append("take-off: disarmed before it climbed; again")
                self.select_mode(session, say)
                take_off()
                self.arm(session)
            else:
                self.check_armable_mode(session)
                take_off()
            say(f"taking off to {cfg.altitude_m:.0f} m")
            told_s = session.t_s  # armed and told to take off by now

            def disarmed(n_texts=n_texts, told_s=told_s) -> bool:
                v = session.view
                return disarmed_on_the_ground(v.status_texts[n_texts:], v.heartbeat, told_s)

            def there() -> bool:
                if disarmed():
                    return True
                self.check_armable_mode(session)
                high = (session.view.rel_alt_m or 0.0) >= target_m
                return high and session.view.mode == HOLD

            session.steps.wait_until(
                there,
                sim_timeout_s=cfg.altitude_m / cfg.climb_mps * 4 + 20,
                what="take-off altitude and Hold",
                step_s=lambda: climb_step_s(session, target_m),
            )
            if not disarmed():
                return
        raise FlightAborted(
            FlightStatus.COMMAND_REJECTED,
            f"take-off: disarmed by PX4 before it climbed, {TAKEOFF_TRIES} times",
        )

    def enter_flight_mode(self, session: Session, say: Say) -> None:
        """Velocity setpoints (zero) stream first; then OFFBOARD is asked for until accepted
        (PX4 answers "Switching to Offboard is currently not available" until it has seen
        them), and confirmed in the heartbeat. From here on every wait streams setpoints."""
        session.start_setpoint_stream()
        t0 = session.t_s
        session.steps.wait_until(
            lambda: session.t_s - t0 >= SETPOINTS_BEFORE_OFFBOARD_S,
            sim_timeout_s=SETPOINTS_BEFORE_OFFBOARD_S + 5.0,
            what="setpoints streaming before OFFBOARD",
        )
        ack = None
        for _ in range(OFFBOARD_TRIES):
            ack = self._set_mode(session, "OFFBOARD")
            if ack is not None and ack.result == codec.AckResult.ACCEPTED:
                break
            t1 = session.t_s
            session.steps.wait_until(
                lambda t1=t1: session.t_s - t1 >= SETPOINTS_BEFORE_OFFBOARD_S,
                sim_timeout_s=SETPOINTS_BEFORE_OFFBOARD_S + 5.0,
                what="setpoints streaming before OFFBOARD",
            )
        else:
            hint = f" ({session.view.status_texts[-1]})" if session.view.status_texts else ""
            result = "no COMMAND_ACK" if ack is None else ack.result_name
            raise FlightAborted(FlightStatus.COMMAND_REJECTED, f"mode OFFBOARD: {result}{hint}")
        session.log.events.append(
            f"mode OFFBOARD: accepted after {session.t_s - t0:.1f} s of setpoints"
        )
        session.steps.wait_until(
            lambda: session.view.mode == "OFFBOARD",
            sim_timeout_s=session.commands.confirm_wait_s(),
            what="OFFBOARD in the heartbeat",
        )

    def land(self, session: Session) -> None:
        """AUTO.LAND (MAV_CMD_NAV_LAND); the setpoint stream ends with it."""
        session.commands.command("LAND", session.link.land, codec.Cmd.NAV_LAND)
        session.stop_setpoint_stream()

    def failsafe_note(self, session: Session) -> str:
        """What the vehicle says of a mode change out of OFFBOARD: its failsafe state and last
        STATUSTEXT (COM_OF_LOSS_T: "Failsafe activated", position hold)."""
        hb = session.view.heartbeat
        parts = []
        if hb is not None and hb.system_status == MAV_STATE_CRITICAL:
            parts.append("in failsafe (CRITICAL)")
        if session.view.status_texts:
            parts.append(f"said {session.view.status_texts[-1]!r}")
        return "; ".join(parts)


PX4 = Px4()
