"""`groundstation`'s command line: only the chosen command's module is imported (issue 14's
instant start-up), and the help texts read from the sources are the modules' own."""

from __future__ import annotations

import importlib
import subprocess
import sys

from groundstation import bench, cli, commands, figures

HEAVY = ("numpy", "scipy", "casadi", "osqp", "rerun", "pymavlink", "matplotlib", "filterpy")


def _imported_after(code: str) -> list[str]:
    probe = f"import sys\nfrom groundstation import cli\n{code}\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return eval(r.stdout.strip().splitlines()[-1])  # a list of names printed by the probe


def test_top_level_help_imports_nothing_heavy():
    assert _imported_after("cli.build_parser(['--help']).format_help()") == []
    assert _imported_after("cli.build_parser(['bench']).format_help()") == []


def test_the_chosen_command_is_imported_and_has_its_flags():
    assert "numpy" in _imported_after("cli.build_parser(['fly', '--help'])")
    r = subprocess.run([sys.executable, "-m", "groundstation", "fly", "--help"],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    for flag in ("--connect", "--plan", "--clock", "--set"):
        assert flag in r.stdout


def test_help_texts_from_the_sources_are_the_modules_own():
    for pkg, names in ((commands, cli._COMMANDS), (bench, None), (figures, None)):
        for name in cli._names(pkg, names):
            mod = importlib.import_module(f"{pkg.__name__}.{name}")
            assert cli._help_of(pkg, name) == mod.HELP and mod.HELP, (pkg.__name__, name)


def test_help_lists_every_command_and_exits_0():
    r = subprocess.run([sys.executable, "-m", "groundstation", "--help"], capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    for name in (*cli._COMMANDS, "bench", "figures"):
        assert f"    {name}" in r.stdout
    r = subprocess.run([sys.executable, "-m", "groundstation", "bench", "--help"],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    for name in cli._names(bench):
        assert f"    {name}" in r.stdout


def test_the_full_parser_still_knows_every_flag():
    p = cli.build_parser()  # argv None: every module, as before
    args = p.parse_args(["bench", "plan", "--json"])
    assert args.func is not None and args.json
    args = p.parse_args(["fly", "missions/paper.toml", "--clock", "lockstep"])
    assert args.clock == "lockstep"
