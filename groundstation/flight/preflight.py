"""The pre-flight sequence, as named steps: connect, streams, home, ready, mode, arm, take-off.

Each step is a function of the session that returns when its condition holds, or raises
FlightAborted with a status. What a real GCS does with ArduPilot, measured against ArduCopter
SITL (../shared/ardupilot-sitl/README.md): it streams nothing until asked, sets home only once its
EKF uses GPS (~42 s after a cold start), and changes its own mode at boot.
"""

from __future__ import annotations

from collections.abc import Callable

from ..link import codec
from .limits import LIMIT_PARAMS, refusals
from .params import apply_params, read_params
from .session import Session
from .stream_watch import group_rate_hz
from .types import FlightAborted, FlightStatus

Say = Callable[[str], None]


def connect(session: Session, say: Say) -> None:
    """The first heartbeat of an autopilot (wall-clock bound: the vehicle's clock is unknown)."""
    deadline = session.clock() + session.cfg.connect_timeout_wall_s
    while session.view.heartbeat is None:
        if session.clock() > deadline:
            raise FlightAborted(
                FlightStatus.VEHICLE_LOST,
                f"no vehicle heartbeat within {session.cfg.connect_timeout_wall_s:.0f} s",
            )
        session.check_interrupt()
        session.pump(0.2)
    say(f"vehicle: {session.view.mode}, {'armed' if session.view.heartbeat.armed else 'disarmed'}")


def streams(session: Session, say: Say) -> None:
    """SET_MESSAGE_INTERVAL for each message the loop needs; where the vehicle refuses or does
    not answer, REQUEST_DATA_STREAM for its group. Then each must arrive, asked again until it
    does, and is re-requested later whenever it falls silent (``StreamWatch``)."""
    fallback: list[str] = []
    groups: dict = {}  # data stream group -> the required requests it must carry
    for req in session.cfg.streams:
        ack = session.commands.result(
            lambda req=req: session.link.request_message_interval(req.msg_id, req.interval_s),
            codec.Cmd.SET_MESSAGE_INTERVAL,
        )
        session.streams.on_answer(req, ack)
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
    # One request per group, at the fastest rate any of its messages needs: a group request
    # resets the rate of every message in the group (ArduCopter SITL and sim_vehicle alike).
    for group, reqs in groups.items():
        session.link.request_data_stream(group, group_rate_hz(group, reqs))
    if fallback:
        say(f"streams: REQUEST_DATA_STREAM for {', '.join(fallback)}")
    session.streams.confirm(session, say)  # each arrives, or is asked again (stream_watch)
    if session.cfg.quiet_other_streams:
        _quiet_others(session)


# Never stopped: the link's own traffic, not streams.
_KEEP_IDS = {0, 22, 77, 111, 253}  # HEARTBEAT, PARAM_VALUE, COMMAND_ACK, TIMESYNC, STATUSTEXT


def _quiet_others(session: Session, listen_wall_s: float = 1.0) -> None:
    wanted = {int(r.msg_id) for r in session.cfg.streams} | _KEEP_IDS
    deadline = session.clock() + listen_wall_s
    while session.clock() < deadline:
        session.pump(0.02)
    others = sorted(set(session.link.stats.received_ids) - wanted)
    for msg_id in others:
        session.link.request_message_interval(msg_id, -1)
    if others:
        session.event(f"streams: stopped {len(others)} the loop does not use (ids {others})")
        session.log.streams["stopped"] = ", ".join(str(i) for i in others)


def params(session: Session, say: Say) -> None:
    """Set the mission's ``[autopilot_params]`` (verified; restored after the flight)."""
    table = dict(session.cfg.autopilot_params)
    if table:
        session.log.params_before = apply_params(session, table)
        say("autopilot parameters: " + ", ".join(f"{n} = {v:g}" for n, v in table.items()))


def limits(session: Session, say: Say) -> None:
    """Read the limits that shape GUIDED velocity control; refuse a mission that exceeds them."""
    session.log.vehicle_limits = read_params(session, LIMIT_PARAMS)
    if session.cfg.envelope is None:
        return
    lines = refusals(session.cfg.envelope, session.log.vehicle_limits)
    if lines:
        raise FlightAborted(FlightStatus.REFUSED, lines[0])


