"""`groundstation`'s command line: only the chosen command's module is imported (issue 14's
instant start-up), and the help texts read from the sources are the modules' own."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

from groundstation import bench, cli, commands, figures

HEAVY = (
    "numpy",
    "scipy",
    "casadi",
    "osqp",
    "rerun",
    "pymavlink",
    "matplotlib",
    "filterpy",
    "dask",
    "pandas",
)


def _imported_after(code: str) -> list[str]:
    probe = (
        f"import json, sys\nfrom groundstation import cli\n{code}\n"
        f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    )
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_top_level_help_imports_nothing_heavy():
    assert _imported_after("cli.build_parser(['--help']).format_help()") == []
    assert _imported_after("cli.build_parser(['bench']).format_help()") == []


def test_the_chosen_command_is_imported_and_has_its_flags():
    # fly and plan import their parts when they run: their parsers need nothing heavy
    assert _imported_after("cli.build_parser(['fly', '--help']).format_help()") == []
    assert _imported_after("cli.build_parser(['plan', '--help']).format_help()") == []
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "fly", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    for flag in ("--connect", "--plan", "--clock", "--set"):
        assert flag in r.stdout


def test_help_texts_from_the_sources_are_the_modules_own():
    for pkg, names in ((commands, cli._COMMANDS), (bench, None), (figures, None)):
        for name in cli._names(pkg, names):
            mod = importlib.import_module(f"{pkg.__name__}.{name}")
            assert cli._help_of(pkg, name) == mod.HELP and mod.HELP, (pkg.__name__, name)


def test_help_lists_every_command_and_exits_0():
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    for name in (*cli._COMMANDS, "bench", "figures"):
        assert f"    {name}" in r.stdout
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "bench", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    for name in cli._names(bench):
        assert f"    {name}" in r.stdout


def test_the_full_parser_still_knows_every_flag():
    p = cli.build_parser()  # argv None: every module, as before
    args = p.parse_args(["bench", "plan", "--json"])
    assert args.func is not None and args.json
    args = p.parse_args(["fly", "missions/paper.toml", "--clock", "lockstep"])
    assert args.clock == "lockstep"


def _help_targets():
    for group, pkg in (("bench", bench), ("figures", figures)):
        for name in cli._names(pkg):
            yield pytest.param(group, name)


@pytest.mark.parametrize(("group", "name"), list(_help_targets()))
def test_every_bench_and_figure_help_imports_nothing_heavy(group, name):
    """``bench X --help`` / ``figures X --help`` import X itself, whose top imports nothing
    heavy (numpy & co. are imported by the functions that run it)."""
    assert _imported_after(f"cli.build_parser(['{group}', '{name}', '--help'])") == []


def test_every_bench_and_figure_help_is_the_modules_own():
    import argparse

    for group, pkg in (("bench", bench), ("figures", figures)):
        for name in cli._names(pkg):
            mod = importlib.import_module(f"{pkg.__name__}.{name}")
            own = argparse.ArgumentParser(add_help=False)
            mod.add_arguments(own)
            r = subprocess.run(
                [sys.executable, "-m", "groundstation", group, name, "--help"],
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert r.returncode == 0, r.stderr
            for action in own._actions:
                for flag in action.option_strings:
                    assert flag in r.stdout, (group, name, flag)


def test_the_parsers_literal_choices_are_the_cores_own():
    from groundstation.bench import plan as bench_plan
    from groundstation.commands import fly, plan
    from groundstation.flight import Pacing
    from groundstation.planning import planner
    from groundstation.vehicle_child import VEHICLE_STARTERS

    assert set(fly.PACING_NAMES) == {p.value for p in Pacing}
    assert fly.VEHICLE_STARTS == tuple(VEHICLE_STARTERS)
    assert plan.METHODS == planner.METHODS
    assert plan.START_KINDS == planner.START_KINDS
    assert plan.DEFAULT_STARTS == planner.DEFAULT_STARTS
    import argparse

    p = argparse.ArgumentParser()
    bench_plan.add_arguments(p)
    method = next(a for a in p._actions if a.dest == "method")
    assert tuple(method.choices) == planner.METHODS


def test_sim_vehicle_help_imports_neither_numpy_nor_pymavlink():
    probe = (
        "import sys\nfrom sim_vehicle import cli\ncli.build_parser().format_help()\n"
        "print(sorted(m for m in ('numpy', 'pymavlink', 'pymap3d') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_fly_reaches_planning_without_the_flight_stack(tmp_path):
    """What ``fly`` imports before it plans (the planning starts within 0.5 s: bench cli)."""
    missing = tmp_path / "missing.json"
    code = (
        "import sys\nfrom groundstation import cli\n"
        f"rc = cli.main(['fly', 'missions/paper.toml', '--plan', {str(missing)!r}])\n"
        "assert rc == 2, rc"
    )
    after = _imported_after(code)
    assert not {"scipy", "casadi", "osqp", "rerun", "pymavlink", "filterpy"} & set(after), after
