"""Dependency rules: cores import no sockets, clocks, rerun or pymavlink; no groundstation."""

from __future__ import annotations

import ast
from pathlib import Path

import sim_vehicle

PKG = Path(sim_vehicle.__file__).parent
CORES = (
    "dynamics",
    "wind",
    "sensors",
    "autopilot",
    "setpoint",
    "modes",
    "simulation",
    "params",
    "streams",
    "clock",
    "geo",
    "codec",
)
FORBIDDEN_IN_CORES = {"socket", "select", "time", "rerun", "pymavlink", "asyncio", "threading"}


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def test_cores_are_pure():
    for name in CORES:
        bad = _imports(PKG / f"{name}.py") & FORBIDDEN_IN_CORES
        assert not bad, f"sim_vehicle/{name}.py imports {bad}"


def test_sim_vehicle_never_imports_groundstation():
    for path in PKG.glob("*.py"):
        assert "groundstation" not in _imports(path), path


def test_only_mavlink_server_and_bench_touch_pymavlink():
    users = {p.stem for p in PKG.glob("*.py") if "pymavlink" in _imports(p)}
    assert users <= {"mavlink_server", "bench"}, users


def test_shared_geodesy_package_imports_no_process():
    """wgs84_ned (top level) is the float geodesy shared with the ground station."""
    for path in (PKG.parent / "wgs84_ned").glob("*.py"):
        assert not _imports(path) & {"groundstation", "sim_vehicle", "pymavlink"}, path
    assert "wgs84_ned" in _imports(PKG / "geo.py")


def test_shared_signing_package_is_allowed_and_imports_no_process():
    """mavlink_signing (top level) is shared with the ground station; it imports neither."""
    shared = PKG.parent / "mavlink_signing"
    for path in shared.glob("*.py"):
        assert not _imports(path) & {"groundstation", "sim_vehicle", "pymavlink"}, path
    assert "mavlink_signing" in _imports(PKG / "mavlink_server.py")
