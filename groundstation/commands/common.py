"""Helpers shared by the command modules: the mission arguments and the one-line user error."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from pathlib import Path


def add_mission_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "mission",
        type=Path,
        metavar="MISSION",
        help="mission file (TOML), e.g. missions/paper.toml",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a mission key by its dotted name, e.g. --set wind.speed_mps=5 (repeatable)",
    )


def fail(error: BaseException, code: int = 2) -> int:
    """A user mistake: one clear line on stderr, no traceback."""
    print(f"error: {error}", file=sys.stderr, flush=True)
    return code


@contextlib.contextmanager
def deferred_interrupt():
    """Hold Ctrl-C (SIGINT) until the block ends, then raise KeyboardInterrupt.

    casadi polls Python's signal handlers during an IPOPT solve, turns a KeyboardInterrupt into a
    failed solve and clears it, so an interrupted plan would silently carry on with its next start.
    With the interrupt recorded instead of raised, the planner finishes (about a second) and the
    interrupt takes effect right after.
    """
    hits: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: hits.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if hits:
        raise KeyboardInterrupt
