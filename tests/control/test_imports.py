"""The control core stays pure: no sockets, clocks, rerun, pymavlink or simulator imports."""

import ast
from pathlib import Path

import groundstation.control as control

FORBIDDEN = {"socket", "time", "rerun", "pymavlink", "sim_vehicle", "asyncio", "threading"}
FORBIDDEN_PREFIXES = ("groundstation.link", "groundstation.telemetry", "groundstation.flight")


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_control_modules_import_nothing_impure():
    files = sorted(Path(control.__file__).parent.glob("*.py"))
    assert len(files) >= 8
    for path in files:
        for name in _imports(path):
            assert name.split(".")[0] not in FORBIDDEN, (path.name, name)
            assert not name.startswith(FORBIDDEN_PREFIXES), (path.name, name)
