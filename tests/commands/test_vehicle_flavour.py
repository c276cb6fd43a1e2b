"""vehicle.flavour and estimation.gps_stamp (issue 12): how the child sim-vehicle is started and
what the EKF is told; the paper mission's child and EKF unchanged."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.adapters import ekf_config_for
from groundstation.flight import Pacing
from groundstation.frames import LocalFrame
from groundstation.mission import MissionError, load_mission
from groundstation.vehicle_child import VehicleProcess, vehicle_params

ROOT = Path(__file__).resolve().parents[2]
ARDUCOPTER = load_mission(ROOT / "missions" / "arducopter.toml")
PAPER = load_mission(ROOT / "missions" / "paper.toml")


def _cmd(m) -> list[str]:
    o = m.origin
    frame = LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    return VehicleProcess(
        m, frame, port=14650, pacing=Pacing.LOCKSTEP, speedup=1.0, log_path=Path("/dev/null")
    ).cmd


def test_arducopter_flavour_starts_the_child_like_arducopter():
    cmd = " ".join(_cmd(ARDUCOPTER))
    assert "--streams requested --boot arducopter" in cmd
    params = vehicle_params(ARDUCOPTER)
    for p in (
        "SIM_GUID_SHAPE=1",
        "PSC_JERK_XY=5",
        "PSC_VELXY_I=1",
        "ANGLE_MAX=3000",
        "WPNAV_ACCEL=500",
        "WPNAV_SPEED_UP=250",
        "SIM_GPS1_STAMP=1",
        "SIM_GPS1_NOISE=0.0",
    ):
        assert p in params, (p, params)


def test_the_paper_mission_child_and_ekf_are_unchanged():
    # in lockstep the child streams only what the pre-flight requests (the loop reads nothing
    # else: docs/performance.md), but it boots and shapes as sim_vehicle, not as ArduCopter
    cmd = " ".join(_cmd(PAPER))
    assert "--streams requested" in cmd and "--boot" not in cmd
    assert not [p for p in vehicle_params(PAPER) if p.startswith(("SIM_GPS1_STAMP", "SIM_GUID"))]
    cfg = ekf_config_for(PAPER)
    assert (cfg.gps_stamp_lag_s, cfg.command_delay_s, cfg.accel_noise_density_mps2_rthz) == (
        0,
        0,
        0,
    )
    assert cfg.duplicate_by_value and cfg.drag_per_s == PAPER.vehicle.drag_per_s


def test_arducopter_ekf_gets_the_mpc_model_and_the_gps_lag():
    cfg = ekf_config_for(ARDUCOPTER)
    assert cfg.velocity_gain_per_s == pytest.approx(5.0 / 5.0) and cfg.drag_per_s == 0.0
    assert cfg.gps_stamp_lag_s == 0.1 and cfg.accel_max_mps2 == 5.0
    assert not cfg.duplicate_by_value


@pytest.mark.parametrize("key", ["vehicle.flavour=ardupilot", "estimation.gps_stamp=arrival"])
def test_bad_values_name_the_key(key):
    with pytest.raises(MissionError, match=key.split("=")[0].split(".")[1]):
        load_mission(ROOT / "missions" / "arducopter.toml", [key])
