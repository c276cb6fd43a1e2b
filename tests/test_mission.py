"""The mission loader: every file in missions/ loads; bad input names the key, value and expectation."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from groundstation.mission import MissionError, load_mission, mission_from_dict, parse_override

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper.toml"


@pytest.mark.parametrize("path", sorted((ROOT / "missions").glob("*.toml")), ids=lambda p: p.name)
def test_every_mission_file_loads(path):
    m = load_mission(path)
    assert m.mission.duration_s > 0


def test_paper_scenario_matches_section_5():
    m = load_mission(PAPER)
    assert m.scene.bs_m == (100.0, 300.0)
    assert m.scene.bob_m == (200.0, 0.0)
    assert m.scene.eve_m == (400.0, 300.0)
    assert m.scene.start_m == (500.0, 0.0)
    assert m.scene.end_m == (100.0, 400.0)
    assert (m.mission.altitude_m, m.vehicle.vmax_mps, m.mission.duration_s) == (100.0, 30.0, 60.0)
    assert (m.radio.ref_gain_db, m.radio.noise_dbm) == (-60.0, -110.0)
    assert (m.radio.bs_power_w, m.radio.uav_avg_power_w, m.planner.slot_s) == (10.0, 10.0, 0.5)
    assert math.isinf(m.radio.uav_peak_power_w)
    assert m.control.r1_diag == (1.0,) * 4 and m.control.r2_diag == (1.0,) * 2


def test_overrides_apply_with_types():
    m = load_mission(
        PAPER,
        [
            "radio.uav_avg_power_w=5",
            "wind.seed=7",
            "mission.name=other",
            "scene.bob_m=[210, 5]",
            "control.offset_free=false",
        ],
    )
    assert m.radio.uav_avg_power_w == 5.0 and isinstance(m.radio.uav_avg_power_w, float)
    assert m.wind.seed == 7 and m.name == "other" and m.scene.bob_m == (210.0, 5.0)
    assert m.control.offset_free is False


@pytest.mark.parametrize(
    ("override", "fragments"),
    [
        ("radio.bs_power_w=-1", ["radio.bs_power_w", "-1", "> 0"]),
        ("radio.bs_power_w=0", ["radio.bs_power_w", "0", "> 0"]),
        ("radio.bs_power_w=nan", ["radio.bs_power_w", "nan"]),
        ('radio.bs_power_w="ten"', ["radio.bs_power_w", "'ten'", "watts"]),
        ("radio.bogus=1", ["radio.bogus", "unknown key", "bs_power_w"]),
        ("bogus.key=1", ["bogus", "unknown section"]),
        ("wind.seed=1.5", ["wind.seed", "1.5", "integer"]),
        ("wind.seed=true", ["wind.seed", "True", "integer"]),
        ("control.horizon=0", ["control.horizon", "0", "[1, 200]"]),
        ('control.controller="lqr"', ["control.controller", "'lqr'", "'mpc'"]),
        ("scene.bob_m=[1]", ["scene.bob_m", "[1]", "list of 2"]),
        ("scene.bob_m=7", ["scene.bob_m", "7", "list of 2"]),
        ("origin.lat_deg=91", ["origin.lat_deg", "91", "[-90, 90]"]),
        ("planner.slot_s=0.7", ["planner.slot_s", "0.7", "divides"]),
        ("mission.duration_s=10", ["mission.duration_s", "10", "at least 19.36 s"]),
        ("control.dt_s=1.0", ["control.dt_s", "1.0", "<="]),
        ("noequals", ["--set", "KEY=VALUE"]),
        ("nodot=1", ["--set", "dotted"]),
    ],
)
def test_bad_values_name_key_value_and_expectation(override, fragments):
    with pytest.raises(MissionError) as err:
        load_mission(PAPER, [override])
    for frag in fragments:
        assert frag in str(err.value), (frag, str(err.value))


def test_missing_key_and_section(tmp_path):
    text = PAPER.read_text().replace("bs_power_w = 10.0", "")
    p = tmp_path / "m.toml"
    p.write_text(text)
    with pytest.raises(MissionError, match=r"radio\.bs_power_w: missing"):
        load_mission(p)
    p.write_text(
        "\n".join(line for line in PAPER.read_text().splitlines() if not line.startswith("["))
    )
    with pytest.raises(MissionError):
        load_mission(p)


def test_unreadable_files(tmp_path):
    with pytest.raises(MissionError, match="not found"):
        load_mission(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission\nduration_s = ")
    with pytest.raises(MissionError, match="not valid TOML"):
        load_mission(bad)


def test_override_parsing():
    assert parse_override("a.b=1") == ("a", "b", 1)
    assert parse_override("a.b = 2.5") == ("a", "b", 2.5)
    assert parse_override("a.b=hello") == ("a", "b", "hello")
    assert parse_override("a.b=[1, 2]") == ("a", "b", [1, 2])


def test_cli_reports_mission_errors_without_traceback(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation",
            "fly",
            str(PAPER),
            "--set",
            "radio.bs_power_w=-3",
            "--log-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert "radio.bs_power_w = -3" in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []  # nothing was written for a rejected mission


def test_planner_limits_default_and_overrides():
    m = load_mission(PAPER, ["planner.accel_max_mps2=inf"])
    assert math.isinf(m.planner.accel_max_mps2)
    # without the key, the planner's bound is the vehicle's
    base = tomllib.loads(PAPER.read_text())
    del base["planner"]["accel_max_mps2"], base["planner"]["model"], base["planner"]["end_at_rest"]
    m = mission_from_dict(base, ["vehicle.accel_max_mps2=7.5"])
    assert m.planner.accel_max_mps2 == 7.5
    assert m.planner.model == "thrust" and m.planner.end_at_rest is False
    m = load_mission(PAPER, ["planner.model=accel", "planner.end_at_rest=true"])
    assert (m.planner.model, m.planner.end_at_rest) == ("accel", True)


@pytest.mark.parametrize(
    ("override", "fragments"),
    [
        ("planner.model=jerk", ["planner.model", "'jerk'", "'accel'", "'thrust'"]),
        ("planner.accel_max_mps2=0", ["planner.accel_max_mps2", "> 0"]),
        ("planner.accel_max_mps2=-inf", ["planner.accel_max_mps2", "> 0"]),
        ("planner.end_at_rest=1", ["planner.end_at_rest", "true or false"]),
        # 0.3 1/s drag in a 3 m/s wind takes 0.9 m/s^2 just to hover
        ("planner.accel_max_mps2=0.85", ["planner.accel_max_mps2", "0.85", "hover"]),
    ],
)
def test_bad_planner_limits(override, fragments):
    with pytest.raises(MissionError) as e:
        load_mission(PAPER, [override])
    for f in fragments:
        assert f in str(e.value), str(e.value)


# ------------------------------------------------------------------ eavesdroppers known to discs
UNCERTAIN = ROOT / "missions" / "paper-uncertain-eve.toml"


def test_eve_m_is_one_known_eavesdropper():
    m = load_mission(PAPER)
    assert [(e.position_m, e.radius_m) for e in m.scene.eve] == [((400.0, 300.0), 0.0)]
    assert m.planner.objective == "nominal"


def test_eve_entries_load_and_default_to_worst_case():
    m = load_mission(UNCERTAIN)
    assert [(e.position_m, e.radius_m) for e in m.scene.eve] == [
        ((400.0, 300.0), 25.0),
        ((170.0, -40.0), 10.0),
    ]
    assert m.scene.eve_m == (400.0, 300.0)  # the first centre, for what draws one Eve
    assert m.planner.objective == "worst_case"
    assert load_mission(UNCERTAIN, ["planner.objective=nominal"]).planner.objective == "nominal"
    r0 = load_mission(UNCERTAIN, ["scene.eve=[{position_m = [400, 300], radius_m = 0}]"])
    assert r0.planner.objective == "nominal" and r0.scene.eve[0].radius_m == 0.0


@pytest.mark.parametrize(
    "override, fragments",
    [
        (
            "scene.eve=[{position_m = [400, 300], radius_m = -5}]",
            ["scene.eve[0].radius_m = -5", ">= 0"],
        ),
        (
            "scene.eve=[{position_m = [210, 0], radius_m = 20}]",
            ["scene.eve[0].radius_m = 20", "covers", "bob_m"],
        ),
        ("scene.eve=[]", ["scene.eve = []", "at least one"]),
        (
            "scene.eve=[{position_m = [1, 2], radius_m = 1, height_m = 3}]",
            ["scene.eve[0].height_m", "unknown key"],
        ),
        ("scene.eve=[{radius_m = 1}]", ["scene.eve[0].position_m: missing"]),
        ("scene.eve=[{position_m = [1], radius_m = 1}]", ["scene.eve[0].position_m"]),
        ("scene.eve_m=[1, 2]", ["scene.eve_m = [1.0, 2.0] and [[scene.eve]]", "one of them"]),
        ("planner.objective=robust", ["planner.objective = 'robust'", "worst_case"]),
    ],
)
def test_bad_eve_entries(override, fragments):
    with pytest.raises(MissionError) as e:
        load_mission(UNCERTAIN, [override])
    for f in fragments:
        assert f in str(e.value)


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("scene.eve=[{position_m = [400, 300], radius_m = -5}]", "scene.eve[0].radius_m = -5"),
        ("scene.eve=[{position_m = [210, 0], radius_m = 20}]", "covers scene.bob_m"),
        ("scene.eve=[]", "scene.eve = []"),
    ],
)
def test_plan_cli_bad_eve_one_line_exit_2(tmp_path, override, fragment):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation",
            "plan",
            str(UNCERTAIN),
            "--set",
            override,
            "--out",
            str(tmp_path / "plan.json"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert fragment in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "plan.json").exists()
