"""The flight's clock: the VEHICLE's time, advanced step by step.

Lockstep: each step is a SIM_STEP with a sequence number, sent again (same number) until its
ACK; the vehicle executes a number once and re-ACKs repeats, so a lost ACK never steps it twice.
Over a lossy link each SIM_STEP, and each resend of it, goes out in copies in one datagram
(``copies``: ``CommandChannel.step_copies``, sized to the loss the vehicle's sequence numbers
show): the vehicle executes the first to arrive and ACKs every copy, so a step waits for a
resend only when each copy or its ACK is lost. How long a resend waits is what the link's
measured step round trips say (``RoundTrips``): a few times the slowest recent one, never more
than ``step_retry_wall_s``. Real time or speed-up: a step waits for telemetry stamped that much
later. A step has two halves (``start``, ``finish``): the caller works in between (the
recording, the replanner's hook) while the vehicle steps.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from ..link import codec
from .config import FlightConfig
from .telemetry_view import RecordingOutlet
from .types import FlightAborted, FlightStatus, Link, Pacing

# A SIM_STEP resend waits RETRY_RTT_FACTOR times the slowest of the last RETRY_WINDOW step round
# trips (send to ACK, first tries only, of steps of the same length): a resend too early costs
# one datagram and a re-ACK (the vehicle executes a sequence number once), one too late costs
# the whole wait. Each further resend of the same step waits twice as long (a vehicle that died
# is not flooded). Until RETRY_MIN_SAMPLES are known, and never beyond, ``step_retry_wall_s``.
RETRY_RTT_FACTOR = 3.0
RETRY_WINDOW = 16
RETRY_MIN_SAMPLES = 4
RETRY_FLOOR_WALL_S = 0.001  # below this, the resend would race the vehicle's own step


class RoundTrips:
    """Recent SIM_STEP round trips (wall s), per step length, and the resend wait they give."""

    def __init__(self, ceiling_wall_s: float):
        self.ceiling_wall_s = ceiling_wall_s
        self._recent: dict[float, deque[float]] = {}

    def add(self, dt_s: float, rtt_wall_s: float) -> None:
        self._recent.setdefault(dt_s, deque(maxlen=RETRY_WINDOW)).append(rtt_wall_s)

    def resend_after_s(self, dt_s: float) -> float:
        recent = self._recent.get(dt_s)
        if recent is None or len(recent) < RETRY_MIN_SAMPLES:
            return self.ceiling_wall_s
        wait = max(RETRY_FLOOR_WALL_S, RETRY_RTT_FACTOR * max(recent))
        return min(self.ceiling_wall_s, wait)


@dataclass(frozen=True)
class _Step:
    dt_s: float
    target_s: float
    sent_wall_s: float | None  # lockstep: when its SIM_STEP first went out


class StepClock:
    def __init__(
        self,
        link: Link,
        cfg: FlightConfig,
        *,
        clock: Callable[[], float],
        pump: Callable[[float], None],
        outlet: RecordingOutlet,
        before_step: Callable[[], None],
        copies: Callable[[], int] = lambda: 1,
    ):
        self.link, self.cfg, self.clock, self.pump = link, cfg, clock, pump
        self.outlet = outlet  # lockstep: a step's records are recorded after the next SIM_STEP
        self.before_step = before_step  # raises to stop before a step (an interrupt)
        self.copies = copies  # how many copies of each SIM_STEP to send (the link's loss)
        self.t_s = 0.0  # the vehicle's clock as far as we know it
        self.t_first_s: float | None = None  # the vehicle's clock when we first heard it
        self.acked_steps = 0  # SIM_STEPs acknowledged (lockstep): the vehicle's executed steps
        self.retries = 0  # SIM_STEPs sent again (same seq) after no ACK in time
        self.round_trips = RoundTrips(cfg.step_retry_wall_s)
        self._seq = 0  # the last SIM_STEP sequence number sent (1, 2, ...)
        self._ack: codec.CommandAck | None = None
        self._target_s: float | None = None  # lockstep: the clock a SIM_STEP waits for
        self._step: _Step | None = None  # a started step

    @property
    def lockstep(self) -> bool:
        return self.cfg.pacing is Pacing.LOCKSTEP

    @property
    def elapsed_s(self) -> float:
        """Vehicle time flown through since we first heard it (it may have booted long before)."""
        return 0.0 if self.t_first_s is None else self.t_s - self.t_first_s

    def vehicle_now_s(self) -> float:
        """When the vehicle handles what is sent now: in lockstep, while a SIM_STEP is executed,
        after that step."""
        return self.t_s if self._target_s is None else self._target_s

    def on_heard(self, latest_t_s: float) -> None:
        """The link's latest vehicle stamp (real time follows it; lockstep only the steps)."""
        if self.t_first_s is None:
            self.t_first_s = latest_t_s
        if not self.lockstep:
            self.t_s = max(self.t_s, latest_t_s)

    def on_ack(self, rec: codec.CommandAck) -> None:
        """A SIM_STEP ACK; one of an earlier step (a duplicate, or a retry's second ACK) is
        dropped."""
        if rec.result_param2 in (0, self._seq):
            self._ack = rec

    def advance(self, dt_s: float) -> None:
        """Let the vehicle's clock run ``dt_s`` further, handling all telemetry meanwhile."""
        self.start(dt_s)
        self.finish()

    def start(self, dt_s: float) -> None:
        """The first half of ``advance``: in lockstep, send the SIM_STEP. The vehicle steps
        while the caller does work that neither reads the link nor needs the step's telemetry;
        ``finish`` then waits for it. Pipelined, the two processes overlap, and the same
        messages are handled in the same order."""
        if self._step is not None:  # left unfinished by an abort: its clock still counts
            self.finish()
        try:
            self.before_step()
        except FlightAborted:  # a held setpoint still goes out, as it did before the step
            self.link.release_sends()
            raise
        target = self.t_s + dt_s
        sent_wall = None
        if self.lockstep:
            self._ack = None
            self._seq += 1
            try:
                for _ in range(self.copies()):
                    self.link.sim_step(dt_s, self._seq)
            finally:  # with the setpoint held before it, in one datagram
                self.link.release_sends()
            sent_wall = self.clock()
            self._target_s = target
            self.outlet.drain()  # the last wait's records: recorded while the vehicle steps
        self._step = _Step(dt_s, target, sent_wall)

    def finish(self) -> None:
        """The second half of ``advance``: wait for the step (lockstep: its ACK, resending the
        same seq when the measured round trip says it is lost, ``RoundTrips``; the
        ``step_timeout_wall_s`` counts from here, so the caller's own work between the halves is
        not the vehicle's silence)."""
        if self._step is None:
            raise RuntimeError("StepClock.finish: no step started")
        step, self._step = self._step, None
        if not self.lockstep:
            self._finish_realtime(step)
            return
        self.outlet.deferring = True  # recorded after the next SIM_STEP (outlet.drain)
        try:
            self._finish_lockstep(step)
        except BaseException:  # nothing received is lost to the recording
            self.outlet.deferring = False
            self.outlet.drain()
            raise
        self.outlet.deferring = False

    def _finish_realtime(self, step: _Step) -> None:
        """Wait for telemetry stamped at or after the target; never longer than the period
        (scaled) plus slack, so a quiet link cannot stall the loop."""
        deadline = self.clock() + 2.0 * step.dt_s / self.cfg.speedup + 0.05
        link = self.link
        while (
            link.latest_t_s is None or link.latest_t_s < step.target_s - 1e-6
        ) and self.clock() < deadline:
            self.pump(0.005)
        latest = link.latest_t_s
        self.t_s = max(self.t_s, step.target_s if latest is None else max(step.target_s, latest))

    def _finish_lockstep(self, step: _Step) -> None:
        cfg = self.cfg
        deadline = self.clock() + cfg.step_timeout_wall_s
        wait_s = self.round_trips.resend_after_s(step.dt_s)
        resend_at = step.sent_wall_s + wait_s
        tries = 1
        # what arrived while the caller worked is read before any resend is due
        self.pump(0.0)
        while self._ack is None:
            now = self.clock()
            if now > deadline:
                self._target_s = None
                raise FlightAborted(
                    FlightStatus.VEHICLE_LOST,
                    f"the vehicle did not acknowledge SIM_STEP within {cfg.step_timeout_wall_s} s",
                )
            if now >= resend_at:  # in as many copies as the first send, in one datagram
                self.link.hold_sends()
                try:
                    for _ in range(self.copies()):
                        self.link.sim_step(step.dt_s, self._seq)
                finally:
                    self.link.release_sends()
                self.retries += 1
                tries += 1
                wait_s = min(2.0 * wait_s, cfg.step_retry_wall_s)
                resend_at = now + wait_s
            self.pump(min(0.05, max(resend_at - now, 0.0)))
        if tries == 1:  # a clean round trip: what the next resend waits for
            self.round_trips.add(step.dt_s, self.clock() - step.sent_wall_s)
        self._target_s = None
        ack, self._ack = self._ack, None
        self.acked_steps += 1
        if ack.result != codec.AckResult.ACCEPTED:
            raise FlightAborted(
                FlightStatus.COMMAND_REJECTED,
                f"SIM_STEP rejected: {ack.result_name}"
                " (is the vehicle running with --clock lockstep?)",
            )
        self.t_s = step.target_s
        self.pump(0.0)

    def wait_until(
        self,
        cond: Callable[[], bool],
        *,
        sim_timeout_s: float,
        what: str | Callable[[], str],
        step_s: float | Callable[[], float] = 0.1,
        say: Callable[[str], None] | None = None,
    ) -> None:
        """Advance until ``cond()`` in steps of ``step_s`` (or of what it returns before each
        step); TIMEOUT after ``sim_timeout_s`` of vehicle time. With ``say``, a progress line
        "waiting for WHAT: N s" every ``progress_every_s``."""
        t_start = self.t_s
        t_end = t_start + sim_timeout_s
        next_say = t_start + self.cfg.progress_every_s
        while not cond():
            text = what() if callable(what) else what
            if self.t_s > t_end:
                raise FlightAborted(
                    FlightStatus.TIMEOUT,
                    f"timed out after {sim_timeout_s:.0f} s waiting for {text}",
                )
            if say is not None and self.t_s >= next_say:
                say(f"waiting for {text}: {self.t_s - t_start:.0f} s")
                next_say += self.cfg.progress_every_s
            self.advance(step_s() if callable(step_s) else step_s)
