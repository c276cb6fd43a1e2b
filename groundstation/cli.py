"""Command line: ``groundstation <command> ...``, each command in its own module, imported only
when it is the one run (the start-up reads the help texts from the sources).

A command module imports only light modules at its top (the standard library, argparse, small
project modules) and its heavy dependencies (numpy, casadi, osqp, rerun, matplotlib, ...) in the
functions that run it, so ``--help`` of any command, bench target or figure imports the module
and answers at once (``groundstation bench cli``).

Commands live in ``groundstation/commands/<name>.py`` (``NAME``, ``HELP``, ``add_arguments``,
``run``); ``bench`` and ``figures`` dispatch to ``groundstation/bench/<target>.py`` and
``groundstation/figures/<name>.py`` (``HELP``, ``add_arguments``, ``run``).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import json
import math
import os
import pkgutil
import sys
from pathlib import Path
from types import ModuleType

from . import bench as bench_pkg
from . import commands as commands_pkg
from . import figures as figures_pkg

# One BLAS thread unless the user says otherwise, set before numpy is first imported (every
# command imports it lazily; a sweep worker's forkserver preloads this module first): every matrix
# here is small, and OpenBLAS's extra thread per core only costs start-up and spinning beside
# the other process of a flight. Building the paper's MPC: 65-100 ms of CPU -> 16 ms
# (docs/performance.md).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

_COMMANDS = ("fly", "plan", "replay", "compare", "sweep")


def _names(pkg: ModuleType, names: tuple[str, ...] | None = None) -> tuple[str, ...]:
    return names or tuple(
        sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))
    )


def _help_of(pkg: ModuleType, name: str) -> str:
    """A module's ``HELP``, read from its source without importing it: ``groundstation --help``
    and every other command's start-up import nothing heavy (numpy, scipy, casadi, rerun, ...);
    only the chosen command's module is imported."""
    spec = importlib.util.find_spec(f"{pkg.__name__}.{name}")
    tree = ast.parse(Path(spec.origin).read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "HELP" for t in node.targets
        ):
            return str(ast.literal_eval(node.value))
    return ""


def _chosen(argv: list[str]) -> list[str]:
    """The positional words of ``argv`` before the first option: the command (and target)."""
    words = []
    for a in argv:
        if a.startswith("-"):
            break
        words.append(a)
    return words


def _json_default(x):
    return None if isinstance(x, float) and not math.isfinite(x) else str(x)


def _run_bench(args: argparse.Namespace) -> int:
    rows = args.bench_module.run(args)
    if args.json:
        print(json.dumps(rows, indent=2, default=_json_default))
    else:
        keys = list(dict.fromkeys(k for r in rows for k in r))
        print("  ".join(f"{k:>14}" for k in keys))
        for r in rows:
            print(
                "  ".join(
                    f"{r.get(k, ''):>14.6g}"
                    if isinstance(r.get(k), float)
                    else f"{r.get(k, '')!s:>14}"
                    for k in keys
                )
            )
    return 0


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole command line; only the modules of the command ``argv`` names are imported (all
    of them with ``argv=None``), and only the help texts it can print are read."""
    words = None if argv is None else _chosen(argv)

    def wanted(*path: str) -> bool:
        return words is None or words[: len(path)] == list(path)

    def entry(sub, pkg: ModuleType, name: str, *parent: str):
        """(parser, module or None): the chosen module imported, with its own HELP; the others
        with the HELP from their source where their parent's listing can show it."""
        mod = importlib.import_module(f"{pkg.__name__}.{name}") if wanted(*parent, name) else None
        listed = words is None or words == list(parent)
        h = mod.HELP if mod is not None else _help_of(pkg, name) if listed else None
        return sub.add_parser(name, help=h, description=h), mod

    parser = argparse.ArgumentParser(prog="groundstation", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _COMMANDS:
        p, mod = entry(sub, commands_pkg, name)
        if mod is not None:
            mod.add_arguments(p)
            p.set_defaults(func=mod.run)
    for group, pkg, help_, dest, meta in (
        ("bench", bench_pkg, "benchmarks that print median and p99 timings", "target", "TARGET"),
        (
            "figures",
            figures_pkg,
            "reproduce the paper's figures as PNGs under docs/figures/",
            "figure",
            "NAME",
        ),
    ):
        g = sub.add_parser(group, help=help_)
        gsub = g.add_subparsers(dest=dest, required=True, metavar=meta)
        for name in _names(pkg) if wanted(group) else ():
            p, mod = entry(gsub, pkg, name, group)
            if mod is None:
                continue
            if group == "bench":
                p.add_argument("--json", action="store_true", help="print the rows as a JSON list")
                mod.add_arguments(p)
                p.set_defaults(func=_run_bench, bench_module=mod)
            else:
                mod.add_arguments(p)
                p.set_defaults(func=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:  # commands that fly handle it themselves (they land first)
        print("interrupted", file=sys.stderr)
        return 130
    except ImportError as e:  # a C extension's initialisation cut short by Ctrl-C
        if not isinstance(e.__cause__, KeyboardInterrupt):
            raise
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
