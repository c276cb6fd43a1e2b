"""Sweep specifications (TOML) -> a validated list of runs. No I/O beyond reading the files.

A spec names a mission, overrides for every run, a grid (cartesian product), a list of named
override sets, and wind seeds::

    mission = "../missions/paper.toml"   # relative to the spec file
    set = ["mission.duration_s=20"]      # every run (the same syntax as `fly --set`)
    seeds = 5                            # wind.seed = 0..4; or a list [1, 7, 9]
    timeout_s = 600                      # wall-time limit of one flight
    plan = "shared"                      # plan once per distinct planning problem; "per_run"
    out_dir = "../logs/sweeps/x"         # the sweep's directory (default logs/sweeps/<spec>)
    shared_dir = "/nfs/sweeps/x"         # or: one every worker sees at this path (writes there)

    [grid]                               # every combination (dotted keys, quoted or nested)
    "control.horizon" = [5, 10, 20]
    wind = { speed_mps = [0, 5] }

    [[runs]]                             # each entry crossed with the grid and the seeds
    name = "paper-mpc"
    set = ["control.model=paper", "control.offset_free=false"]

Runs = (each ``runs`` entry, or one empty entry) x (the grid's product) x (each seed). Every run's
overrides are validated against the mission exactly as ``fly --set`` does (``mission.load_mission``);
a mistake is one :class:`SpecError` line naming the spec field, the value and what was expected.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..mission import MissionError, load_mission, parse_override

SEED_KEY = "wind.seed"
PLAN_MODES = ("shared", "per_run")
DEFAULT_TIMEOUT_S = 600.0
_KEYS = ("mission", "set", "seeds", "grid", "runs", "timeout_s", "plan", "out_dir", "shared_dir")
_RUN_KEYS = ("name", "set")


class SpecError(MissionError):
    """A sweep spec is invalid; the message (one line) is meant for the user."""


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """One flight of a sweep: ``fly MISSION --set <overrides>`` (the seed is ``wind.seed``).

    ``plan_sets``: the overrides the run's plan is made with (None: its own ``overrides``); runs
    whose planning problems are equal share one plan."""

    run_id: str
    mission: Path
    overrides: tuple[str, ...]
    seed: int | None = None
    name: str = ""
    columns: Mapping[str, Any] = field(default_factory=dict)  # override key -> value, for the table
    plan_sets: tuple[str, ...] | None = None

    def fly_sets(self) -> tuple[str, ...]:
        return self.overrides + (() if self.seed is None else (f"{SEED_KEY}={self.seed}",))

    def identity(self) -> dict:
        """What must match for a stored run to count as this run (run.json)."""
        return {
            "mission": str(self.mission),
            "overrides": list(self.fly_sets()),
            "seed": self.seed,
            "plan_sets": None if self.plan_sets is None else list(self.plan_sets),
        }


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    source: str
    mission: Path
    runs: tuple[RunSpec, ...]
    timeout_s: float = DEFAULT_TIMEOUT_S
    plan: str = "shared"
    out_dir: Path | None = None
    # the sweep's directory on a file system every worker sees at this same path: the workers
    # write their runs there (else a remote cluster's runs come back to the client through Dask)
    shared_dir: Path | None = None


# ------------------------------------------------------------------------------------- values
def toml_value(value: Any) -> str:
    """A TOML literal of ``value`` (what ``--set key=<literal>`` reads back as the same value)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"{value!r}")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.=+-]+", "_", text).strip("_")


def run_id_of(name: str, columns: Mapping[str, Any], seed: int | None, sets: Iterable[str]) -> str:
    """A readable, unique directory name: the name, the varied values, the seed and a hash of
    every override (two keys may share their last component)."""
    parts = [name] if name else []
    parts += [f"{k.rsplit('.', 1)[-1]}={toml_value(v)}" for k, v in columns.items()]
    if seed is not None:
        parts.append(f"s{seed:03d}")
    digest = hashlib.sha1("\n".join(sets).encode()).hexdigest()[:8]
    head = _slug("_".join(parts))[:80]
    return f"{head}-{digest}" if head else digest


