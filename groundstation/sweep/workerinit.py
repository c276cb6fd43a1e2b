"""Dask worker preload of the sweep's LocalCluster: the worker ignores SIGINT.

A terminal's Ctrl-C goes to the whole foreground process group, the local workers included; the
sweep handles it itself (its flights land, then it shuts the workers down). The cluster is
started with SIGINT ignored, which its first workers inherit; this covers a worker the nanny
starts later (after a crash), once it has imported this module.
"""

from __future__ import annotations

import contextlib
import signal


def dask_setup(worker) -> None:  # noqa: ARG001 - the preload protocol
    with contextlib.suppress(ValueError):  # not the main thread: an in-process worker
        signal.signal(signal.SIGINT, signal.SIG_IGN)
