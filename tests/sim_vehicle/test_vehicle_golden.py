"""The simulated vehicle against its golden traces: the scripted flights of
tests/sim_vehicle/vehicle_golden.py (the paper mission's vehicle part; GUIDED with every setpoint
kind, the setpoint timeout, command shaping and a saturating I gain in gusty turbulence; every
mode and the GCS failsafes; four random flights) flown again and compared with their recordings
in tests/data/vehicle/*.npz: every float to RTOL 1e-9 relative (ATOL 1e-9 for values near 0;
the vehicle as it is matches them exactly), every mode, flag, fix count, STATUSTEXT and command
answer exactly.

Regenerate the recordings (only when the vehicle's behaviour is meant to change), from the
repository root:

    python tests/sim_vehicle/vehicle_golden.py --write
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import vehicle_golden as golden

from sim_vehicle.dynamics import VehicleState
from sim_vehicle.params import ParamStore
from sim_vehicle.simulation import Simulation


@pytest.mark.parametrize("name", list(golden.FLIGHTS))
def test_flight_matches_its_golden_trace(name):
    want = golden.load(name)
    got = golden.FLIGHTS[name]().recording()
    problems, worst = golden.compare(want, got)
    assert not problems, "\n".join(problems[:20])
    assert worst <= golden.RTOL


def test_the_comparison_sees_a_slightly_changed_physics():
    """Teeth: the paper flight with 1 % more drag is not its golden trace."""
    problems, _ = golden.compare(
        golden.load("paper"), golden.paper(SIM_DRAG_COEF=0.303).recording()
    )
    assert any(p.startswith("rows.v_n_mps") for p in problems), problems


def test_golden_flights_cover_the_modes_and_setpoint_kinds():
    rows = np.concatenate([golden.load(n)["rows"] for n in golden.FLIGHTS])
    texts = np.concatenate([golden.load(n)["event_texts"] for n in golden.FLIGHTS])
    col = {c: i for i, c in enumerate(golden.COLUMNS)}
    airborne = rows[rows[:, col["landed"]] == 0.0]
    assert {4, 5, 6, 9, 17, 0} <= set(airborne[:, col["mode"]].astype(int))
    guided = airborne[airborne[:, col["mode"]] == 4]
    assert {1, 2, 3, 4} <= set(guided[:, col["guided_sub"]].astype(int))
    for kind in ("VELOCITY", "POSITION", "POSVEL", "HOLD", "IGNORED"):
        assert any(t.startswith(f"setpoint {kind}") for t in texts), kind
    for text in (
        "GCS Failsafe: RTL",
        "GCS Failsafe: LAND",
        "GCS Failsafe: disarming on ground",
        "GCS Failsafe Cleared",
        "Landed: disarming",
        "Auto-disarm: landed",
    ):
        assert any(text in t for t in texts), text
    assert np.abs(rows[:, col["wind_e_mps"]]).max() > 1.0


def test_state_is_a_named_tuple_of_floats_and_its_setter_checks():
    sim = Simulation(ParamStore({"SIM_WIND_TURB": 1.0}), seed=0)
    sim.tick()
    assert isinstance(sim.state, VehicleState) and type(sim.state.p_ned_m) is tuple
    assert all(type(x) is float for x in (*sim.state.p_ned_m, *sim.wind_ned_mps))
    sim.state = VehicleState(p_ned_m=np.array([1.0, 2.0, -3.0]), landed=False)
    assert sim.state.p_ned_m == (1.0, 2.0, -3.0) and type(sim.state.p_ned_m[0]) is float
    with pytest.raises(ValueError, match="p_ned_m"):
        sim.state = VehicleState(p_ned_m=(0.0, math.nan, 0.0))
