"""The pre-flight sequence, as named steps: connect, streams, home, ready, mode, arm, take-off.

Each step is a function of the session that returns when its condition holds, or raises
FlightAborted with a status. What a real GCS does with ArduPilot, measured against ArduCopter
SITL (../shared/ardupilot-sitl/README.md): it streams nothing until asked, sets home only once its
EKF uses GPS (~42 s after a cold start), and changes its own mode at boot.
"""

from __future__ import annotations

from collections.abc import Callable

from ..link import codec
from . import limits as lim
from . import params as prm
from .seams import FlightAborted, FlightStatus
from .session import Session, group_rate_hz

Say = Callable[[str], None]


def connect(s: Session, say: Say) -> None:
    """The first heartbeat of an autopilot (wall-clock bound: the vehicle's clock is unknown)."""
    deadline = s.clock() + s.cfg.connect_timeout_wall_s
    while s.view.heartbeat is None:
        if s.clock() > deadline:
            raise FlightAborted(
                FlightStatus.VEHICLE_LOST,
                f"no vehicle heartbeat within {s.cfg.connect_timeout_wall_s:.0f} s",
            )
        s.check_interrupt()
        s.pump(0.2)
    say(f"vehicle: {s.view.mode}, {'armed' if s.view.heartbeat.armed else 'disarmed'}")


def streams(s: Session, say: Say) -> None:
    """SET_MESSAGE_INTERVAL for each message the loop needs; where the vehicle refuses or does
    not answer, REQUEST_DATA_STREAM for its group. Required streams are re-requested later
    whenever they fall silent (``Session.watch_streams``)."""
    fallback: list[str] = []
    groups: dict = {}  # data stream group -> the required requests it must carry
    for req in s.cfg.streams:
        ack = s.command_result(
            lambda req=req: s.link.request_message_interval(req.msg_id, req.interval_s),
            codec.Cmd.SET_MESSAGE_INTERVAL,
        )
        name = req.msg_id.name
        if ack is not None and ack.result == codec.AckResult.ACCEPTED:
            s.log.streams[name] = f"interval {req.interval_s:g} s"
            continue
        s.log.streams[name] = "not available" if not req.required else "data stream group"
        if req.required:
            group = codec.STREAM_GROUP.get(req.msg_id)
            if group is not None:
                groups.setdefault(group, []).append(req)
                s.group_fallback.add(req.msg_id)
            fallback.append(name)
    # One request per group, at the fastest rate any of its messages needs: a group request
    # resets the rate of every message in the group (ArduCopter SITL and sim_vehicle alike).
    for group, reqs in groups.items():
        s.link.request_data_stream(group, group_rate_hz(group, reqs))
    if fallback:
        say(f"streams: REQUEST_DATA_STREAM for {', '.join(fallback)}")
    s.watch_streams([r for r in s.cfg.streams if r.required])
    if s.cfg.quiet_other_streams:
        _quiet_others(s)


# Never stopped: the link's own traffic, not streams.
_KEEP_IDS = {0, 22, 77, 111, 253}  # HEARTBEAT, PARAM_VALUE, COMMAND_ACK, TIMESYNC, STATUSTEXT


def _quiet_others(s: Session, listen_wall_s: float = 1.0) -> None:
    wanted = {int(r.msg_id) for r in s.cfg.streams} | _KEEP_IDS
    deadline = s.clock() + listen_wall_s
    while s.clock() < deadline:
        s.pump(0.02)
    others = sorted(set(s.link.stats.received_ids) - wanted)
    for msg_id in others:
        s.link.request_message_interval(msg_id, -1)
    if others:
        s.event(f"streams: stopped {len(others)} the loop does not use (ids {others})")
        s.log.streams["stopped"] = ", ".join(str(i) for i in others)


def params(s: Session, say: Say) -> None:
    """Set the mission's ``[autopilot_params]`` (verified; restored after the flight)."""
    table = dict(s.cfg.autopilot_params)
    if table:
        s.log.params_before = prm.apply(s, table)
        say("autopilot parameters: " + ", ".join(f"{n} = {v:g}" for n, v in table.items()))


def limits(s: Session, say: Say) -> None:
    """Read the limits that shape GUIDED velocity control; refuse a mission that exceeds them."""
    s.log.vehicle_limits = prm.read(s, lim.LIMIT_PARAMS)
    if s.cfg.envelope is None:
        return
    lines = lim.refusals(s.cfg.envelope, s.log.vehicle_limits)
    if lines:
        raise FlightAborted(FlightStatus.REFUSED, lines[0])


