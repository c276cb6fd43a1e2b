"""Smoke test of the MPC benchmark's rows (speed itself is measured by the bench, not here)."""

import argparse

from groundstation.bench import mpc as bench_mpc


def test_bench_rows_have_the_documented_keys():
    parser = argparse.ArgumentParser()
    bench_mpc.add_arguments(parser)
    args = parser.parse_args(["--horizons", "5", "--duration-s", "6", "--naive-every", "5"])
    rows = bench_mpc.run(args)
    assert [r["horizon"] for r in rows] == [5]
    row = rows[0]
    for key in ("median_us", "p99_us", "naive_median_us", "cpu_median_us", "tracking_rmse_m"):
        assert row[key] > 0.0
    assert row["p99_us"] >= row["median_us"]
    assert row["steps"] == 60
    # every step an OSQP solve; OSQP's own time is part of the step's
    assert row["osqp_solves"] == 60 and row["iterations_median"] > 0
    assert 0.0 < row["osqp_median_us"] <= row["osqp_p99_us"]
    assert 0.0 < row["total_osqp_ms"] < row["total_step_ms"]
    assert isinstance(bench_mpc.HELP, str) and bench_mpc.HELP


def test_bench_flies_the_lag_model_too():
    parser = argparse.ArgumentParser()
    bench_mpc.add_arguments(parser)
    args = parser.parse_args(["--horizons", "5", "--duration-s", "6", "--model", "lag"])
    (row,) = bench_mpc.run(args)
    assert row["median_us"] > 0.0 and row["steps"] == 60
    assert row["naive_median_us"] != row["naive_median_us"]  # NaN: no naive baseline for lag


def test_the_naive_baseline_is_timed_after_the_loop_unless_interleaved():
    """Issue 14: the naive rebuild (ms of QP building) evicts the caches; it is timed on the
    recorded states after the loop by default, between the steps with --naive-interleaved.
    Both time it on the same states, and the loop itself is the same (same RMSE)."""
    parser = argparse.ArgumentParser()
    bench_mpc.add_arguments(parser)
    # no OSQP time limit: a solve cut by it on a loaded machine would change the loop's path
    base = ["--horizons", "5", "--duration-s", "6", "--naive-every", "3", "--time-limit-s", "0"]
    after = bench_mpc.run(parser.parse_args(base))[0]
    inside = bench_mpc.run(parser.parse_args([*base, "--naive-interleaved"]))[0]
    assert after["naive_interleaved"] is False and inside["naive_interleaved"] is True
    assert after["naive_median_us"] > 0.0 and inside["naive_median_us"] > 0.0
    assert after["tracking_rmse_m"] == inside["tracking_rmse_m"]
    assert after["steps"] == inside["steps"] == 60
