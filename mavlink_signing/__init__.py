"""MAVLink 2 signing shared by both processes: the verifier (signature first, constant time,
strictly increasing per-stream timestamps, the one-minute new-stream rule, a bounded stream
table), the key and key-file handling, and the hook that puts the verifier into pymavlink.

Pure except ``pymavlink_hook`` reading the wall clock; imports neither groundstation nor
sim_vehicle (tests/test_imports.py, tests/sim_vehicle/test_vehicle_imports.py).
"""

from .keyfile import (
    KEY_ON_COMMAND_LINE_HELP,
    VISIBLE_KEY_WARNING,
    parse_signing_key,
    read_signing_key_file,
)
from .pymavlink_hook import MAVLINK_IFLAG_SIGNED, VerifyingHook, wall_signing_timestamp
from .timestamp_file import load_timestamp, save_timestamp
from .verifier import (
    ACCEPTED,
    BAD_SIGNATURE,
    NEW_STREAM_TOO_OLD,
    OLD_TIMESTAMP,
    REJECT_REASONS,
    UNSIGNED,
    RejectCounts,
    SignatureVerifier,
    signature,
    signing_timestamp,
)

__all__ = [
    "ACCEPTED",
    "BAD_SIGNATURE",
    "MAVLINK_IFLAG_SIGNED",
    "NEW_STREAM_TOO_OLD",
    "OLD_TIMESTAMP",
    "REJECT_REASONS",
    "UNSIGNED",
    "KEY_ON_COMMAND_LINE_HELP",
    "VISIBLE_KEY_WARNING",
    "RejectCounts",
    "SignatureVerifier",
    "VerifyingHook",
    "parse_signing_key",
    "read_signing_key_file",
    "load_timestamp",
    "save_timestamp",
    "signature",
    "signing_timestamp",
    "wall_signing_timestamp",
]
