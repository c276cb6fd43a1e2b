"""`groundstation figures mpc`: which flights it asks for, and how it summarises them."""

import numpy as np
import pytest

from groundstation.figures.mpc import RunResult, RunSpec, run_specs, summary_rows


def test_fig5_flies_the_papers_mpc_for_every_horizon_and_seed():
    specs = run_specs(("fig5",), list(range(50)))
    assert len(specs) == 150 and len({s.key for s in specs}) == 150
    for s in specs:
        assert "control.model=paper" in s.sets and "control.offset_free=false" in s.sets
        assert f"control.horizon={s.horizon}" in s.sets and f"wind.seed={s.seed}" in s.sets
        assert "mission.duration_s=60" in s.sets and s.disturbance is None
    assert sorted({s.horizon for s in specs}) == [5, 10, 20]


def test_groups_share_runs_and_the_crosswind_changes_only_the_wind():
    specs = run_specs(("fig5", "fig4", "crosswind", "lag"), [0, 1])
    keys = [s.key for s in specs]
    assert len(keys) == len(set(keys))
    # fig4's T = 60 run and the lag table's paper baseline are fig5 runs, flown once
    assert len([k for k in keys if k.startswith("paper-T60-N20-wp-")]) == 2
    assert len([k for k in keys if k.startswith("paper-T100-")]) == 1
    cross = [s for s in specs if s.group == "crosswind"]
    assert {s.variant for s in cross} == {"paper", "paper+drift", "paper+observed", "lag+wind"}
    for s in cross:
        assert "wind.speed_mps=5" in s.sets and "wind.turbulence_mps=1" in s.sets
    assert {s.disturbance for s in cross if s.variant.startswith("paper+")} == {
        "drift",
        "observed",
    }


def _result(variant, seed, mse, secrecy):
    spec = RunSpec(
        key=f"{variant}-{seed}",
        group="crosswind",
        variant=variant,
        seed=seed,
        horizon=20,
        duration_s=60.0,
        sets=(),
    )
    z = np.zeros((1, 2))
    return RunResult(
        spec=spec,
        mse_m2=mse,
        mse_late_m2=mse / 2,
        secrecy_flown_bps_hz=secrecy,
        secrecy_planned_bps_hz=3.0,
        status="completed",
        truth_m=z,
        reference_m=z,
    )


def test_summary_rows_are_the_percentiles_of_the_selected_runs():
    rng = np.random.default_rng(0)
    mse = rng.uniform(1.0, 100.0, size=20)
    sec = rng.uniform(2.0, 3.0, size=20)
    runs = [_result("a", i, mse[i], sec[i]) for i in range(20)]
    runs += [_result("b", i, 1e6, 0.0) for i in range(3)]
    (row,) = summary_rows(runs, lambda r: r.spec.variant == "a", lambda r: r.spec.variant)
    assert row["runs"] == 20 and row["completed"] == 20
    assert row["mse_median"] == pytest.approx(np.median(mse))
    assert row["mse_p10"] == pytest.approx(np.percentile(mse, 10))
    assert row["mse_p90"] == pytest.approx(np.percentile(mse, 90))
    assert row["secrecy_mean"] == pytest.approx(np.mean(sec))
    assert row["late_median"] == pytest.approx(np.median(mse / 2))


def test_the_papers_groups_fly_the_papers_plan_and_the_feasible_group_both():
    """The paper's figures keep the paper's problem (no acceleration limit) although the
    mission's default plan is now the feasible one; the feasible group flies each seed on both."""
    specs = run_specs(("fig5", "fig4", "crosswind", "lag", "feasible"), [0, 1])
    for s in specs:
        paper_plan = "planner.accel_max_mps2=inf" in s.sets
        assert paper_plan == (s.plan == "paper"), s.key
    feas = [s for s in specs if s.group == "feasible"]
    assert {(s.plan, s.duration_s) for s in feas} == {
        ("paper", 60.0),
        ("paper", 100.0),
        ("feasible", 60.0),
        ("feasible", 100.0),
    }
    assert len([s for s in feas if s.duration_s == 60.0]) == 4  # 2 seeds x 2 plans
    assert all(
        s.variant == "default"
        and not any(x.startswith("control.") for x in s.sets if not x.startswith("control.horizon"))
        for s in feas
    )
    assert len({s.key for s in specs}) == len(specs)
