"""ArduCopter's way (../shared/ardupilot-sitl/README.md, measured there): it streams nothing until
asked (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM where refused), sets home only once its EKF uses
GPS (EKF_STATUS_REPORT), changes its own mode at boot ("ArduPilot Ready"), arms and takes off in
GUIDED (MAV_CMD_NAV_TAKEOFF, param7 relative to home) and flies GUIDED velocity setpoints."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...link import codec
from ..limits import ARDUCOPTER as ARDUCOPTER_LIMITS
from ..stream_watch import group_rate_hz
from ..types import FlightAborted, FlightStatus
from .base import Say, climb_step_s

if TYPE_CHECKING:
    from ..session import Session


def _asked(session: Session, msg: codec.MsgId) -> bool:
    return session.log.streams.get(msg.name, "").startswith("interval")


class ArduPilot:
    name = "ArduPilot"
    flight_mode = "GUIDED"
    limits = ARDUCOPTER_LIMITS
    quiet_unused_streams = False  # it streams only what was asked for (MAVProxy aside)
    repeats_fixes = True  # its SITL asked for 10 Hz with a 5 Hz GPS sends each fix twice

    def streams(self, session: Session, say: Say) -> None:
        """SET_MESSAGE_INTERVAL for each message the loop needs; where the vehicle refuses or
        does not answer, REQUEST_DATA_STREAM for its group. Then each must arrive, asked again
        until it does, and is re-requested later whenever it falls silent (``StreamWatch``)."""
        fallback: list[str] = []
        groups: dict = {}  # data stream group -> the required requests that fell back to it
        for req in session.cfg.streams:
            ack, sent = session.commands.answered(
                lambda req=req: session.link.request_message_interval(req.msg_id, req.interval_s),
                codec.Cmd.SET_MESSAGE_INTERVAL,
            )
            session.streams.on_answer(req, ack, sent)
            name = req.msg_id.name
            if ack is not None and ack.result == codec.AckResult.ACCEPTED:
                session.log.streams[name] = f"interval {req.interval_s:g} s"
                continue
            session.log.streams[name] = "not available" if not req.required else "data stream group"
            if req.required:
                group = codec.STREAM_GROUP.get(req.msg_id)
                if group is not None:
                    groups.setdefault(group, []).append(req)
                    session.streams.group_fallback.add(req.msg_id)
                fallback.append(name)
        # One request per group, at the fastest rate any of the loop's messages in it needs (not
        # only the refused ones): a group request resets the rate of every message in the group
        # (ArduCopter SITL and sim_vehicle alike), those set by an accepted interval included.
        for group in groups:
            session.link.request_data_stream(group, group_rate_hz(group, session.cfg.streams))
        if fallback:
            say(f"streams: REQUEST_DATA_STREAM for {', '.join(fallback)}")
        session.streams.confirm(session, say)  # each arrives, or is asked again (stream_watch)

    def on_connect(self, session: Session) -> None:
        """Nothing to open: ArduPilot SITL's truth (SIMSTATE) and sim_vehicle's (SIM_STATE)
        stream on the same link when asked."""

    def not_ready(self, session: Session) -> list[str]:
        v, out = session.view, []
        if v.gps is None or v.gps.fix_type < 3:
            out.append("a 3D GPS fix")
        if (v.ekf is not None or _asked(session, codec.MsgId.EKF_STATUS_REPORT)) and not (
            v.ekf is not None and v.ekf.uses_gps
        ):
            out.append("the EKF to use GPS")
        if (v.sys_status is not None and not v.sys_status.prearm_ok) or (
            v.sys_status is None and _asked(session, codec.MsgId.SYS_STATUS)
        ):
            out.append("the pre-arm checks")
        if v.global_pos is None:
            out.append("a position (GLOBAL_POSITION_INT)")
        return out

    def select_mode(self, session: Session, say: Say) -> None:
        """GUIDED, once the vehicle's own boot mode change is over; confirmed in the heartbeat."""
        session.steps.wait_until(
            lambda: (
                (session.link.latest_t_s or 0.0) >= session.cfg.boot_settle_s
                or any("Ready" in t for t in session.view.status_texts)
            ),
            sim_timeout_s=session.cfg.boot_settle_s + 5.0,
            what="the vehicle's boot to finish",
        )
        session.commands.command(
            "mode GUIDED", lambda: session.link.set_mode("GUIDED"), codec.Cmd.DO_SET_MODE
        )
        session.steps.wait_until(
            lambda: session.view.mode == "GUIDED",
            sim_timeout_s=session.commands.confirm_wait_s(),
            what="GUIDED in the heartbeat",
        )

    def check_armable_mode(self, session: Session) -> None:
        if session.view.mode != "GUIDED":
            raise FlightAborted(
                FlightStatus.MODE_CHANGED,
                f"the vehicle left GUIDED before take-off (now {session.view.mode})",
            )

    def arm(self, session: Session) -> None:
        """COMPONENT_ARM_DISARM, confirmed in the heartbeat (still in GUIDED)."""
        session.commands.command(
            "arm", lambda: session.link.arm(True), codec.Cmd.COMPONENT_ARM_DISARM
        )

        def armed() -> bool:
            self.check_armable_mode(session)
            return session.view.heartbeat.armed

        session.steps.wait_until(
            armed, sim_timeout_s=session.commands.confirm_wait_s(), what="armed in the heartbeat"
        )

    def takeoff(self, session: Session, say: Say) -> None:
        """MAV_CMD_NAV_TAKEOFF in GUIDED, param7 the altitude above home."""
        cfg = session.cfg
        self.check_armable_mode(session)
        session.commands.command(
            f"take off to {cfg.altitude_m:.0f} m",
            lambda: session.link.takeoff(cfg.altitude_m),
            codec.Cmd.NAV_TAKEOFF,
            done=lambda: (session.view.rel_alt_m or 0.0) > 0.5,  # a lost ACK: the first try flies
        )
        say(f"taking off to {cfg.altitude_m:.0f} m")
        target_m = cfg.altitude_m - 1.5
        session.steps.wait_until(
            lambda: (session.view.rel_alt_m or 0.0) >= target_m,
            sim_timeout_s=cfg.altitude_m / cfg.climb_mps * 4 + 20,
            what="take-off altitude",
            step_s=lambda: climb_step_s(session, target_m),
        )

    def enter_flight_mode(self, session: Session, say: Say) -> None:
        """Already there: ArduCopter takes off in GUIDED and stays in it."""
        self.check_armable_mode(session)

    def land(self, session: Session) -> None:
        session.commands.command("LAND", session.link.land, codec.Cmd.NAV_LAND)

    def failsafe_note(self, session: Session) -> str:
        return f"said {session.view.status_texts[-1]!r}" if session.view.status_texts else ""


ARDUPILOT = ArduPilot()
