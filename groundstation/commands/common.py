"""Helpers shared by the command modules: the mission arguments and the one-line user error."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def add_mission_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "mission",
        type=Path,
        metavar="MISSION",
        help="mission file (TOML), e.g. missions/paper.toml",
    )
    add_set_argument(p, "override a mission key by its dotted name, e.g. --set wind.speed_mps=5")


def add_set_argument(p: argparse.ArgumentParser, help: str) -> None:
    """``--set KEY=VALUE``, repeatable: mission overrides (``groundstation.mission``)."""
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help=help + " (repeatable)"
    )


def fail(error: BaseException, code: int = 2) -> int:
    """A user mistake: one clear line on stderr, no traceback."""
    print(f"error: {error}", file=sys.stderr, flush=True)
    return code


def format_figure(v) -> str:
    """A summary figure as the commands print it: ``unavailable`` for null or non-finite, 6
    significant digits, a dict as ``key=value, ...``."""
    if v is None:
        return "unavailable"
    if isinstance(v, float):
        return "unavailable" if not math.isfinite(v) else f"{v:.6g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={format_figure(x)}" for k, x in v.items()) or "-"
    return str(v)