# ------------------------------------------------------------------------------------- parsing
def _join(base_dir: Path, path: str) -> Path:
    """``path`` relative to the spec's directory (``..`` collapsed), or as it is if absolute."""
    return Path(path) if Path(path).is_absolute() else Path(os.path.normpath(base_dir / path))


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"control": {"horizon": [..]}}`` and ``{"control.horizon": [..]}`` -> dotted keys."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def _sets(where: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
        raise SpecError(f'{where} = {value!r}: expected a list of "section.key=value" strings')
    for s in value:
        try:
            parse_override(s)
        except MissionError as e:
            raise SpecError(f"{where}: {e}") from None
    return tuple(value)


def _seeds(value: Any) -> tuple[int, ...] | None:
    if value is None:
        return None
    ok_int = lambda n: isinstance(n, int) and not isinstance(n, bool)  # noqa: E731
    if ok_int(value):
        if not 1 <= value <= 100_000:
            raise SpecError(f"seeds = {value!r}: expected a count of seeds within [1, 100000]")
        return tuple(range(value))
    if isinstance(value, list) and value and all(ok_int(n) and 0 <= n < 2**31 for n in value):
        if len(set(value)) != len(value):
            raise SpecError(f"seeds = {value!r}: expected distinct seeds")
        return tuple(value)
    raise SpecError(
        f"seeds = {value!r}: expected a count (wind.seed = 0..count-1) or a non-empty list of "
        "integer seeds within [0, 2^31)"
    )


def _grid(value: Any) -> dict[str, list]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise SpecError(f"grid = {value!r}: expected a table of dotted mission keys -> lists")
    grid = _flatten(value)
    for key, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"grid.{key} = {vals!r}: expected a non-empty list of values")
        if key == SEED_KEY:
            raise SpecError(f"grid.{key}: the wind seed is set by `seeds`; expected another key")
    return grid


def _runs(value: Any) -> list[tuple[str, tuple[str, ...]]]:
    if value is None:
        return [("", ())]
    if not isinstance(value, list) or not value or not all(isinstance(r, Mapping) for r in value):
        raise SpecError(f"runs = {value!r}: expected a non-empty array of tables ([[runs]])")
    out = []
    for i, r in enumerate(value):
        unknown = sorted(set(r) - set(_RUN_KEYS))
        if unknown:
            raise SpecError(
                f"runs[{i}].{unknown[0]}: unknown key; expected one of {', '.join(_RUN_KEYS)}"
            )
        name = r.get("name", "")
        if not isinstance(name, str):
            raise SpecError(f"runs[{i}].name = {name!r}: expected a string")
        out.append((name, _sets(f"runs[{i}].set", r.get("set", []))))
    names = [n for n, _ in out if n]
    if len(set(names)) != len(names):
        raise SpecError(f"runs: names {names!r}: expected distinct names")
    return out


