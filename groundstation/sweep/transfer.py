"""What a sweep's tasks carry between the client and its workers, as data: the mission (its text
and the name of its file) going out, a run directory's files coming back.

A cluster's workers run on other machines, each in its own working directory with its own disk:
a task that names a path of the client's finds nothing there. So the client reads the mission
once and every task carries its text; a plan travels as its JSON text; and a run's directory
(fly.log, fly's ``<mission>-<stamp>/`` with summary.json, recording.rrd, vehicle.log) comes back
as ``{relative path: bytes}``, which the client writes under its own ``--out``.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath


@dataclass(frozen=True)
class MissionData:
    """A mission file as data: ``fly`` on a worker reads it from ``<dir>/<name>.toml``, so its
    default ``mission.name`` (the file's stem) and its run directory's name are the client's."""

    name: str  # the file's stem
    toml: str  # the file's text, byte for byte (read without newline translation)

    @classmethod
    def read(cls, path: str | Path) -> MissionData:
        p = Path(path)
        return cls(name=p.stem, toml=p.read_bytes().decode("utf-8"))

    @property
    def sha256(self) -> str:
        """The SHA-256 of the file's bytes (a run's identity: the mission it flew)."""
        return hashlib.sha256(self.toml.encode("utf-8")).hexdigest()

    def write(self, directory: Path) -> Path:
        """The mission file in ``directory`` (which must exist), as the client has it."""
        path = directory / f"{self.name}.toml"
        path.write_bytes(self.toml.encode("utf-8"))
        return path


def collect_files(run_dir: Path) -> dict[str, bytes]:
    """Every regular file under ``run_dir``: {path relative to it, '/'-separated: content}."""
    return {
        p.relative_to(run_dir).as_posix(): p.read_bytes()
        for p in sorted(run_dir.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


def write_files(run_dir: Path, files: dict[str, bytes]) -> None:
    """Write what :func:`collect_files` collected under ``run_dir`` (each file written whole,
    then renamed into place). A path that would leave ``run_dir`` is refused (ValueError)."""
    for rel, content in files.items():
        parts = PurePosixPath(rel).parts
        if not parts or PurePosixPath(rel).is_absolute() or ".." in parts:
            raise ValueError(f"{rel!r}: expected a path inside the run directory")
        dest = run_dir.joinpath(*parts)
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(dest.name + ".part")
        tmp.write_bytes(content)
        os.replace(tmp, dest)
