"""The plan command, the plan bench and the planner figures, through the real CLI."""

import json
from pathlib import Path

import numpy as np
import pytest

from groundstation import cli

REPO = Path(__file__).resolve().parents[2]
MISSION = str(REPO / "missions" / "paper.toml")


def test_plan_command_writes_plan_json(tmp_path, capsys):
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    rc = cli.main(
        ["plan", MISSION, "--set", "mission.duration_s=40", "--out", str(out), "--plot", str(png)]
    )
    assert rc == 0
    d = json.loads(out.read_text())
    for key in (
        "time_s",
        "position_m",
        "power_w",
        "avg_secrecy_bps_hz",
        "objective_history",
        "method",
        "start",
        "baselines",
    ):
        assert key in d
    assert np.shape(d["position_m"]) == (80, 2) and len(d["power_w"]) == 80
    assert d["position_m"][0] == [500.0, 0.0] and d["position_m"][-1] == [100.0, 400.0]
    assert d["avg_secrecy_bps_hz"] > 10 * d["baselines"]["straight_equal_power"]
    assert png.stat().st_size > 10_000
    cap = capsys.readouterr()
    assert "start 1/" in cap.err  # progress is shown
    assert "average secrecy" in cap.out


@pytest.mark.parametrize(
    "override, needle",
    [
        ("mission.duration_s=60.2", "duration_s"),
        ("mission.duration_s=10", "duration_s"),
        ("radio.uav_avg_power_w=-1", "uav_avg_power_w"),
    ],
)
def test_plan_command_bad_input_is_one_line_exit_2(tmp_path, capsys, override, needle):
    rc = cli.main(["plan", MISSION, "--set", override, "--out", str(tmp_path / "p.json")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "p.json").exists()


def test_bench_plan_rows(capsys):
    rc = cli.main(
        ["bench", "plan", "--json", "--mission", MISSION, "--durations", "30", "--repeats", "1"]
    )
    assert rc == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[0]["duration_s"] == 30.0 and rows[0]["n_slots"] == 60
    assert rows[0]["median_s"] > 0 and rows[0]["p99_s"] >= rows[0]["median_s"]


def _figures_planner(out_dir, only: str) -> int:
    return cli.main(
        [
            "figures",
            "planner",
            "--out-dir",
            str(out_dir),
            "--mission",
            MISSION,
            "--no-ao",
            "--accels",
            "2.5,8",
            "--robust-mission",
            str(REPO / "missions" / "paper-uncertain-eve.toml"),
            "--only",
            only,
        ]
    )


# Two tests, the paper's figures and the discs', so that two workers draw them side by side (one
# took 200 s of a loaded suite, its longest test, often its last)
@pytest.mark.slow
def test_figures_planner_paper(tmp_path, capsys):
    assert _figures_planner(tmp_path, "paper") == 0
    names = (
        "fig2_trajectories.png",
        "fig3_secrecy_vs_duration.png",
        "fig3_cost_of_feasibility.png",
    )
    for name in names:
        assert (tmp_path / name).stat().st_size > 10_000
    assert not list(tmp_path.glob("fig_robust_*"))
    table = capsys.readouterr().out
    rows = [ln for ln in table.splitlines() if ln.startswith("| ")]
    assert len(rows) == 2 + 10 + 16, rows  # two headers; 5 durations x 2 powers; 16 limit cases
    # the paper's figures keep the paper's problem (no vehicle limits): 2.9398 bps/Hz at 60 s
    assert "| 60 | 10 | 2.9398 |" in table
    assert "| 60 | thrust | at rest | 2.5 | too short | - |" in table


@pytest.mark.slow
def test_figures_planner_robust(tmp_path, capsys):
    assert _figures_planner(tmp_path, "robust") == 0
    for name in ("fig_robust_trajectories.png", "fig_robust_worst_case_vs_radius.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert not list(tmp_path.glob("fig2_*")) and not list(tmp_path.glob("fig3_*"))
    table = capsys.readouterr().out
    rows = [ln for ln in table.splitlines() if ln.startswith("| ")]
    assert len(rows) == 1 + 10, rows  # a header; 4 radii x 2 layouts, three suspects, the mission
    # eavesdroppers in discs: at radius 0 the robust plan is the nominal one (docs/planning.md)
    assert "| Eve within 0 m | 2.9398 | 2.9398 | +0.00 % |" in table


def test_plan_json_carries_the_vehicle_limits(tmp_path, capsys):
    out = tmp_path / "plan.json"
    sets = ["planner.model=accel", "planner.accel_max_mps2=5", "planner.end_at_rest=true"]
    args = [a for s in sets for a in ("--set", s)]
    assert cli.main(["plan", MISSION, *args, "--out", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert (d["model"], d["accel_max_mps2"], d["end_at_rest"]) == ("accel", 5.0, True)
    q = np.asarray(d["position_m"])
    v = np.diff(np.vstack([q[:1], q, q[-1:]]), axis=0) / 0.5  # v_0 = 0 and v_N = 0
    assert np.max(np.linalg.norm(np.diff(v, axis=0) / 0.5, axis=1)) <= 5.0 + 1e-6
    assert (
        cli.main(
            ["plan", MISSION, "--set", "planner.accel_max_mps2=inf", "--out", str(out), "--quiet"]
        )
        == 0
    )
    assert json.loads(out.read_text())["accel_max_mps2"] is None  # no limit: the paper's plan


def test_too_short_for_the_limits_is_one_line_naming_keys_and_shortest_duration(tmp_path, capsys):
    sets = ["planner.accel_max_mps2=2.5", "planner.end_at_rest=true"]  # thrust, 3 m/s wind
    args = [a for s in sets for a in ("--set", s)]
    rc = cli.main(["plan", MISSION, *args, "--out", str(tmp_path / "p.json")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for key in (
        "mission.duration_s",
        "planner.model",
        "planner.accel_max_mps2",
        "planner.end_at_rest",
        ">= 61 s",
    ):
        assert key in err[0], err[0]
    assert not (tmp_path / "p.json").exists()
