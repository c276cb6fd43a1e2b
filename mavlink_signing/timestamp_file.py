"""The signing timestamp kept across restarts (the MAVLink spec: store it at least once a minute;
start from max(system clock, stored)), so a restart with the clock set back is not rejected as
old by a peer that still remembers our stream, and cannot reuse timestamps we already signed.

One line of decimal digits, written atomically (temporary file + rename), mode 0600.
"""

from __future__ import annotations

import os
from pathlib import Path

MAX_TIMESTAMP = 2**48 - 1


def load_timestamp(path: str | os.PathLike, flag: str = "--signing-timestamp-file") -> int:
    """The stored timestamp, 0 when the file does not exist yet."""
    p = Path(path)
    try:
        text = p.read_text().strip()
    except FileNotFoundError:
        return 0
    except OSError as e:
        raise ValueError(f"{flag} {p}: {e.strerror}") from None
    if not text.isdigit() or int(text) > MAX_TIMESTAMP:
        raise ValueError(
            f"{flag} {p}: {text[:20]!r} is not a signing timestamp; expected one line of "
            f"decimal digits below 2^48 (delete the file to start from the clock)"
        )
    return int(text)


def save_timestamp(path: str | os.PathLike, timestamp: int) -> None:
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(f"{int(timestamp)}\n")
    os.replace(tmp, p)
