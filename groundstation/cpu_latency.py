"""Fast CPU wake-ups while a lockstep flight runs: a Linux PM QoS request.

In lockstep the ground station and the vehicle take turns about 1000 times a flight, each
waiting for the other's datagram. A core that goes idle meanwhile enters an idle state, and
waking it costs time. On this project's machine (a Firecracker VM whose cpuidle driver is
haltpoll with ``guest_halt_poll_ns`` 0, so an idle core halts at once and the host must
schedule it again) the ground station's datagram took 140 us (median) to reach the waiting
vehicle and the vehicle's 200 us to come back, in a step of 1.57 ms, and the woken core ran the
step's own work slower too (docs/performance.md, "CPU wake-up latency").

Linux's PM QoS interface bounds that latency for as long as a program wants it: while a file
descriptor of ``/dev/cpu_dma_latency`` that a 32-bit value (microseconds) was written to stays
open, no CPU enters an idle state whose exit latency exceeds it; 0 leaves only polling idle.
Closing the descriptor, or the process's exit (a crash or a kill included), withdraws the request,
so nothing outlives the flight. This is the kernel's documented interface
(Documentation/power/pm_qos_interface.rst, "From user space"), the one cyclictest and tuned's
latency-performance profile use. Writing needs permission on the device (root, or a udev rule);
without it the flight runs as before and the summary says why (``cpu_latency_hold``).

Nothing a flight computes changes: the request changes only how fast an idle core answers.
"""

from __future__ import annotations

import contextlib
import os
import struct
from collections.abc import Iterator

DEVICE = "/dev/cpu_dma_latency"
HELD = "held"
OFF = "off"


@contextlib.contextmanager
def hold(enabled: bool = True, latency_us: int = 0, device: str = DEVICE) -> Iterator[str]:
    """Hold a CPU wake-up latency bound of ``latency_us`` for the ``with`` block. Yields what
    happened, for the summary: ``"held"``, ``"off"`` (not enabled) or ``"unavailable: WHY"``
    (no such device, no permission: the block runs without it)."""
    if not enabled:
        yield OFF
        return
    if not (isinstance(latency_us, int) and 0 <= latency_us < 2**31):
        raise ValueError(f"cpu latency_us={latency_us!r}: expected an integer in [0, 2^31)")
    try:
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
    except OSError as e:
        yield f"unavailable: {device}: {e.strerror}"
        return
    try:
        try:
            os.write(fd, struct.pack("=i", latency_us))  # native 32-bit, as the kernel reads it
        except OSError as e:
            yield f"unavailable: {device}: {e.strerror}"
            return
        yield HELD
    finally:
        os.close(fd)  # the request ends with the descriptor
