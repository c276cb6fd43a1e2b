"""Commands and their COMMAND_ACKs, sized to the link: tries and setpoint copies follow the loss
the vehicle's sequence numbers show, ACK waits follow the TIMESYNC round trip, and the TIMESYNC
answers give the delay from a command's stamp to its effect (latency compensation).

Waits are on the injected answer clock (``Session.answer_now_s``, ``Session.await_answer``): in
lockstep the vehicle's clock, stepped while waiting, since a link's latency is vehicle time and a
vehicle whose clock stands still never answers across it; otherwise the wall clock, pumping.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..link import codec
from .config import FlightConfig
from .types import FlightAborted, FlightStatus, Link, Pacing

Clock = Callable[[], float]
Wait = Callable[[float], None]


class CommandChannel:
    def __init__(
        self,
        link: Link,
        cfg: FlightConfig,
        *,
        clock: Clock,
        vehicle_now_s: Callable[[], float],
        wait: Wait,
        events: list[str],
        status_texts: list[str],
    ):
        self.link, self.cfg, self.clock, self.wait = link, cfg, clock, wait
        self.vehicle_now_s = vehicle_now_s  # when the vehicle handles what is sent now
        self.events = events  # the flight's own notes (FlightLog.events): each command's fate
        self.status_texts = status_texts  # the vehicle's (the hint of a rejection)
        self._acks: dict[int, codec.CommandAck] = {}
        self._timesync_sent: dict[int, float] = {}  # ts1 (ns) -> answer clock when sent
        self._rtts_s: list[float] = []  # recent round trips (answer clock): TIMESYNC, ACKs, params
        self._asked_s: dict[int, float] = {}  # command id -> first send of its exchange
        self._rtt_probed = False
        self._delays_s: list[float] = []  # recent command delays (TIMESYNC), newest last
        self.command_delay_s = 0.0  # vehicle time from a command's stamp to its effect

    # ---------------------------------------------------------------- receive
    def on_ack(self, rec: codec.CommandAck) -> None:
        self._acks[rec.command] = rec
        asked = self._asked_s.pop(rec.command, None)
        if asked is not None:  # late or not: how long this link holds an answer
            self.observe_round_trip(self.clock() - asked)

    def observe_round_trip(self, rtt_s: float) -> None:
        """A request's answer came ``rtt_s`` after its first send (an ACK, a PARAM_VALUE, a
        TIMESYNC; answer clock): the ACK waits follow the last five (a proxy's backlog holds
        answers for seconds on a loaded machine)."""
        self._rtts_s = [*self._rtts_s[-4:], rtt_s]

    def on_timesync(self, rec: codec.TimeSync) -> None:
        sent = None if rec.tc1_ns == 0 else self._timesync_sent.pop(rec.ts1_ns, None)
        if sent is None:
            return  # the vehicle's own request, or not an answer to ours
        self.observe_round_trip(self.clock() - sent)
        delay = (rec.tc1_ns - rec.ts1_ns) * 1e-9
        if not (0.0 <= delay <= self.cfg.max_command_delay_s):
            return
        self._delays_s = [*self._delays_s[-4:], delay]
        d = float(np.median(self._delays_s))
        self.command_delay_s = d if d >= self.cfg.min_command_delay_s else 0.0

    # ---------------------------------------------------------------- latency
    def send_timesync(self) -> None:
        """TIMESYNC with ts1 = ``vehicle_now_s()``, the vehicle's clock when it handles it: the
        vehicle answers with its clock then (tc1), so tc1 - ts1 is how much later than its stamp
        a command we send now takes effect (uplink latency in lockstep; in real time also the
        age of the telemetry our clock follows)."""
        ts1 = max(1, round(self.vehicle_now_s() * 1e9))
        if len(self._timesync_sent) > 32:
            self._timesync_sent.clear()
        self._timesync_sent[ts1] = self.clock()
        self.link.send_timesync(ts1)

    def ack_timeout_s(self) -> float:
        """How long to wait for one COMMAND_ACK (answer clock): ``cfg.ack_timeout_s``, or 2.5 round trips
        (median of the last 5: TIMESYNC answers, COMMAND_ACKs and PARAM_VALUEs, each from the
        first send of its exchange, late ones included) on a slower link, so that a late ACK is not taken
        for the answer to the next try or the next command of the same id. Before the first
        command one TIMESYNC round trip is measured (bounded by connect timeout / 4), so that
        the first waits already fit the link."""
        if not self._rtts_s and not self._rtt_probed:
            self._rtt_probed = True
            self.send_timesync()
            end = self.clock() + self.cfg.connect_timeout_wall_s / 4
            while not self._rtts_s and self.clock() < end:
                self.wait(0.01)
        if not self._rtts_s:
            return self.cfg.ack_timeout_s
        return max(self.cfg.ack_timeout_s, 2.5 * float(np.median(self._rtts_s)))

    # ---------------------------------------------------------------- loss
    def observed_loss(self) -> float:
        """The share of the vehicle's messages missing from its sequence numbers (0 until 50
        have been accounted for)."""
        st = self.link.stats
        seen = st.lost + st.received_total
        return 0.0 if st.lost <= 0 or seen < 50 else min(st.lost / seen, 0.95)

    def _copies(self, goal: float, at_most: int) -> int:
        """The fewest copies that are all lost at most ``goal`` of the time at the observed
        loss p (one way): p^n <= goal, 1 <= n <= ``at_most``."""
        p = self.observed_loss()
        if p <= 0:
            return 1
        n = math.ceil(math.log(goal) / math.log(p))
        return max(1, min(n, at_most))

    def fix_copies(self) -> int:
        """How many copies of each GPS fix to ask the vehicle for over this link (downlink loss,
        ``fix_loss_goal``, at most ``max_fix_copies``)."""
        return self._copies(self.cfg.fix_loss_goal, self.cfg.max_fix_copies)

    def setpoint_copies(self) -> int:
        """How many copies of each setpoint to send so that, at the datagram loss the vehicle's
        own sequence numbers show (downlink; the uplink is taken to be as lossy), all are lost
        at most ``setpoint_loss_goal`` of the time: p^n <= goal, n <= ``max_setpoint_copies``.
        A lost setpoint is worse than a late one: the vehicle keeps the previous target while
        the estimator's model flies the new one, and its velocity innovations get gated."""
        return self._copies(self.cfg.setpoint_loss_goal, self.cfg.max_setpoint_copies)

    def step_copies(self) -> int:
        """How many copies of each lockstep SIM_STEP to send: the vehicle executes the first to
        arrive and ACKs every copy, so a step waits for a resend only when each copy or its ACK
        is lost (q = 1 - (1 - p)^2 per copy, p the observed loss): q^n <= ``step_resend_goal``,
        n <= ``max_step_copies``. A copy costs a frame in the step's one datagram and a re-ACK;
        a resend costs the wait before it (StepClock)."""
        return self._tries(self.cfg.step_resend_goal, 1, self.cfg.max_step_copies)

    def _tries(self, goal: float, at_least: int, at_most: int) -> int:
        """The fewest round trips that all fail at most ``goal`` of the time, each failing
        when the request or its answer is lost (the observed loss p each way)."""
        p = self.observed_loss()
        q = 1.0 - (1.0 - p) ** 2
        if q <= 0:
            return at_least
        n = math.ceil(math.log(goal) / math.log(q))
        return max(at_least, min(n, at_most))

    HEARTBEAT_PERIOD_S = 1.0  # ArduPilot's and PX4's HEARTBEAT: 1 Hz
    CONFIRM_WAIT_S = 3.5  # on a clean link: three heartbeats and a half

    def confirm_wait_s(self) -> float:
        """How long (vehicle time) to wait for a command's effect to show in the heartbeat (the
        mode, armed): ``CONFIRM_WAIT_S``, or over a lossy link enough heartbeat periods that every
        heartbeat is lost at most ``command_fail_goal`` of the time (p^n <= goal, n <=
        ``max_command_tries``), as the command's own tries are sized. The wait ends with the first
        heartbeat that shows it, so a longer one costs nothing when the heartbeats come."""
        beats = self._copies(self.cfg.command_fail_goal, self.cfg.max_command_tries)
        return max(self.CONFIRM_WAIT_S, (beats + 0.5) * self.HEARTBEAT_PERIOD_S)

    def command_tries(self) -> int:
        """Tries per command: 3 (MAVSDK's convention) on a clean link; over a lossy one enough
        that a command and its ACK (both lost with the observed loss p) all fail at most
        ``command_fail_goal`` of the time, up to ``max_command_tries``."""
        return self._tries(self.cfg.command_fail_goal, 3, self.cfg.max_command_tries)

    # ---------------------------------------------------------------- send
    def send_setpoint(self, t_s: float, v_ned_mps) -> int:
        """One velocity setpoint, sent ``setpoint_copies()`` times; returns the copies sent.
        In lockstep the frames are held for the step's SIM_STEP (``StepClock.start``) and go
        out with it in one datagram: one send and one wake-up of the vehicle per step instead
        of two (the vehicle handles them in the same order; over an impaired link it splits
        them)."""
        n = self.setpoint_copies()
        if self.cfg.pacing is Pacing.LOCKSTEP:
            self.link.hold_sends()
        for _ in range(n):
            self.link.send_velocity(t_s, v_ned_mps)
        return n

    def result(
        self, send: Callable[[], None], command_id: int, *, retry: bool = False
    ) -> codec.CommandAck | None:
        """Send once, wait for the final ACK (IN_PROGRESS extends the wait); None if none came.
        ``retry``: the same request again (its round trip counts from the first send)."""
        self._acks.pop(command_id, None)
        if not retry or command_id not in self._asked_s:
            self._asked_s[command_id] = self.clock()  # until an ACK of it comes
        send()
        wait_s = self.ack_timeout_s()
        deadline = self.clock() + wait_s
        while self.clock() < deadline:
            self.wait(0.01)
            ack = self._acks.pop(command_id, None)
            if ack is not None:
                if ack.result == codec.AckResult.IN_PROGRESS:
                    deadline = self.clock() + wait_s * 4
                    continue
                return ack
        return None

    def answered(
        self, send: Callable[[], None], command_id: int
    ) -> tuple[codec.CommandAck | None, int]:
        """Send until an answer comes, up to ``command_tries`` times (a lost answer is no
        refusal); returns the final ACK (None if none came) and the sends it took. Unlike
        ``command``, any answer is the caller's to judge."""
        ack, sent = None, 0
        for i in range(self.command_tries()):
            ack = self.result(send, command_id, retry=i > 0)
            sent += 1
            if ack is not None:
                break
        return ack, sent

    def _soon(self, cond: Callable[[], bool], within_s: float) -> bool:
        """``cond()`` within ``within_s`` (answer clock)."""
        end = self.clock() + within_s
        while not cond():
            if self.clock() >= end:
                return False
            self.wait(0.02)
        return True

    def command(
        self,
        what: str,
        send: Callable[[], None],
        command_id: int,
        *,
        done: Callable[[], bool] | None = None,
    ) -> None:
        """Send a command and wait for its ACK (``command_tries``); anything but ACCEPTED
        aborts, except a retry's rejection when ``done()`` shows the command took effect (a
        command that cannot be repeated, e.g. a take-off, whose first ACK was lost)."""
        tries = self.command_tries()
        for i in range(tries):
            ack = self.result(send, command_id, retry=i > 0)
            if ack is None:
                continue
            if ack.result == codec.AckResult.ACCEPTED:
                self.events.append(f"{what}: accepted")
                return
            if i > 0 and done is not None and self._soon(done, self.ack_timeout_s() * 3):
                self.events.append(f"{what}: done (a retry was {ack.result_name})")
                return
            hint = f" ({self.status_texts[-1]})" if self.status_texts else ""
            raise FlightAborted(FlightStatus.COMMAND_REJECTED, f"{what}: {ack.result_name}{hint}")
        raise FlightAborted(
            FlightStatus.VEHICLE_LOST, f"{what}: no COMMAND_ACK after {tries} tries"
        )
