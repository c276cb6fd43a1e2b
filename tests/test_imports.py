"""The project's import rules, read from the source with ast (relative imports resolved).

- groundstation never imports sim_vehicle but for the forked vehicle, nor sim_vehicle groundstation;
- only groundstation/link/ imports pymavlink;
- only groundstation/telemetry/ imports rerun;
- the numerical cores (planning, control, estimation, secrecy, metrics, frames) import no
  sockets, clocks (time), rerun, pymavlink, subprocess or the simulator, neither themselves nor
  through any groundstation module they import (the closure is followed), and none of the I/O
  layers (link, telemetry, flight, commands, adapters, wiring, cli).

Every import counts, also one inside a function (a lazy import is still a dependency); only
those under ``if TYPE_CHECKING:`` (annotations, never run) do not.
sim_vehicle's rules, the shared packages' and the sweep's libraries are at the end.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import groundstation

PKG = Path(groundstation.__file__).parent
ROOT = PKG.parent

CORES = ("planning", "control", "estimation", "secrecy", "metrics", "frames", "drag")
IO_LAYERS = ("link", "telemetry", "flight", "commands", "adapters", "wiring", "cli", "__main__")
FORBIDDEN_IN_CORES = {
    "socket",
    "select",
    "selectors",
    "socketserver",
    "asyncio",
    "time",
    "subprocess",
    "rerun",
    "pymavlink",
    "sim_vehicle",
    "threading",
}


def module_name(path: Path) -> str:
    """Dotted module name of a file under ROOT (a package's __init__ is the package)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.AST) -> bool:
    """``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``): imports for annotations only."""
    if not isinstance(node, ast.If):
        return False
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` but the bodies of ``if TYPE_CHECKING:`` blocks (never run)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                todo.extend(child.orelse)
            else:
                todo.append(child)


def imports_of(source: str, module: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, absolute dotted name) of every import in ``source``, relative ones resolved.

    ``from X import a`` yields X and X.a (a may be a submodule); ``from . import a`` in package
    P yields P and P.a.
    """
    package = module if is_package else module.rpartition(".")[0]
    out = []
    for node in _runtime_nodes(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                if node.level - 1 >= len(base_parts):
                    raise ValueError(f"{module}:{node.lineno}: relative import beyond the top")
                base = ".".join(base_parts[: len(base_parts) - (node.level - 1)])
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
    return out


def _all_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PKG.rglob("*.py"))}


MODULES = _all_modules()


def _direct(name: str) -> list[tuple[int, str]]:
    path = MODULES[name]
    return imports_of(path.read_text(), name, path.name == "__init__.py")


def _internal(imported: str) -> str | None:
    """The groundstation module an imported name is (or is in), or None for an external one."""
    while imported:
        if imported in MODULES:
            return imported
        imported = imported.rpartition(".")[0]
    return None


def _in(name: str, areas) -> bool:
    return any(
        name == f"groundstation.{a}" or name.startswith(f"groundstation.{a}.") for a in areas
    )


def _users_of(external: str) -> set[str]:
    """Modules that import ``external`` (or a submodule of it), with the line: 'module:line'."""
    users = set()
    for name in MODULES:
        for line, imported in _direct(name):
            if imported.split(".")[0] == external:
                users.add(f"{name}:{line}")
    return users


def _closure(start: str, packages: bool = True) -> dict[str, list[str]]:
    """Every groundstation module reachable from ``start`` -> one import chain to it; with
    ``packages=False`` only through the imports written, not the package ``__init__`` each
    import runs."""
    chains = {start: [start]}
    todo = [start]
    while todo:
        name = todo.pop()
        for line, imported in _direct(name):
            target = _internal(imported)
            if target is None or target in chains:
                continue
            # importing groundstation.a.b runs groundstation.a's __init__ too
            parents = [target.rsplit(".", k)[0] for k in range(target.count("."), 0, -1)]
            parents = parents if packages else []
            for mod in [*parents, target]:
                if mod in MODULES and mod not in chains:
                    chains[mod] = [*chains[name][:-1], f"{name}:{line}", mod]
                    todo.append(mod)
    return chains


# ------------------------------------------------------------------------------------ the rules


def test_resolver_resolves_relative_and_absolute_imports():
    src = (
        "import time\n"
        "from . import state\n"
        "from .config import EkfConfig\n"
        "from ..link import codec\n"
        "from ...x import y\n"
        "def f():\n"
        "    import rerun.chunk as rrc\n"
    )
    with pytest.raises(ValueError, match="beyond the top"):
        imports_of(src, "groundstation.estimation.ekf")
    got = imports_of(src.replace("from ...x import y\n", ""), "groundstation.estimation.ekf")
    names = {n for _, n in got}
    assert {
        "time",
        "groundstation.estimation.state",
        "groundstation.estimation.config.EkfConfig",
        "groundstation.link.codec",
        "rerun.chunk",
    } <= names
    assert (7 - 1, "rerun.chunk") in got  # lines are the file's (the function's import too)
    pkg = {n for _, n in imports_of("from . import ekf\n", "groundstation.estimation", True)}
    assert pkg == {"groundstation.estimation", "groundstation.estimation.ekf"}


def test_every_core_and_layer_exists():
    """The rules name real modules: a renamed package must not make them vacuous."""
    for area in (*CORES, *IO_LAYERS):
        assert any(_in(name, [area]) for name in MODULES), area


def test_only_link_imports_pymavlink():
    users = _users_of("pymavlink")
    assert users, "no module imports pymavlink: the rule would check nothing"
    outside = {u for u in users if not _in(u.partition(":")[0], ["link"])}
    assert not outside, f"pymavlink imported outside groundstation/link/: {sorted(outside)}"


def test_only_telemetry_imports_rerun():
    users = _users_of("rerun")
    assert users, "no module imports rerun: the rule would check nothing"
    outside = {u for u in users if not _in(u.partition(":")[0], ["telemetry"])}
    assert not outside, f"rerun imported outside groundstation/telemetry/: {sorted(outside)}"


# The one exception: the vehicle launcher can run the vehicle program (sim_vehicle.cli.main) in a
# child it forks (``fly --vehicle-start fork``, a sweep's flights) instead of starting `python -m
# sim_vehicle`: still a process of its own, sharing only the MAVLink wire.
VEHICLE_LAUNCHER = "groundstation.vehicle_child"
FORKED_VEHICLE_MAIN = "_run_forked_vehicle"


def test_groundstation_never_imports_sim_vehicle():
    """The vehicle is a separate process (tests/sim_vehicle checks the other direction)."""
    users = {u for u in _users_of("sim_vehicle") if u.split(":")[0] != VEHICLE_LAUNCHER}
    assert not users, sorted(users)


def test_the_launcher_imports_the_vehicle_only_in_the_forked_vehicle():
    """The launcher's import of sim_vehicle runs only in the vehicle's own process (the function
    its forked child runs), never in the ground station's."""
    tree = ast.parse(MODULES[VEHICLE_LAUNCHER].read_text())
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == FORKED_VEHICLE_MAIN:
            inside |= {id(n) for n in ast.walk(node)}
    found = [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Import | ast.ImportFrom)
        and any(name.split(".")[0] == "sim_vehicle" for _, name in imports_of(ast.unparse(n), ""))
    ]
    assert found, "the launcher imports no sim_vehicle: the rule would check nothing"
    assert all(id(n) in inside for n in found), [ast.unparse(n) for n in found]


