"""`fly`'s MAVLink 2 signing flags, the child vehicle's key file, and the link's counts for
summary.json (docs/security.md). The key handling itself is the shared ``mavlink_signing``."""

from __future__ import annotations

import argparse
import atexit
import functools
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from ..mission import MissionError


def add_signing_arguments(p: argparse.ArgumentParser) -> None:
    from mavlink_signing import KEY_ON_COMMAND_LINE_HELP

    p.add_argument(
        "--signing-key-file",
        metavar="FILE",
        help="MAVLink 2 signing with the key in FILE (one line: 64 hex digits, or a passphrase "
        "hashed with sha256 as MAVProxy does; refused if group or others can read it: chmod "
        "600): everything sent is signed, everything received must be signed with the key. "
        "The child sim-vehicle gets the same file. Default: no signing",
    )
    p.add_argument(
        "--signing-key",
        metavar="KEY",
        help=KEY_ON_COMMAND_LINE_HELP,
    )
    p.add_argument(
        "--signing-timestamp-file",
        type=Path,
        metavar="FILE",
        help="with a signing key: keep the signing timestamp in FILE across runs (created 0600; "
        "signing starts from max(wall clock, stored), as the MAVLink spec asks, so a clock set "
        "back does not get our frames rejected as old). Default: start from the wall clock",
    )


def signing_key(args: argparse.Namespace) -> bytes | None:
    """The key the flags give (None: no signing); ValueError / MissionError in one line."""
    from mavlink_signing import VISIBLE_KEY_WARNING, parse_signing_key, read_signing_key_file

    if args.signing_key_file is not None and args.signing_key is not None:
        raise MissionError("--signing-key-file and --signing-key both given: expected one of them")
    if args.signing_timestamp_file is not None and (
        args.signing_key_file is None and args.signing_key is None
    ):
        raise MissionError(
            f"--signing-timestamp-file {str(args.signing_timestamp_file)!r}: only applies with "
            "--signing-key-file or --signing-key"
        )
    if args.signing_key_file is not None:
        return read_signing_key_file(args.signing_key_file)
    if args.signing_key is not None:
        key = parse_signing_key(args.signing_key)
        print(f"groundstation: {VISIBLE_KEY_WARNING}", file=sys.stderr, flush=True)
        return key
    return None


def child_key_file(
    args: argparse.Namespace, key: bytes | None
) -> tuple[Path | None, Callable[[], None]]:
    """(the key file the child vehicle reads, what removes it): the given file, or with
    --signing-key a private temporary one (0600 in a 0700 directory), so the key is never on
    the child's command line. Call the second once the child has exited."""
    if key is None or args.signing_key_file is not None:
        return (None if key is None else Path(args.signing_key_file)), lambda: None
    d = tempfile.mkdtemp(prefix="gs-signing-")
    path = Path(d) / "key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    remove = functools.partial(shutil.rmtree, d, ignore_errors=True)
    atexit.register(remove)  # also if the flight never gets to remove it
    return path, remove


def link_facts(stats) -> dict:
    """What the link dropped, by reason: MAVLink 2 signing's rejections (``signing_rejected_*``,
    with a key) and telemetry that cannot be true or came from a second source
    (``telemetry_dropped_*``, link/sanity.py). Zero counts are written too (a reader sees which
    checks ran)."""
    if stats is None:
        return {}
    from mavlink_signing import REJECT_REASONS

    from ..link import mavlink_link, sanity

    out: dict = {"signed": bool(getattr(stats, "signed", False))}
    if out["signed"]:
        out["signing_accepted"] = int(stats.signing_accepted)
        rejected = stats.signing_rejected
        out.update({f"signing_rejected_{r}": int(rejected[r]) for r in REJECT_REASONS})
    reasons = (*sanity.REASONS, *mavlink_link.DROP_REASONS)
    out.update({f"telemetry_dropped_{r}": int(stats.dropped[r]) for r in reasons})
    out["telemetry_dropped"] = int(sum(stats.dropped.values()))
    out["bad_frames"] = int(stats.bad_frames)
    return out
