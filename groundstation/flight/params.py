"""Parameters over the session: read (PARAM_REQUEST_READ), set and verify (PARAM_SET, read back
in PARAM_VALUE), restore. Waits are on the session's answer clock (``Session.answer_now_s``: the
vehicle's in lockstep, stepped while waiting; the wall clock otherwise)."""

from __future__ import annotations

import math

from .session import Session
from .types import FlightAborted, FlightStatus


def _same(a: float, b: float) -> bool:
    # PARAM_VALUE carries a float32: compare at its precision
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)


def _wait_s(session: Session) -> float:
    """Per try: twice the ACK wait (1 s with the child vehicle, 3 s with --connect, where a
    proxy's own parameter download or a telemetry backlog may share the link; on a slower
    link 2.5 of the round trips seen, PARAM_VALUEs included: CommandChannel.ack_timeout_s)."""
    return 2.0 * session.commands.ack_timeout_s()


def read_params(
    session: Session, names: tuple[str, ...] | list[str], *, tries: int = 8
) -> dict[str, float]:
    """The values of ``names`` the vehicle has. A name it does not know is left out: it says so
    (sim_vehicle's STATUSTEXT "Unknown parameter NAME") or sends no PARAM_VALUE at all through
    ``command_tries() - 1`` tries (at least two; any PARAM_VALUE, e.g. of MAVProxy's own
    download, means a busy channel: try on)."""
    want = list(names)
    for n in want:
        session.view.params.pop(n, None)
    n_texts = len(session.view.status_texts)
    unknown: set[str] = set()
    silent_tries = 0
    # silent tries before a name counts as unknown: as many as a command gets over this link
    # (3 on a clean one; at 10 % loss both ways 5), so a lost request or answer is not taken
    # for a parameter the vehicle does not have
    silent_limit = max(2, session.commands.command_tries() - 1)
    first_sent: float | None = None  # answer clock at the first request (round trips count from it)
    for _ in range(max(tries, silent_limit + 1)):
        missing = [n for n in want if n not in session.view.params and n not in unknown]
        if not missing or silent_tries >= silent_limit:
            break
        for n in missing:
            session.link.param_read(n)
        if first_sent is None:
            first_sent = session.answer_now_s()
        deadline = session.answer_now_s() + _wait_s(session)
        seen_before = session.link.stats.received["PARAM_VALUE"]
        got_any = False
        while session.answer_now_s() < deadline:
            session.await_answer(0.01)
            for text in session.view.status_texts[n_texts:]:
                unknown |= {n for n in missing if text == f"Unknown parameter {n}"}
            left = [n for n in missing if n not in session.view.params and n not in unknown]
            if len(left) < len(missing) and not got_any:
                session.commands.observe_round_trip(session.answer_now_s() - first_sent)
            got_any = (
                got_any
                or len(left) < len(missing)
                or session.link.stats.received["PARAM_VALUE"] > seen_before
            )
            if not left:
                break
        silent_tries = 0 if got_any else silent_tries + 1
    return {n: session.view.params[n] for n in want if n in session.view.params}


def set_verified(session: Session, name: str, value: float, *, tries: int = 6) -> None:
    """PARAM_SET, then wait for a PARAM_VALUE showing ``value``. Others may be reading the
    parameters at the same time (MAVProxy fetches all of them when it starts), so a PARAM_VALUE
    with the old value does not end the wait; only the deadline of the last try does."""
    got = None
    first_sent = session.answer_now_s()
    for _ in range(max(tries, session.commands.command_tries())):
        session.view.params.pop(name, None)
        session.link.param_set(name, value)
        deadline = session.answer_now_s() + _wait_s(session)  # follows the round trips seen so far
        while session.answer_now_s() < deadline:
            session.await_answer(0.01)
            got = session.view.params.get(name, got)
            if got is not None and _same(got, value):
                session.commands.observe_round_trip(session.answer_now_s() - first_sent)
                return
    raise FlightAborted(
        FlightStatus.COMMAND_REJECTED,
        f"autopilot_params.{name} = {value:g}: the vehicle "
        + ("did not answer" if got is None else f"kept {got:g}"),
    )


def apply_params(session: Session, table: dict[str, float]) -> dict[str, float]:
    """Set every parameter of ``table``; returns the values before (for ``restore_saved``). Each change
    is an event in the recording."""
    if not table:
        return {}
    before = read_params(session, list(table))
    unknown = sorted(set(table) - set(before))
    if unknown:
        raise FlightAborted(
            FlightStatus.COMMAND_REJECTED,
            f"autopilot_params.{unknown[0]}: the vehicle has no such parameter",
        )
    for name, value in table.items():
        if _same(before[name], value):
            session.event(f"param {name}: {value:g} (already)")
            continue
        set_verified(session, name, value)
        session.event(f"param {name}: {before[name]:g} -> {value:g}")
        session.log.events.append(f"param {name}: {before[name]:g} -> {value:g}")
    return {n: v for n, v in before.items() if not _same(v, table[n])}


def restore_saved(session: Session, before: dict[str, float]) -> None:
    for name, value in before.items():
        set_verified(session, name, value)
        session.event(f"param {name}: restored {value:g}")
        session.log.events.append(f"param {name}: restored {value:g}")