def test_the_vehicle_modules_to_preload_exist():
    """``vehicle_child.VEHICLE_MODULES`` (what a sweep's forkserver preloads by name) are modules
    of the vehicle program."""
    from groundstation.vehicle_child import VEHICLE_MODULES

    for name in VEHICLE_MODULES:
        assert (ROOT / (name.replace(".", "/") + ".py")).is_file(), name


CORE_MODULES = sorted(name for name in MODULES if _in(name, CORES))
# Pure modules inside an I/O layer's package: the cores' forbidden imports are forbidden to them
# too, directly and through every module their imports name (importing them also runs their
# layer's package __init__, which is I/O: that edge is not followed).
PURE_IN_LAYERS = ["groundstation.flight.policy"]
# Violations on main when this test was written: reported, not fixed here (other owners' files).
KNOWN_VIOLATIONS: dict[str, str] = {}


def _core_param(name: str):
    if name in KNOWN_VIOLATIONS:
        return pytest.param(
            name, marks=pytest.mark.xfail(strict=True, reason=KNOWN_VIOLATIONS[name])
        )
    return name


def _forbidden(mod: str) -> list[str]:
    return [
        f"{mod}:{line} imports {imported}"
        for line, imported in _direct(mod)
        if imported.split(".")[0] in FORBIDDEN_IN_CORES
    ]


