"""The plans ``fly`` computed, kept on disk and reused for the same planning problem.

The planner is deterministic: the same :class:`~groundstation.planning.PlanProblem`, planner code
and solver versions give the same plan to the bit. So ``fly`` looks its problem up here before
planning and stores what it planned after; flying the paper mission again (another link, wind
seed or clock: none of them is part of the problem) skips its 2-4 s plan and flies the same
plan. The key is a SHA-256 of the problem's ``repr`` (every field, floats written exactly), the
source of every module of the ``groundstation`` package (an edited planner never meets an old
plan) and the versions of Python, numpy, scipy and casadi.

Where: ``$GROUNDSTATION_PLAN_CACHE`` if set (``off`` turns the cache off), else
``$XDG_CACHE_HOME/groundstation/plans`` (``~/.cache/groundstation/plans``). One JSON file per
plan, written to a temporary name and renamed into place (concurrent flights never read half a
file); an unreadable or foreign file is ignored and replaced; at most :data:`MAX_ENTRIES` plans
are kept (the oldest go). A cache that cannot be written (a read-only home) is skipped silently:
the flight plans as it would without one.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import tempfile
from importlib import metadata
from pathlib import Path

ENV = "GROUNDSTATION_PLAN_CACHE"
MAX_ENTRIES = 200
FORMAT = 1  # the entry's layout; a change makes every older entry a miss
_PACKAGE = Path(__file__).resolve().parent


def cache_dir() -> Path | None:
    """The directory plans are kept in, or None when the cache is off."""
    explicit = os.environ.get(ENV)
    if explicit is not None:
        return None if explicit.strip().lower() in ("", "off", "0") else Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "groundstation" / "plans"


def _source_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(str(path.relative_to(_PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "none"


def key(problem: object) -> str:
    """The cache key of a planning problem (see the module's docstring)."""
    parts = {
        "format": FORMAT,
        "problem": repr(problem),
        "source": _source_digest(),
        "python": sys.version,
        "versions": {d: _version(d) for d in ("numpy", "scipy", "casadi")},
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def load(cache_key: str) -> dict | None:
    """The stored plan of ``cache_key``, a PLAN.json's fields (``PlanResult.to_dict``: at least
    "time_s", "position_m", "power_w" as lists of floats, "avg_secrecy_bps_hz", "method",
    "solve_s"), or None (no cache, no entry, an unreadable one)."""
    root = cache_dir()
    if root is None:
        return None
    path = root / f"{cache_key}.json"
    try:
        entry = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(entry, dict) or entry.get("key") != cache_key:
        return None
    plan = entry.get("plan")
    fields = ("time_s", "position_m", "power_w", "avg_secrecy_bps_hz", "method", "solve_s")
    if not isinstance(plan, dict) or any(f not in plan for f in fields):
        return None
    with contextlib.suppress(OSError):  # recently used: the last to be evicted
        os.utime(path)
    return plan


def store(cache_key: str, plan: dict) -> Path | None:
    """Keep ``plan`` (a PLAN.json's fields, as :func:`load` returns them) under ``cache_key``;
    the file, or None when there is no cache or it cannot be written (nor a value be written as
    JSON). Evicts the least recently used entries beyond MAX_ENTRIES."""
    root = cache_dir()
    if root is None:
        return None
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root, prefix=".plan-", suffix=".tmp")
    except OSError:
        return None
    try:
        with os.fdopen(fd, "w") as f:
            json.dump({"key": cache_key, "plan": plan}, f, allow_nan=True)
        path = root / f"{cache_key}.json"
        os.replace(tmp, path)
        _evict(root)
    except (OSError, TypeError, ValueError):
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        return None
    return path


def _evict(root: Path) -> None:
    entries = sorted(root.glob("*.json"), key=lambda p: p.stat().st_mtime_ns)
    for old in entries[: max(0, len(entries) - MAX_ENTRIES)]:
        old.unlink(missing_ok=True)
