"""The pre-flight sequence, as named steps: connect, streams, params, limits, home, ready, mode,
arm, take-off, control. One set of steps for every autopilot; what differs (the streams, the
limits, readiness, the modes, the take-off, how the flight mode is entered) is the autopilot
object's (``flight.autopilots``), chosen from the first heartbeat.

Each step is a function of the session that returns when its condition holds, or raises
FlightAborted with a status. What a real GCS does with ArduPilot, measured against ArduCopter
SITL (../shared/ardupilot-sitl/README.md): it streams nothing until asked, sets home only once its
EKF uses GPS (~42 s after a cold start), and changes its own mode at boot. PX4 SITL
(../shared/px4-sitl/README.md) streams on its own, arms in Hold and flies OFFBOARD.
"""

from __future__ import annotations

from collections.abc import Callable

from ..link import codec
from .autopilots.select import for_autopilot
from .limits import refusals
from .params import apply_params, read_params
from .session import Session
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
    session.autopilot = ap = for_autopilot(session.view.heartbeat.autopilot)
    ap.on_connect(session)
    armed = "armed" if session.view.heartbeat.armed else "disarmed"
    say(f"vehicle: {ap.name}, {session.view.mode}, {armed}")


def streams(session: Session, say: Say) -> None:
    """The streams the loop needs, the autopilot's way; then, with ``--connect`` or where the
    autopilot streams unasked, the ones it does not use are stopped."""
    session.autopilot.streams(session, say)
    if session.cfg.quiet_other_streams or session.autopilot.quiet_unused_streams:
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
    """Read the limits that shape the autopilot's velocity control; refuse a mission that
    exceeds them."""
    ap = session.autopilot
    session.log.vehicle_limits = read_params(session, ap.limits.read)
    if session.cfg.envelope is None:
        return
    lines = refusals(session.cfg.envelope, session.log.vehicle_limits, ap.limits)
    if lines:
        raise FlightAborted(FlightStatus.REFUSED, lines[0])


def not_ready(session: Session) -> list[str]:
    """What the vehicle still lacks before it can arm, in the order it comes (the autopilot's)."""
    return session.autopilot.not_ready(session)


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
    """Until the autopilot's readiness holds (ArduPilot: GPS fix, the EKF on GPS, the pre-arm
    checks, a position; PX4: GPS fix, EKF2's position, STANDBY, the pre-arm checks)."""
    session.steps.wait_until(
        lambda: not not_ready(session),
        sim_timeout_s=session.cfg.ready_timeout_s,
        what=lambda: (not_ready(session) or ["ready"])[0],
        say=say,
    )
    session.log.ready_s = session.steps.elapsed_s


def mode(session: Session, say: Say) -> None:
    """The mode the autopilot arms in (GUIDED; PX4: Hold), confirmed in the heartbeat."""
    session.autopilot.select_mode(session, say)


def arm(session: Session, say: Say) -> None:
    """Arm, the autopilot's way (confirmed in the heartbeat, or by the ACK where the take-off
    must follow at once)."""
    session.autopilot.arm(session)


def takeoff(session: Session, say: Say) -> None:
    session.autopilot.takeoff(session, say)


def fixes(session: Session, say: Say) -> None:
    """Over a lossy link, each GPS fix in copies: GPS_RAW_INT asked for at ``fix_copies`` times
    its rate, sized to the loss the vehicle's sequence numbers have shown since the connection
    (the climb included). ArduCopter streams GPS_RAW_INT at the asked rate, repeating its latest
    fix (SITL asked for 10 Hz with its 5 Hz GPS sends each twice, the same time_usec); the EKF
    fuses each fix once. An autopilot that sends only new fixes (PX4) is not asked. A refusal
    leaves one of each."""
    n = session.commands.fix_copies()
    req = session.streams.own_interval(codec.MsgId.GPS_RAW_INT)
    if n <= 1 or req is None or not session.autopilot.repeats_fixes:
        return
    interval_s = req.interval_s / n
    ack, _ = session.commands.answered(
        lambda: session.link.request_message_interval(req.msg_id, interval_s),
        codec.Cmd.SET_MESSAGE_INTERVAL,
    )
    loss = f"{session.commands.observed_loss():.0%} of the telemetry lost"
    if ack is None or ack.result != codec.AckResult.ACCEPTED:
        answer = "no answer" if ack is None else ack.result_name
        session.event(f"fixes: {n} copies of each asked for ({loss}): {answer}, one each")
        return
    session.streams.set_interval(req.msg_id, interval_s)
    session.log.streams[req.msg_id.name] += f"; {n} copies of each fix in flight"
    text = f"fixes: {n} copies of each ({loss}): GPS_RAW_INT every {interval_s:.3g} s"
    session.event(text)
    say(text)


def control(session: Session, say: Say) -> None:
    """The mode the mission is flown in, entered the autopilot's way (GUIDED: already; PX4:
    OFFBOARD once setpoints stream)."""
    session.autopilot.enter_flight_mode(session, say)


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
    ("fixes", fixes),
    ("control", control),
)


def run(session: Session, say: Say, steps=STEPS) -> None:
    """The steps, then the flight's own (``Session.extra_steps``, e.g. ``wind_step``)."""
    for name, step in (*steps, *session.extra_steps):
        step(session, say)
        session.event(f"pre-flight: {name} done")