def _asked(s: Session, msg: codec.MsgId) -> bool:
    return s.log.streams.get(msg.name, "").startswith("interval")


def not_ready(s: Session) -> list[str]:
    """What the vehicle still lacks before it can arm and fly GUIDED, in the order it comes."""
    v, out = s.view, []
    if v.gps is None or v.gps.fix_type < 3:
        out.append("a 3D GPS fix")
    if (v.ekf is not None or _asked(s, codec.MsgId.EKF_STATUS_REPORT)) and not (
        v.ekf is not None and v.ekf.uses_gps
    ):
        out.append("the EKF to use GPS")
    if (v.sys_status is not None and not v.sys_status.prearm_ok) or (
        v.sys_status is None and _asked(s, codec.MsgId.SYS_STATUS)
    ):
        out.append("the pre-arm checks")
    if v.global_pos is None:
        out.append("a position (GLOBAL_POSITION_INT)")
    return out


def home(s: Session, say: Say) -> None:
    """Ask for home (MAV_CMD_GET_HOME_POSITION) every second until it arrives."""
    last_ask = [-1e9]

    def has_home() -> bool:
        if s.view.home is None and s.t_s - last_ask[0] >= 1.0:
            s.link.request_home()
            last_ask[0] = s.t_s
        return s.view.home is not None

    def what() -> str:
        lacking = not_ready(s)
        return "home" + (f" ({lacking[0]})" if lacking else "")

    s.wait_until(has_home, sim_timeout_s=s.cfg.ready_timeout_s, what=what, say=say)
    h = s.view.home
    p = s.frame.to_ned(h.lat_deg, h.lon_deg, h.alt_msl_m)
    off_m = float(((p[0] - s.cfg.start_ne_m[0]) ** 2 + (p[1] - s.cfg.start_ne_m[1]) ** 2) ** 0.5)
    if off_m > s.cfg.home_tolerance_m:
        text = (
            f"warning: the vehicle's home is {off_m:.0f} m from the mission's scene.start_m: "
            "it flies the plan from where it is"
        )
        say(text)
        s.event(text)
        s.log.events.append(text)


def ready(s: Session, say: Say) -> None:
    """GPS fix, the EKF on GPS (EKF_STATUS_REPORT), the pre-arm checks (SYS_STATUS), a position."""
    s.wait_until(
        lambda: not not_ready(s),
        sim_timeout_s=s.cfg.ready_timeout_s,
        what=lambda: (not_ready(s) or ["ready"])[0],
        say=say,
    )
    s.log.ready_s = s.sim_elapsed_s


def mode(s: Session, say: Say) -> None:
    """GUIDED, once the vehicle's own boot mode change is over; confirmed in the heartbeat."""
    s.wait_until(
        lambda: (
            (s.link.latest_t_s or 0.0) >= s.cfg.boot_settle_s
            or any("Ready" in t for t in s.view.status_texts)
        ),
        sim_timeout_s=s.cfg.boot_settle_s + 5.0,
        what="the vehicle's boot to finish",
    )
    s.command("mode GUIDED", lambda: s.link.set_mode("GUIDED"), codec.Cmd.DO_SET_MODE)
    s.wait_until(lambda: s.view.mode == "GUIDED", sim_timeout_s=3.5, what="GUIDED in the heartbeat")


def _still_guided(s: Session) -> None:
    if s.view.mode != "GUIDED":
        raise FlightAborted(
            FlightStatus.MODE_CHANGED,
            f"the vehicle left GUIDED before take-off (now {s.view.mode})",
        )


def arm(s: Session, say: Say) -> None:
    s.command("arm", lambda: s.link.arm(True), codec.Cmd.COMPONENT_ARM_DISARM)

    def armed() -> bool:
        _still_guided(s)
        return s.view.heartbeat.armed

    s.wait_until(armed, sim_timeout_s=3.5, what="armed in the heartbeat")


def takeoff(s: Session, say: Say) -> None:
    cfg = s.cfg
    _still_guided(s)
    s.command(
        f"take off to {cfg.altitude_m:.0f} m",
        lambda: s.link.takeoff(cfg.altitude_m),
        codec.Cmd.NAV_TAKEOFF,
        done=lambda: (s.view.rel_alt_m or 0.0) > 0.5,  # a lost ACK: the first try flies
    )
    say(f"taking off to {cfg.altitude_m:.0f} m")
    s.wait_until(
        lambda: (s.view.rel_alt_m or 0.0) >= cfg.altitude_m - 1.5,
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


def run(s: Session, say: Say, steps=STEPS) -> None:
    for name, step in steps:
        step(s, say)
        s.event(f"pre-flight: {name} done")