def _asked(session: Session, msg: codec.MsgId) -> bool:
    return session.log.streams.get(msg.name, "").startswith("interval")


def not_ready(session: Session) -> list[str]:
    """What the vehicle still lacks before it can arm and fly GUIDED, in the order it comes."""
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


def home(session: Session, say: Say) -> None:
    """Ask for home (MAV_CMD_GET_HOME_POSITION) every second until it arrives."""
    last_ask = [-1e9]

    def has_home() -> bool:
        if session.view.home is None and session.t_s - last_ask[0] >= 1.0:
            session.link.request_home()
            last_ask[0] = session.t_s
        return session.view.home is not None

    def what() -> str:
        lacking = not_ready(session)
        return "home" + (f" ({lacking[0]})" if lacking else "")

    session.steps.wait_until(
        has_home, sim_timeout_s=session.cfg.ready_timeout_s, what=what, say=say
    )
    h = session.view.home
    p = session.frame.to_ned(h.lat_deg, h.lon_deg, h.alt_msl_m)
    off_m = float(
        ((p[0] - session.cfg.start_ne_m[0]) ** 2 + (p[1] - session.cfg.start_ne_m[1]) ** 2) ** 0.5
    )
    if off_m > session.cfg.home_tolerance_m:
        text = (
            f"warning: the vehicle's home is {off_m:.0f} m from the mission's scene.start_m: "
            "it flies the plan from where it is"
        )
        say(text)
        session.event(text)
        session.log.events.append(text)


def ready(session: Session, say: Say) -> None:
    """GPS fix, the EKF on GPS (EKF_STATUS_REPORT), the pre-arm checks (SYS_STATUS), a position."""
    session.steps.wait_until(
        lambda: not not_ready(session),
        sim_timeout_s=session.cfg.ready_timeout_s,
        what=lambda: (not_ready(session) or ["ready"])[0],
        say=say,
    )
    session.log.ready_s = session.steps.elapsed_s


def mode(session: Session, say: Say) -> None:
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
        lambda: session.view.mode == "GUIDED", sim_timeout_s=3.5, what="GUIDED in the heartbeat"
    )


def _still_guided(session: Session) -> None:
    if session.view.mode != "GUIDED":
        raise FlightAborted(
            FlightStatus.MODE_CHANGED,
            f"the vehicle left GUIDED before take-off (now {session.view.mode})",
        )


def arm(session: Session, say: Say) -> None:
    session.commands.command("arm", lambda: session.link.arm(True), codec.Cmd.COMPONENT_ARM_DISARM)

    def armed() -> bool:
        _still_guided(session)
        return session.view.heartbeat.armed

    session.steps.wait_until(armed, sim_timeout_s=3.5, what="armed in the heartbeat")


def takeoff(session: Session, say: Say) -> None:
    cfg = session.cfg
    _still_guided(session)
    session.commands.command(
        f"take off to {cfg.altitude_m:.0f} m",
        lambda: session.link.takeoff(cfg.altitude_m),
        codec.Cmd.NAV_TAKEOFF,
        done=lambda: (session.view.rel_alt_m or 0.0) > 0.5,  # a lost ACK: the first try flies
    )
    say(f"taking off to {cfg.altitude_m:.0f} m")
    session.steps.wait_until(
        lambda: (session.view.rel_alt_m or 0.0) >= cfg.altitude_m - 1.5,
        sim_timeout_s=cfg.altitude_m / cfg.climb_mps * 4 + 20,
        what="take-off altitude",
    )


STEPS: tuple[tuple[str, Callable[[Session, Say], None]], ...] = (
    ("connect", connect),
    ("streams", streams),
    ("params", params),
    ("limits", limits),
    ("home", home),
    ("ready", ready),
    ("mode", mode),
    ("arm", arm),
    ("take-off", takeoff),
)


def run(session: Session, say: Say, steps=STEPS) -> None:
    """The steps, then the flight's own (``Session.extra_steps``, e.g. ``wind_step``)."""
    for name, step in (*steps, *session.extra_steps):
        step(session, say)
        session.event(f"pre-flight: {name} done")
