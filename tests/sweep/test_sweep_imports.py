"""Dask, pandas and pyarrow stay inside the sweep: only groundstation/sweep/ imports them, and
neither `groundstation --help` nor `groundstation sweep --help` loads them (issue 14's instant
command line)."""

from __future__ import annotations

import subprocess
import sys

from test_imports import _in, _users_of  # tests/test_imports.py: the project's import rules

SWEEP_ONLY = ("dask", "distributed", "pandas", "pyarrow", "tqdm", "psutil")


def test_only_the_sweep_package_imports_dask_pandas_and_pyarrow():
    users = {lib: _users_of(lib) for lib in SWEEP_ONLY}
    assert users["dask"] and users["pandas"], "the rule would check nothing"
    outside = {u for us in users.values() for u in us if not _in(u.partition(":")[0], ["sweep"])}
    # bench/sweep.py measures the sweep's processes with psutil
    assert outside <= {u for u in users["psutil"] if u.startswith("groundstation.bench.sweep:")}, (
        outside
    )


def test_the_help_loads_no_dask():
    probe = (
        "import sys\nfrom groundstation import cli\n"
        "cli.build_parser(['--help']).format_help()\n"
        "cli.build_parser(['sweep', '--help']).format_help()\n"
        f"print(sorted(m for m in {SWEEP_ONLY!r} if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
