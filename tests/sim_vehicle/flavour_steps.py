"""tools/wind_steps.py's step sequence flown in-process on a `Simulation` with the ArduCopter
flavour's parameters: the same plan, the same rows and the same summary as the tool's MAVLink
runs, without sockets (the tool compares sim-vehicle over MAVLink with ArduCopter SITL)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

from wind_steps import step_plan, summarise  # noqa: E402

from sim_vehicle.modes import Mode  # noqa: E402
from sim_vehicle.params import ParamStore  # noqa: E402
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint  # noqa: E402
from sim_vehicle.simulation import Simulation  # noqa: E402

SITL_TABLE = ROOT / "tests" / "data" / "vehicle" / "arducopter_sitl_wind_steps.csv"
VEL_MASK = 3527

__all__ = ["SITL_TABLE", "flavour_params", "fly_steps", "step_plan", "summarise"]


def flavour_params() -> dict[str, float]:
    """The child vehicle's parameters for missions/arducopter.toml (the ArduCopter flavour)."""
    from groundstation.mission import load_mission
    from groundstation.vehicle_child import vehicle_params

    m = load_mission(ROOT / "missions" / "arducopter.toml")
    return {k: float(v) for k, _, v in (p.partition("=") for p in vehicle_params(m))}


def fly_steps(params: dict[str, float], plan, alt_m: float = 70.0) -> list[list]:
    """Take off to alt_m in GUIDED, then fly the plan (wind set between steps as a PARAM_SET
    would), a velocity setpoint every 0.1 s; rows every 0.1 s as the tool records them."""
    sim = Simulation(ParamStore(params), seed=1)
    ap = sim.autopilot
    ap.gcs_heartbeat(0.0)
    ap.set_mode(int(Mode.GUIDED), sim.t_s, sim.state)
    ap.arm(True, False, sim.t_s, sim.state)
    ap.takeoff(alt_m, sim.t_s, sim.state)
    k = 0
    while -sim.state.p_ned_m[2] < alt_m - 0.5:
        if k % 100 == 0:
            ap.gcs_heartbeat(sim.t_s)
        sim.tick()
        k += 1
    rows: list[list] = []
    for spd, frm, rel, s, phase, dur, un, ue in plan:
        sim.params.set("SIM_WIND_DIR", frm)
        sim.params.set("SIM_WIND_SPD", spd)
        for _ in range(int(round(dur * 100))):
            if k % 10 == 0:
                ap.gcs_heartbeat(sim.t_s)
                req = SetpointRequest(frame=1, type_mask=VEL_MASK, vx_mps=un, vy_mps=ue)
                st = sim.state
                ap.setpoint(
                    decode_setpoint(req, p_ned_m=st.p_ned_m, yaw_rad=st.yaw_rad), sim.t_s, st
                )
            sim.tick()
            k += 1
            if k % 10 == 0:
                v = sim.state.v_ned_mps
                rows.append([round(sim.t_s, 3), spd, frm, rel, s, phase, un, ue, v[0], v[1]])
    return rows


def relative_error(a: float, b: float) -> float:
    return abs(a - b) / abs(b) if b else math.inf