@pytest.mark.parametrize("core", [_core_param(n) for n in [*CORE_MODULES, *PURE_IN_LAYERS]])
def test_core_imports_no_sockets_clocks_rerun_pymavlink_subprocess(core):
    bad = _forbidden(core)
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("core", CORE_MODULES)
def test_core_reaches_no_io_layer_and_no_impure_helper(core):
    """Through groundstation imports, a core reaches only pure modules (cores are checked
    themselves above; here the I/O layers and any other module they pull in)."""
    bad = []
    for mod, chain in _closure(core).items():
        via = " -> ".join(chain)
        if _in(mod, IO_LAYERS):
            bad.append(f"{via}: an I/O layer")
        elif not _in(mod, CORES):
            bad += [f"{via}: {b}" for b in _forbidden(mod)]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("pure", PURE_IN_LAYERS)
def test_pure_layer_module_reaches_no_forbidden_import(pure):
    bad = []
    for mod, chain in _closure(pure, packages=False).items():
        bad += [f"{' -> '.join(chain)}: {b}" for b in _forbidden(mod)]
    assert not bad, "\n".join(bad)


SHARED_SIGNING = ROOT / "mavlink_signing"


def _shared_package_imports(pkg: Path, forbidden: set[str]) -> list[str]:
    """The imports of a shared top-level package's modules that name a forbidden package."""
    files = sorted(pkg.glob("*.py"))
    assert files, f"{pkg.name}/ not found: the rule would check nothing"
    bad = []
    for path in files:
        name = f"{pkg.name}.{path.stem}".removesuffix(".__init__")
        for line, imported in imports_of(path.read_text(), name, path.name == "__init__.py"):
            if imported.split(".")[0] in forbidden:
                bad.append(f"{path.name}:{line} imports {imported}")
    return bad


def test_shared_signing_package_imports_neither_process_nor_pymavlink():
    """mavlink_signing is the one verifier both processes use (allowed for both): it must not
    import groundstation, sim_vehicle or pymavlink (it works on pymavlink objects duck-typed)."""
    bad = _shared_package_imports(SHARED_SIGNING, {"groundstation", "sim_vehicle", "pymavlink"})
    assert not bad, bad


def test_both_processes_use_the_shared_verifier():
    assert any(
        imported.split(".")[0] == "mavlink_signing"
        for _, imported in _direct("groundstation.link.mavlink_link")
    )
    server = (ROOT / "sim_vehicle" / "mavlink_server.py").read_text()
    assert "from mavlink_signing import" in server
    assert not (ROOT / "sim_vehicle" / "signing.py").exists()  # no second copy


def test_shared_geodesy_package_is_pure_and_used_by_both_processes():
    """wgs84_ned (the float geodesy of one point) imports neither process, pymavlink, sockets
    nor clocks; the ground station's frames and the vehicle's home are built on it."""
    bad = _shared_package_imports(ROOT / "wgs84_ned", FORBIDDEN_IN_CORES | {"groundstation"})
    assert not bad, bad
    assert any(
        imported.split(".")[0] == "wgs84_ned" for _, imported in _direct("groundstation.frames")
    )
    assert "from wgs84_ned import" in (ROOT / "sim_vehicle" / "geo.py").read_text()


# ------------------------------------------------------------------------ the sweep's libraries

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


# ------------------------------------------------------------------------------ sim_vehicle's

VEHICLE_PKG = ROOT / "sim_vehicle"
VEHICLE_CORES = (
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


def _top_level_imports(path: Path) -> set[str]:
    """The top-level package of every absolute import in ``path`` (TYPE_CHECKING ones aside)."""
    return {
        name.split(".")[0]
        for _, name in imports_of(path.read_text(), "sim_vehicle.x")
        if not name.startswith("sim_vehicle")
    }


def test_vehicle_cores_import_no_sockets_clocks_rerun_or_pymavlink():
    for name in VEHICLE_CORES:
        bad = _top_level_imports(VEHICLE_PKG / f"{name}.py") & FORBIDDEN_IN_CORES
        assert not bad, f"sim_vehicle/{name}.py imports {bad}"


def test_sim_vehicle_never_imports_groundstation():
    for path in VEHICLE_PKG.glob("*.py"):
        assert "groundstation" not in _top_level_imports(path), path


def test_only_the_vehicles_mavlink_server_and_bench_import_pymavlink():
    users = {p.stem for p in VEHICLE_PKG.glob("*.py") if "pymavlink" in _top_level_imports(p)}
    assert "mavlink_server" in users and users <= {"mavlink_server", "bench"}, users
