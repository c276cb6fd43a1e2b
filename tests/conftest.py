"""Session fixtures shared across test packages."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from flying import fly  # noqa: E402


@pytest.fixture(scope="session")
def paper_flight(tmp_path_factory):
    """(completed process, run_dir, summary) of ONE lockstep flight of missions/paper.toml per
    session: every test that only reads a default flight shares it."""
    return fly(tmp_path_factory.mktemp("paper_flight"))
