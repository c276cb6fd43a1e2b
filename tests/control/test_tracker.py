"""adapters.MpcTracker / mpc_config_for: what the flight loop's MPC is fed."""

import numpy as np
import pytest

from groundstation.adapters import MpcTracker, mpc_config_for
from groundstation.control.mpc import MpcConfig
from groundstation.control.reference import resample_plan
from groundstation.flight import StateEstimate
from groundstation.mission import load_mission

EST = StateEstimate(
    t_s=1.0,
    p_ne_m=np.array([3.0, -1.0]),
    v_ne_mps=np.array([4.0, 0.5]),
    drift_ne_mps=np.array([-0.6, 0.39]),
    down_m=-100.0,
)


def _tracker(monkeypatch, *, model, offset_free, disturbance="drift"):
    ref = resample_plan(np.array([0.0, 1.0, 2.0]), np.array([[0, 0], [5, 0], [10, 0.0]]), 0.1)
    # no wall-time limit: what is checked is what the MPC is fed, not how fast a loaded
    # machine solves (a first solve past 10 ms would fall back)
    cfg = MpcConfig(horizon=5, model=model, disturbance=disturbance, time_limit_s=0.0)
    tr = MpcTracker(ref, cfg, offset_free=offset_free)
    seen = []
    real = tr.mpc.solve

    def spy(x, window, d):
        seen.append((np.array(x), np.array(window), None if d is None else np.array(d)))
        return real(x, window, d)

    monkeypatch.setattr(tr.mpc, "solve", spy)
    return tr, ref, seen


@pytest.mark.parametrize(
    ("model", "offset_free", "disturbance"),
    [
        ("paper", False, "drift"),
        ("paper", True, "drift"),
        ("paper", True, "observed"),
        ("lag", False, "drift"),
        ("lag", True, "drift"),
    ],
)
def test_tracker_feeds_the_documented_state_reference_and_disturbance(
    monkeypatch, model, offset_free, disturbance
):
    tr, ref, seen = _tracker(
        monkeypatch, model=model, offset_free=offset_free, disturbance=disturbance
    )
    out1 = tr.command(0, EST)
    tr.command(1, EST)
    x, window, d = seen[1]
    v_prev = out1.v_cmd_ne_mps
    g = 0.3 / 2.3
    if model == "paper":
        assert x == pytest.approx(np.concatenate([EST.p_ne_m, v_prev]))
        assert window == pytest.approx(ref.window(1, 5))
        want = None
        if offset_free:
            want = EST.drift_ne_mps if disturbance == "drift" else EST.v_ne_mps - v_prev
    else:
        assert x == pytest.approx(np.concatenate([EST.p_ne_m, EST.v_ne_mps, v_prev]))
        assert window == pytest.approx(ref.ground_window(1, 5))
        want = EST.drift_ne_mps / g + v_prev if offset_free else None  # the EKF's wind
    if want is None:
        assert d is None
    else:
        assert d == pytest.approx(want)
    assert tr.mpc.steps == tr.mpc.osqp_solves == 2  # every MPC step an OSQP solve
    assert tr.mpc.fallbacks == 0


def test_the_tracker_counts_a_braking_step_as_a_fallback_without_osqp(monkeypatch):
    tr, _, _ = _tracker(monkeypatch, model="paper", offset_free=False)
    tr.command(0, EST)
    lost = StateEstimate(
        t_s=1.1,
        p_ne_m=np.array([np.nan, 0.0]),
        v_ne_mps=EST.v_ne_mps,
        drift_ne_mps=EST.drift_ne_mps,
        down_m=-100.0,
    )
    out = tr.command(1, lost)
    assert out.status == "non_finite_input (fallback)"
    assert (tr.mpc.steps, tr.mpc.osqp_solves, tr.mpc.fallbacks) == (2, 1, 1)


def test_mpc_config_for_reads_the_model_and_the_vehicle(monkeypatch):
    m = load_mission("missions/paper.toml", ["control.model=lag", "vehicle.drag_per_s=0.4"])
    cfg = mpc_config_for(m, deterministic=True)
    assert cfg.model == "lag" and cfg.drag_per_s == 0.4 and cfg.time_limit_s == 0.0
    assert cfg.velocity_gain_per_s == m.vehicle.velocity_gain_per_s
    # the MPC flies the planner's bound (issue 10); without one (inf), the vehicle's
    assert cfg.accel_max_mps2 == m.planner.accel_max_mps2 == 9.0
    assert cfg.demand_max_mps2 == pytest.approx(1.5 * m.planner.accel_max_mps2)
    m_inf = load_mission("missions/paper.toml", ["planner.accel_max_mps2=inf"])
    assert mpc_config_for(m_inf).accel_max_mps2 == m_inf.vehicle.accel_max_mps2 == 8.0
    assert cfg.disturbance == "drift"
    m2 = load_mission("missions/paper.toml", ["control.disturbance=observed"])
    assert mpc_config_for(m2).disturbance == "observed"


def test_after_a_held_or_clipped_command_the_tracker_restarts_from_the_estimated_velocity(
    monkeypatch,
):
    tr, _, seen = _tracker(monkeypatch, model="paper", offset_free=False)
    out = tr.command(0, EST)
    tr.sent(np.r_[out.v_cmd_ne_mps, 0.0])  # sent as computed: the history holds
    tr.command(1, EST)
    assert seen[1][0][2:] == pytest.approx(out.v_cmd_ne_mps)
    tr.sent(np.zeros(3))  # the loop held at zero instead
    tr.command(2, EST)
    assert seen[2][0][2:] == pytest.approx(EST.v_ne_mps)
