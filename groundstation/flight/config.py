"""The flight's settings (all SI; times on the vehicle's clock unless named ``_wall_``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..link import codec
from .limits import Envelope
from .types import Pacing


@dataclass(frozen=True, kw_only=True)
class StreamRequest:
    """One message the ground station asks the vehicle to stream (SET_MESSAGE_INTERVAL)."""

    msg_id: codec.MsgId
    interval_s: float
    required: bool  # the flight cannot go on without it (re-requested while silent)


def default_streams(gps_interval_s: float = 0.2) -> tuple[StreamRequest, ...]:
    """What the loop uses, at the rates sim_vehicle streams them by default (so asking changes
    nothing there); GPS_RAW_INT at the GPS rate (one message per fix). The truth (SIM_STATE,
    SIMSTATE) and WIND are for the metrics only; EKF_STATUS_REPORT for readiness."""
    m = codec.MsgId
    return (
        StreamRequest(msg_id=m.GLOBAL_POSITION_INT, interval_s=0.1, required=True),
        StreamRequest(msg_id=m.GPS_RAW_INT, interval_s=gps_interval_s, required=True),
        StreamRequest(msg_id=m.SYS_STATUS, interval_s=0.5, required=True),
        StreamRequest(msg_id=m.EXTENDED_SYS_STATE, interval_s=1.0, required=True),
        StreamRequest(msg_id=m.HOME_POSITION, interval_s=1.0, required=False),
        StreamRequest(msg_id=m.EKF_STATUS_REPORT, interval_s=0.5, required=False),
        StreamRequest(msg_id=m.SIM_STATE, interval_s=0.1, required=False),
        StreamRequest(msg_id=m.SIMSTATE, interval_s=0.1, required=False),
        StreamRequest(msg_id=m.WIND, interval_s=1.0, required=False),
    )


@dataclass(frozen=True, kw_only=True)
class FlightConfig:
    pacing: Pacing
    speedup: float = 1.0
    dt_s: float = 0.1
    altitude_m: float = 100.0
    climb_mps: float = 5.0
    vmax_mps: float = 30.0
    altitude_gain_per_s: float = 0.8
    heartbeat_timeout_wall_s: float = 3.0  # without a vehicle heartbeat (MAVLink convention)
    step_timeout_wall_s: float = 2.0  # lockstep: to wait for a SIM_STEP ACK (retries included)
    step_retry_wall_s: float = 0.03  # lockstep: resend the same SIM_STEP (same seq) this often
    # After the vehicle is lost (no heartbeat) in real time: keep listening this long (wall,
    # divided by the speed-up) for the link to come back, and report what the vehicle did.
    link_loss_watch_wall_s: float = 20.0
    # Over a lossy link (the vehicle's sequence numbers show loss) each setpoint goes out in
    # copies until all copies are lost at most this often (CommandChannel.setpoint_copies).
    setpoint_loss_goal: float = 0.01
    max_setpoint_copies: int = 4
    # Over a lossy link the fixes in copies too: GPS_RAW_INT asked for at n times the GPS rate
    # (the autopilot repeats its latest fix), all n lost at most this often
    # (CommandChannel.fix_copies). Three fixes lost in a row at 300 ms latency leave the EKF a
    # second without one: "degraded", and the loop holds.
    fix_loss_goal: float = 0.01
    max_fix_copies: int = 3
    # Lockstep over a lossy link: each SIM_STEP in copies until a step waits for a resend (every
    # copy or its ACK lost) at most this often (CommandChannel.step_copies)
    step_resend_goal: float = 1e-2
    max_step_copies: int = 8
    # over a lossy link: tries per command until all fail at most this often
    # (CommandChannel.command_tries): a flight has about 20 commands, so ~2e-4 per flight
    command_fail_goal: float = 1e-5
    max_command_tries: int = 16
    # Latency compensation: commands take effect command_delay_s (TIMESYNC, median of the last 5)
    # after their stamp; the EKF and the MPC are told so. Below the minimum: 0 (a clean link).
    min_command_delay_s: float = 0.02
    max_command_delay_s: float = 2.0
    # per try, MAVSDK's convention; 3 tries. On the answer clock (Session.answer_now_s): the
    # vehicle's seconds in lockstep, wall seconds otherwise
    ack_timeout_s: float = 0.5
    connect_timeout_wall_s: float = 20.0  # for the first heartbeat
    # Cold start of ArduCopter SITL (wiped parameters): 3D fix ~12 s, pre-arm ~27 s, EKF on GPS
    # and home ~42 s of vehicle time (../shared/ardupilot-sitl/README.md); measured 15-135 s here
    ready_timeout_s: float = 180.0
    progress_every_s: float = 10.0  # a "waiting for ...: N s" line this often
    # ArduCopter switches itself to STABILIZE at "ArduPilot Ready" (~2.4 s after boot), which
    # overrides an earlier GUIDED: no mode change before this much uptime or that text.
    boot_settle_s: float = 3.0
    stream_silence_s: float = 3.0  # a required stream this quiet is requested again
    streams: tuple[StreamRequest, ...] = default_streams()
    # Stop, one by one (SET_MESSAGE_INTERVAL -1), the streams arriving that the loop does not use:
    # through MAVProxy --streamrate=10 they are ~3000 messages/s with SITL at 10x.
    quiet_other_streams: bool = False
    autopilot_params: tuple[tuple[str, float], ...] = ()  # set before, restored after
    # where a simulator's truth link arrives (PX4 SIH's display link): None, the autopilot's own
    # port (PX4 SITL: 19410 + instance); the child vehicle's is a free port (``--sih-out``)
    truth_port: int | None = None
    envelope: Envelope | None = None  # the mission's demands, checked against the vehicle
    start_ne_m: tuple[float, float] = (0.0, 0.0)  # where the plan starts (the expected home)
    home_tolerance_m: float = 20.0  # a home farther than this from it is reported
    degraded_hold_s: float = 5.0  # hold this long without a usable estimate, then land
    settle_tol_m: float = 2.0  # after the mission: hold the end until this close (estimate) ...
    settle_timeout_s: float = 30.0  # ... or this long