def load_spec(path: str | Path, *, validate: bool = True) -> SweepSpec:
    """Read and validate a sweep spec; every run's overrides are checked against the mission."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpecError(f"sweep spec {str(p)!r}: not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError(f"sweep spec {str(p)!r}: cannot be read ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"sweep spec {str(p)!r}: not valid TOML ({e})") from None
    try:
        return spec_from_dict(data, base_dir=p.parent, source=str(p), validate=validate)
    except SpecError as e:
        raise SpecError(f"{p}: {e}") from None


def spec_from_dict(
    data: Mapping[str, Any], *, base_dir: Path = Path("."), source: str = "", validate: bool = True
) -> SweepSpec:
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise SpecError(f"{unknown[0]}: unknown key; expected one of {', '.join(_KEYS)}")
    mission = data.get("mission")
    if not isinstance(mission, str) or not mission:
        raise SpecError(f"mission = {mission!r}: expected the path of a mission file (TOML)")
    mission_path = _join(base_dir, mission)
    base = _sets("set", data.get("set", []))
    seeds = _seeds(data.get("seeds"))
    grid = _grid(data.get("grid"))
    entries = _runs(data.get("runs"))
    timeout = data.get("timeout_s", DEFAULT_TIMEOUT_S)
    if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not timeout > 0:
        raise SpecError(f"timeout_s = {timeout!r}: expected a wall-time limit per run in s > 0")
    plan = data.get("plan", "shared")
    if plan not in PLAN_MODES:
        raise SpecError(f"plan = {plan!r}: expected one of {', '.join(map(repr, PLAN_MODES))}")
    out_dir = data.get("out_dir")
    if out_dir is not None and (not isinstance(out_dir, str) or not out_dir):
        raise SpecError(f"out_dir = {out_dir!r}: expected a directory path")
    shared_dir = data.get("shared_dir")
    if shared_dir is not None and (not isinstance(shared_dir, str) or not shared_dir):
        raise SpecError(
            f"shared_dir = {shared_dir!r}: expected the path of a directory every worker sees"
        )
    if shared_dir is not None and out_dir is not None:
        raise SpecError(
            f"shared_dir = {shared_dir!r}: the shared directory is the sweep's directory; "
            f"expected no out_dir beside it (out_dir = {out_dir!r})"
        )
    if seeds is not None:
        for where, sets in [
            ("set", base),
            *((f"runs[{i}].set", s) for i, (_, s) in enumerate(entries)),
        ]:
            for s in sets:
                if parse_override(s)[:2] == tuple(SEED_KEY.split(".")):
                    raise SpecError(
                        f"{where}: {s!r}: the wind seed is set by `seeds`; expected "
                        "no wind.seed override with seeds"
                    )

    runs = []
    keys = list(grid)
    for name, entry_sets in entries:
        for combo in itertools.product(*(grid[k] for k in keys)):
            columns = dict(zip(keys, combo, strict=True))
            grid_sets = tuple(f"{k}={toml_value(v)}" for k, v in columns.items())
            for seed in seeds or (None,):
                overrides = (*base, *entry_sets, *grid_sets)
                sets = overrides + (() if seed is None else (f"{SEED_KEY}={seed}",))
                runs.append(
                    RunSpec(
                        run_id=run_id_of(name, columns, seed, sets),
                        mission=mission_path,
                        overrides=overrides,
                        seed=seed,
                        name=name,
                        columns=columns,
                    )
                )
    spec = SweepSpec(
        source=source,
        mission=mission_path,
        runs=tuple(runs),
        timeout_s=float(timeout),
        plan=plan,
        out_dir=None if out_dir is None else _join(base_dir, out_dir),
        shared_dir=None if shared_dir is None else _join(base_dir, shared_dir),
    )
    if validate:
        validate_runs(spec.runs, grid=grid)
    return spec


def validate_runs(runs: Iterable[RunSpec], *, grid: Mapping[str, list] | None = None) -> None:
    """Each run's mission + overrides loads as ``fly --set`` would load it, else one SpecError
    line that names where the override came from."""
    runs = list(runs)
    seen: dict[str, RunSpec] = {}
    for r in runs:
        if r.run_id in seen:
            raise SpecError(f"run {r.run_id!r}: listed twice; expected distinct runs")
        seen[r.run_id] = r
    checked: set[tuple[str, ...]] = set()
    for r in runs:
        sets = r.fly_sets()
        if sets in checked:
            continue
        checked.add(sets)
        try:
            load_mission(r.mission, sets)
        except MissionError as e:
            raise SpecError(_where(r, e, grid)) from None


def _where(r: RunSpec, e: MissionError, grid: Mapping[str, list] | None) -> str:
    """Name the spec field an invalid override came from: a grid value, a runs entry, `set`."""
    msg = str(e)
    if msg.startswith("mission file"):
        return f"mission = {str(r.mission)!r}: {msg.split(': ', 1)[-1]}"
    for k, v in r.columns.items():
        if msg.startswith(f"{k} ") or msg.startswith(f"{k}:") or f"--set '{k}=" in msg:
            return f"grid.{k} = {grid[k] if grid else v!r}: {msg}"
    if r.name:
        return f"runs {r.name!r}: {msg}"
    return msg
