"""MAVLink 2 signing keys from the command line or a key file (pure: no sockets, no pymavlink).

A key is 64 hex digits (the 32 bytes themselves) or a passphrase hashed to 32 bytes with sha256,
as MAVProxy's `signing setup PASSPHRASE` does. A key file holds one such line and is refused when
group or others may access it, as ssh refuses a private key. Errors never quote the key.
"""

from __future__ import annotations

import hashlib
import os
import stat

KEY_LEN = 32
MAX_FILE_BYTES = 4096


def parse_signing_key(text: str, flag: str = "--signing-key") -> bytes:
    """64 hex digits -> that 32-byte key; anything else is a passphrase -> sha256(passphrase)."""
    if not text:
        raise ValueError(f"{flag} '': expected 64 hex digits or a non-empty passphrase")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode()).digest()


def read_signing_key_file(path: str, flag: str = "--signing-key-file") -> bytes:
    """The key in FILE (one line), refusing a file that group or others may access."""
    where = f"{flag} {path}"
    try:
        with open(path, "rb") as f:
            mode = stat.S_IMODE(os.fstat(f.fileno()).st_mode)
            if mode & 0o077:
                raise ValueError(
                    f"{where}: permissions {mode:04o} are too open (group or others can access "
                    "it); expected 0600 or stricter (chmod 600)"
                )
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise ValueError(f"{where}: {e.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ValueError(f"{where}: longer than {MAX_FILE_BYTES} bytes; expected one line")
    try:
        text = raw.decode()
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not UTF-8 text; expected one line") from None
    text = text.rstrip("\r\n")
    if not text or "\n" in text:
        raise ValueError(f"{where}: expected one line: 64 hex digits or a non-empty passphrase")
    return parse_signing_key(text)


VISIBLE_KEY_WARNING = (
    "warning: --signing-key puts the key on the command line, visible to other local users "
    "(ps, /proc/PID/cmdline); use --signing-key-file FILE (chmod 600)"
)
# The --signing-key flag's help, the same in both programs.
KEY_ON_COMMAND_LINE_HELP = (
    "as --signing-key-file, with the key itself on the command line, where every local user can "
    "read it (ps, /proc/PID/cmdline): prefer --signing-key-file"
)
