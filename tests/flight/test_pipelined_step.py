"""The pipelined lockstep step (``StepClock.start`` / ``finish``): the mission
loop sends SIM_STEP right after the setpoint and records the tick while the vehicle steps.
Nothing may read the link in between (the same messages are then handled in the same order),
the tick's record keeps the link counters of before the step, and the ground station's own work
between the halves is neither a lost step (no resend before a receive) nor the vehicle's
silence (the timeout counts from the wait). Real flight core, FakeLink, fake wall clock."""

from __future__ import annotations

from test_statuses import N_TICKS, Flight

from groundstation.flight import FlightStatus


def _spy(f: Flight, order: list, sent_before_step: list) -> None:
    link, sink = f.link, f.sink
    step, poll, on_tick = link.sim_step, link.poll, sink.on_tick

    def sim_step(dt_s, seq=0):
        order.append("step")
        sent_before_step.append(link.stats.sent_total)
        step(dt_s, seq)

    def spy_poll(timeout_s=0.0):
        order.append("poll")
        return poll(timeout_s)

    def spy_on_tick(tick):
        order.append("tick")
        on_tick(tick)

    link.sim_step, link.poll, sink.on_tick = sim_step, spy_poll, spy_on_tick


def test_the_step_goes_out_before_the_tick_is_recorded_and_nothing_reads_the_link_between(
    tmp_path,
):
    f = Flight(tmp_path)
    order: list[str] = []
    sent_before: list[int] = []
    _spy(f, order, sent_before)
    out = f.fly()
    assert out.status is FlightStatus.COMPLETED, out.reason
    ticks = [i for i, e in enumerate(order) if e == "tick"]
    assert len(ticks) == len(f.sink.ticks) >= N_TICKS
    # every tick is recorded right after its SIM_STEP: no poll between the send and the record
    assert all(order[i - 1] == "step" for i in ticks)
    # ... and the link is read only after the record (the wait)
    assert all(order[i + 1] == "poll" for i in ticks)
    # the record's link counters are those before the step's SIM_STEP, as when advance() came
    # after the record (the recording is the same)
    steps = [i for i, e in enumerate(order) if e == "step"]
    before = dict(zip(steps, sent_before, strict=True))
    assert [t.link_sent for t in f.sink.ticks] == [before[i - 1] for i in ticks]


class _SlowHook:
    """A replanner hook that takes ``wall_s`` of (fake) wall time per tick."""

    def __init__(self, clock, wall_s: float):
        self.clock, self.wall_s, self.calls = clock, wall_s, 0

    def on_tick(self, k, estimate, control) -> None:
        self.calls += 1
        self.clock.t += self.wall_s

    def close(self) -> None:
        pass


def test_work_between_the_halves_is_neither_a_lost_step_nor_the_vehicles_silence(tmp_path):
    f = Flight(tmp_path)
    # longer than step_retry_wall_s (0.03 s) and than step_timeout_wall_s (2 s)
    hook = _SlowHook(f.clock, 2.5 * f.cfg.step_timeout_wall_s)
    out = f.fly(replanner=hook)
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert hook.calls == N_TICKS
    assert f.session.steps.retries == 0  # the ACK waiting in the buffer was read first
    assert f.link.steps_executed == f.session.steps.acked_steps == f.link.last_step_seq


def test_a_step_lost_while_the_ground_station_works_is_still_resent(tmp_path):
    f = Flight(tmp_path)
    f.link.lose_steps = {40, 41, 200}
    f.link.lose_acks = {77}
    out = f.fly(replanner=_SlowHook(f.clock, 0.1))
    assert out.status is FlightStatus.COMPLETED, out.reason
    assert f.session.steps.retries == 4  # one per lost datagram
    assert f.link.steps_executed == f.session.steps.acked_steps == f.link.last_step_seq
