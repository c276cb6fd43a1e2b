"""Command line: ``groundstation <command> ...``; the only wiring point.

Commands live in ``groundstation/commands/<name>.py`` (``NAME``, ``HELP``, ``add_arguments``,
``run``); ``bench`` and ``figures`` dispatch to ``groundstation/bench/<target>.py`` and
``groundstation/figures/<name>.py`` (``HELP``, ``add_arguments``, ``run``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import pkgutil
import sys
from types import ModuleType

from . import bench as bench_pkg
from . import commands as commands_pkg
from . import figures as figures_pkg

_COMMANDS = ("fly", "plan", "replay", "compare")


def _modules(pkg: ModuleType, names: tuple[str, ...] | None = None) -> dict[str, ModuleType]:
    found = names or tuple(
        sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))
    )
    return {name: importlib.import_module(f"{pkg.__name__}.{name}") for name in found}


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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="groundstation", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, mod in _modules(commands_pkg, _COMMANDS).items():
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    bench = sub.add_parser("bench", help="benchmarks that print median and p99 timings")
    bsub = bench.add_subparsers(dest="target", required=True, metavar="TARGET")
    for name, mod in _modules(bench_pkg).items():
        p = bsub.add_parser(name, help=mod.HELP, description=mod.HELP)
        p.add_argument("--json", action="store_true", help="print the rows as a JSON list")
        mod.add_arguments(p)
        p.set_defaults(func=_run_bench, bench_module=mod)
    figs = sub.add_parser(
        "figures", help="reproduce the paper's figures as PNGs under docs/figures/"
    )
    fsub = figs.add_subparsers(dest="figure", required=True, metavar="NAME")
    for name, mod in _modules(figures_pkg).items():
        p = fsub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:  # commands that fly handle it themselves (they land first)
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
