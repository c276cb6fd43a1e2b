"""Parameters over the session: read (PARAM_REQUEST_READ), set and verify (PARAM_SET, read back
in PARAM_VALUE), restore. Waits are bounded in wall time; the vehicle's clock is not advanced,
so reading parameters never changes a lockstep flight."""

from __future__ import annotations

import math

from .seams import FlightAborted, FlightStatus
from .session import Session


def _same(a: float, b: float) -> bool:
    # PARAM_VALUE carries a float32: compare at its precision
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)


def read(s: Session, names: tuple[str, ...] | list[str], *, tries: int = 3) -> dict[str, float]:
    """The values of ``names`` the vehicle has (a name it does not know is left out)."""
    want = [n for n in names]
    for n in want:
        s.view.params.pop(n, None)
    for _ in range(tries):
        missing = [n for n in want if n not in s.view.params]
        if not missing:
            break
        for n in missing:
            s.link.param_read(n)
        deadline = s.clock() + s.cfg.ack_timeout_wall_s
        while s.clock() < deadline and any(n not in s.view.params for n in missing):
            s.pump(0.01)
    return {n: s.view.params[n] for n in want if n in s.view.params}


def set_verified(s: Session, name: str, value: float, *, tries: int = 3) -> None:
    """PARAM_SET, then wait for the vehicle's PARAM_VALUE echo to show ``value``."""
    for _ in range(tries):
        s.view.params.pop(name, None)
        s.link.param_set(name, value)
        deadline = s.clock() + s.cfg.ack_timeout_wall_s
        while s.clock() < deadline and name not in s.view.params:
            s.pump(0.01)
        if name in s.view.params:
            break
    got = s.view.params.get(name)
    if got is None or not _same(got, value):
        raise FlightAborted(
            FlightStatus.COMMAND_REJECTED,
            f"autopilot_params.{name} = {value:g}: the vehicle "
            + ("did not answer" if got is None else f"kept {got:g}"),
        )


def apply(s: Session, table: dict[str, float]) -> dict[str, float]:
    """Set every parameter of ``table``; returns the values before (for ``restore``). Each change
    is an event in the recording."""
    if not table:
        return {}
    before = read(s, list(table))
    unknown = sorted(set(table) - set(before))
    if unknown:
        raise FlightAborted(
            FlightStatus.COMMAND_REJECTED,
            f"autopilot_params.{unknown[0]}: the vehicle has no such parameter",
        )
    for name, value in table.items():
        if _same(before[name], value):
            s.event(f"param {name}: {value:g} (already)")
            continue
        set_verified(s, name, value)
        s.event(f"param {name}: {before[name]:g} -> {value:g}")
        s.log.events.append(f"param {name}: {before[name]:g} -> {value:g}")
    return {n: v for n, v in before.items() if not _same(v, table[n])}


def restore(s: Session, before: dict[str, float]) -> None:
    for name, value in before.items():
        set_verified(s, name, value)
        s.event(f"param {name}: restored {value:g}")
        s.log.events.append(f"param {name}: restored {value:g}")
