"""The CPU wake-up latency request (groundstation/cpu_latency.py) against the real kernel device.

The kernel's own aggregate (/dev/cpu_dma_latency read back) is the independent check: 0 while the
request is held, the value before once it is released.
"""

from __future__ import annotations

import os
import struct

import pytest

from groundstation import cpu_latency

WRITABLE = os.path.exists(cpu_latency.DEVICE) and os.access(cpu_latency.DEVICE, os.W_OK)


def current_us() -> int | None:
    """The bound in force now, us: the kernel's aggregate of every request (2000 s with none);
    None where the device cannot be read."""
    try:
        with open(cpu_latency.DEVICE, "rb") as f:
            raw = f.read(4)
    except OSError:
        return None
    return struct.unpack("=i", raw)[0] if len(raw) == 4 else None


@pytest.mark.skipif(not WRITABLE, reason="/dev/cpu_dma_latency is not writable here")
def test_the_kernel_holds_the_request_while_the_block_runs_and_drops_it_after():
    before = current_us()
    assert before is not None
    with cpu_latency.hold() as status:
        assert status == cpu_latency.HELD
        assert current_us() == 0
    assert current_us() == before


@pytest.mark.skipif(not WRITABLE, reason="/dev/cpu_dma_latency is not writable here")
def test_an_exception_inside_the_block_still_releases_it():
    before = current_us()
    with pytest.raises(KeyError), cpu_latency.hold():
        assert current_us() == 0
        raise KeyError("boom")
    assert current_us() == before


def test_off_asks_nothing():
    before = current_us()
    with cpu_latency.hold(False) as status:
        assert status == cpu_latency.OFF
        assert current_us() == before


def test_a_device_that_cannot_be_opened_is_reported_and_the_block_still_runs(tmp_path):
    ran = []
    with cpu_latency.hold(device=str(tmp_path / "absent")) as status:
        ran.append(True)
    assert ran and status == f"unavailable: {tmp_path / 'absent'}: No such file or directory"
    with cpu_latency.hold(device=str(tmp_path)) as status:  # a directory: EISDIR
        assert status == f"unavailable: {tmp_path}: Is a directory"


@pytest.mark.parametrize("bad", [-1, 2**31, 1.5, "0"])
def test_a_bad_latency_names_the_value(bad):
    with pytest.raises(ValueError, match=r"latency_us=.*expected an integer"):
        with cpu_latency.hold(latency_us=bad):
            pass
