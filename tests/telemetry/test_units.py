"""Units without a flight: per-slot secrecy, covariance ellipses, a flight that never started."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation import metrics
from groundstation.mission import load_mission
from groundstation.telemetry import replay, slots
from groundstation.telemetry.rerun_sink import RerunSink

from .conftest import PAPER

MISSION = load_mission(PAPER)


def test_per_slot_secrecy_averages_to_the_planned_metric():
    rng = np.random.default_rng(3)
    q = rng.uniform(0, 500, size=(40, 2))
    p = rng.uniform(0, 20, size=40)
    per_slot = metrics.slot_secrecy_bps_hz(
        q, p, radio=MISSION.radio, scene=MISSION.scene, altitude_m=100.0
    )
    avg = metrics.planned_secrecy_bps_hz(
        position_ne_m=q, power_w=p, radio=MISSION.radio, scene=MISSION.scene, altitude_m=100.0
    )
    assert np.mean(per_slot) == pytest.approx(avg, rel=1e-12)
    # the average of an independent sum, slot by slot, over secrecy.rates_bps_hz
    from groundstation import secrecy

    total = 0.0
    for qi, pi in zip(q, p, strict=True):
        r = secrecy.rates_bps_hz(
            qi[None],
            power_w=pi,
            bs_power_w=MISSION.radio.bs_power_w,
            gamma0_per_w=secrecy.gamma0_per_w(MISSION.radio.ref_gain_db, MISSION.radio.noise_dbm),
            altitude_m=100.0,
            bs_m=MISSION.scene.bs_m,
            bob_m=MISSION.scene.bob_m,
            eve_m=MISSION.scene.eve_m,
        )
        total += max(min(float(r.r_ub[0]), float(r.r_au[0])) - float(r.r_ue[0]), 0.0)
    assert avg == pytest.approx(total / len(q), rel=1e-12)
    q[3] = np.nan
    out = metrics.slot_secrecy_bps_hz(
        q, p, radio=MISSION.radio, scene=MISSION.scene, altitude_m=100.0
    )
    assert math.isnan(out[3]) and np.all(np.isfinite(np.delete(out, 3)))
    with pytest.raises(ValueError, match="power_w"):
        metrics.slot_secrecy_bps_hz(
            q, p[:3], radio=MISSION.radio, scene=MISSION.scene, altitude_m=100.0
        )


def test_covariance_ellipse_is_the_two_sigma_contour():
    P = np.array([[4.0, 1.5], [1.5, 2.0]])
    c = np.array([10.0, -5.0])
    ell = slots.covariance_ellipse_ne(c, P)
    d = ell - c
    m2 = np.einsum("ij,jk,ik->i", d, np.linalg.inv(P), d)  # Mahalanobis^2 of each point
    assert np.allclose(m2, 4.0, rtol=1e-12)
    assert np.allclose(ell[0], ell[-1])  # closed
    assert slots.covariance_ellipse_ne(c, np.full((2, 2), np.nan)) is None
    assert slots.covariance_ellipse_ne(c, np.array([[1.0, 2.0], [2.0, 1.0]])) is None


def test_a_flight_that_never_reached_its_mission_still_has_figures(tmp_path):
    sink = RerunSink(tmp_path / "r.rrd", recording_name="never started", say=lambda _m: None)
    sink.log_scene(
        nodes_m={"bs": MISSION.scene.bs_m},
        altitude_m=100.0,
        plan_time_s=np.arange(3) * 0.5,
        plan_position_m=np.array([[200.0, 0.0]] * 3),
        plan_power_w=np.ones(3),
        mission_toml="",
        mission=MISSION,
        n_ticks=600,
        dt_s=0.1,
    )
    sink.close(status="vehicle_lost", reason="no heartbeat", wall_s=20.0, sim_s=0.0)
    f = replay.flight_metrics(replay.load(tmp_path / "r.rrd"))
    assert f["status"] == "vehicle_lost" and f["reason"] == "no heartbeat"
    assert f["setpoints_sent"] == 0 and f["mission_ticks"] == 0
    assert f["tracking_rmse_m"] is None and f["avg_secrecy_flown_bps_hz"] is None
    assert f["tracking_rmse_m_unavailable"] == "no control tick"
    assert f["avg_secrecy_flown_bps_hz_unavailable"] == "the mission did not start"
    assert f["avg_secrecy_planned_bps_hz"] == pytest.approx(
        metrics.planned_secrecy_bps_hz(
            position_ne_m=np.array([[200.0, 0.0]] * 3),
            power_w=np.ones(3),
            radio=MISSION.radio,
            scene=MISSION.scene,
            altitude_m=100.0,
        ),
        rel=1e-15,
    )


def test_flown_secrecy_counts_unknown_slots_as_zero_and_interpolates():
    """Slot times outside the track are unknown (0 in the average); inside, linear in time."""
    slot_t = np.array([0.0, 1.0, 2.0, 3.0])
    track_t = np.array([0.5, 2.5])
    track = np.array([[100.0, 0.0], [300.0, 200.0]])
    kw = dict(radio=MISSION.radio, scene=MISSION.scene, altitude_m=100.0)
    per = metrics.flown_secrecy_per_slot_bps_hz(
        truth_t_s=track_t, truth_ne_m=track, slot_t_s=slot_t, power_w=np.ones(4), **kw
    )
    assert np.isnan(per[0]) and np.isnan(per[3])
    mid = metrics.slot_secrecy_bps_hz([[150.0, 50.0], [250.0, 150.0]], np.ones(2), **kw)
    assert np.allclose(per[1:3], mid, rtol=1e-12)
    avg = metrics.flown_secrecy_bps_hz(
        truth_t_s=track_t, truth_ne_m=track, slot_t_s=slot_t, power_w=np.ones(4), **kw
    )
    assert avg == pytest.approx((mid[0] + mid[1]) / 4, rel=1e-12)


def test_position_nees_against_a_hand_computed_value():
    # e = (1, 2), P = [[4, 1], [1, 2]]: P^-1 = [[2, -1], [-1, 4]] / 7, e^T P^-1 e = (2 - 4 + 16) / 7
    out = metrics.position_nees(
        [[1.0, 2.0], [1.0, np.nan], [1.0, 2.0]], [[4.0, 1.0, 2.0], [4.0, 1.0, 2.0], [1.0, 2.0, 1.0]]
    )
    assert out[0] == pytest.approx(14.0 / 7.0, rel=1e-12)
    assert np.isnan(out[1]) and np.isnan(out[2])  # unknown error; not positive definite


def test_a_file_cut_inside_a_flush_keeps_whole_ticks():
    """A SIGKILL during a flush leaves some tick entities one batch longer than others."""
    from pathlib import Path

    long = replay.Series(t_s=np.arange(10.0), values=list(range(10)), wall_s=np.arange(10.0))
    short = replay.Series(t_s=np.arange(7.0), values=list(range(7)), wall_s=np.arange(7.0))
    other = replay.Series(t_s=np.arange(12.0), values=list(range(12)))  # not a tick entity
    rec = replay.Recording(
        path=Path("x.rrd"),
        application_id="a",
        complete=False,
        series={"tick/k": long, "tick/in_mission": short, "truth/position_ned_m": other},
    )
    replay._trim_ticks(rec)
    assert len(rec["tick/k"].t_s) == 7 and rec["tick/k"].values == list(range(7))
    assert len(rec["tick/k"].wall_s) == 7
    assert len(rec["truth/position_ned_m"].t_s) == 12
