"""Ctrl-C (SIGINT) held over a block that must not be cut in the middle. Standard library only."""

from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def deferred_interrupt():
    """Hold Ctrl-C (SIGINT) until the block ends, then raise KeyboardInterrupt.

    Used where an interrupt in the middle would lose something:

    - casadi polls Python's signal handlers during an IPOPT solve, turns a KeyboardInterrupt into
      a failed solve and clears it, so an interrupted plan would silently carry on with its next
      start. With the interrupt recorded instead of raised, the planner finishes (about a second)
      and the interrupt takes effect right after.
    - a child process started by ``subprocess.Popen``: interrupted after the fork but before
      ``Popen`` returns, the child runs on with nothing holding it (``vehicle_child``).

    Off the main thread (where Python delivers no signal) the block simply runs.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hits: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: hits.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if hits:
        raise KeyboardInterrupt
