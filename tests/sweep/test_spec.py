"""Sweep specs: the runs a spec asks for, and one line (exit 2) for each kind of mistake."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.mission import load_mission, parse_override
from groundstation.sweep.spec import SpecError, load_spec, spec_from_dict, toml_value

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "missions" / "paper.toml")


def test_grid_runs_and_seeds_are_the_cartesian_product():
    spec = spec_from_dict(
        {
            "mission": PAPER,
            "set": ["mission.duration_s=20"],
            "seeds": 3,
            "grid": {"control.horizon": [5, 10], "wind": {"speed_mps": [0.0, 5.0]}},
            "runs": [{"name": "a", "set": ['control.model="paper"']}, {"name": "b"}],
        }
    )
    assert len(spec.runs) == 2 * 2 * 2 * 3
    assert len({r.run_id for r in spec.runs}) == len(spec.runs)
    combos = {
        (r.name, r.columns["control.horizon"], r.columns["wind.speed_mps"], r.seed)
        for r in spec.runs
    }
    assert len(combos) == 24 and {c[3] for c in combos} == {0, 1, 2}
    for r in spec.runs:
        sets = r.fly_sets()
        assert sets[0] == "mission.duration_s=20" and sets[-1] == f"wind.seed={r.seed}"
        m = load_mission(PAPER, sets)  # what `fly --set` makes of them
        assert m.control.horizon == r.columns["control.horizon"]
        assert m.wind.speed_mps == r.columns["wind.speed_mps"] and m.wind.seed == r.seed
        assert m.control.model == ("paper" if r.name == "a" else "lag")


def test_seeds_as_a_list_and_no_seeds_keep_the_missions_own():
    spec = spec_from_dict({"mission": PAPER, "seeds": [7, 3]})
    assert [r.seed for r in spec.runs] == [7, 3]
    (only,) = spec_from_dict({"mission": PAPER}).runs
    assert only.seed is None and only.fly_sets() == ()


@pytest.mark.parametrize(
    "value", [5, -2, 1.5, math.inf, -math.inf, True, "paper", 'a "b"', [1.0, 2.0], [400.0, -100.5]]
)
def test_toml_values_read_back_as_the_same_value(value):
    _, _, back = parse_override(f"x.y={toml_value(value)}")
    assert back == (list(value) if isinstance(value, list) else value)
    assert type(back) is type(value)


def test_the_example_spec_loads(tmp_path):
    spec = load_spec(ROOT / "examples" / "sweep-short.toml")
    assert len(spec.runs) == 6 and spec.mission == Path(ROOT / "missions" / "paper.toml")


BAD = [
    ({"mission": PAPER, "seed": 3}, "seed: unknown key; expected one of"),
    ({}, "mission = None: expected the path of a mission file"),
    ({"mission": "/nope/x.toml"}, "mission = '/nope/x.toml': not found"),
    ({"mission": PAPER, "seeds": 0}, "seeds = 0: expected a count"),
    ({"mission": PAPER, "seeds": [1, -1]}, "seeds = [1, -1]: expected a count"),
    (
        {"mission": PAPER, "grid": {"control.horizon": 5}},
        "grid.control.horizon = 5: expected a non-empty list",
    ),
    (
        {"mission": PAPER, "grid": {"control.horizon": [10, "x"]}},
        "grid.control.horizon = [10, 'x']: control.horizon = 'x': expected",
    ),
    (
        {"mission": PAPER, "grid": {"control.horizonx": [1]}},
        "grid.control.horizonx = [1]: control.horizonx: unknown key; expected one of",
    ),
    (
        {"mission": PAPER, "set": ["wind.speed_mps"]},
        "set: --set 'wind.speed_mps': expected KEY=VALUE",
    ),
    (
        {"mission": PAPER, "set": ["wind.speed_mps=99"]},
        "wind.speed_mps = 99: expected a steady wind",
    ),
    ({"mission": PAPER, "seeds": 2, "set": ["wind.seed=4"]}, "the wind seed is set by `seeds`"),
    ({"mission": PAPER, "runs": [{"name": "a", "sets": []}]}, "runs[0].sets: unknown key"),
    (
        {"mission": PAPER, "runs": [{"name": "a", "set": ["control.horizon=0"]}]},
        "runs 'a': control.horizon = 0: expected",
    ),
    ({"mission": PAPER, "timeout_s": -1}, "timeout_s = -1: expected a wall-time limit"),
    ({"mission": PAPER, "plan": "once"}, "plan = 'once': expected one of 'shared', 'per_run'"),
]


@pytest.mark.parametrize(("data", "message"), BAD)
def test_a_bad_spec_is_one_line_naming_the_field_the_value_and_what_was_expected(data, message):
    with pytest.raises(SpecError) as e:
        spec_from_dict(data)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_the_command_says_it_in_one_line_with_exit_2(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(f'mission = "{PAPER}"\n[grid]\n"control.horizon" = [10, "x"]\n')
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "sweep", str(spec)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"error: {spec}: grid.control.horizon = [10, 'x']: ")
    assert not (tmp_path / "logs").exists()  # nothing flown, nothing created
    spec.write_text("mission = [\n")
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "sweep", str(spec)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "not valid TOML" in r.stderr and len(r.stderr.splitlines()) == 1
