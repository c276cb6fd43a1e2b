"""Golden traces of the simulated vehicle: scripted in-process flights and their recordings.

Each flight drives a `Simulation` through its autopilot's public calls (mode changes, arming,
take-offs, every kind of GUIDED setpoint, heartbeats and their loss, parameter changes) and
records, every STRIDE ticks, the true state, the wind, the autopilot's mode and target; and at
every tick, each GPS fix, each STATUSTEXT and each call's answer. The recordings live in
tests/data/vehicle/<flight>.npz; tests/sim_vehicle/test_vehicle_golden.py flies the same scripts
and compares (floats to RTOL/ATOL, everything discrete exactly).

Regenerate (only when the vehicle's behaviour is meant to change), from the repository root:

    python tests/sim_vehicle/vehicle_golden.py --write

Without --write it compares and prints each flight's largest deviation.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sim_vehicle.bench import PAPER_PARAMS, paper_setpoint
from sim_vehicle.dynamics import VehicleState
from sim_vehicle.modes import Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint
from sim_vehicle.simulation import Simulation

DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "vehicle"
STRIDE = 10  # state rows every 10 ticks (10 Hz, the rate the MAVLink server reads the state)
RTOL, ATOL = 1e-9, 1e-9  # relative, and absolute in m, m/s, rad (for values near zero)

COLUMNS = (
    "t_s",
    "p_n_m",
    "p_e_m",
    "p_d_m",
    "v_n_mps",
    "v_e_mps",
    "v_d_mps",
    "yaw_rad",
    "landed",
    "int_n_m",
    "int_e_m",
    "int_d_m",
    "a_cmd_n_mps2",
    "a_cmd_e_mps2",
    "a_cmd_d_mps2",
    "yaw_rate_radps",
    "roll_rad",
    "pitch_rad",
    "wind_n_mps",
    "wind_e_mps",
    "wind_d_mps",
    "mode",
    "armed",
    "failsafe_gcs",
    "guided_sub",
    "landed_state",
    "target_mask",
    "target_p_n_m",
    "target_p_e_m",
    "target_p_d_m",
    "target_v_n_mps",
    "target_v_e_mps",
    "target_v_d_mps",
    "target_yaw_rad",
    "target_yaw_rate_radps",
)
DISCRETE = ("landed", "mode", "armed", "failsafe_gcs", "guided_sub", "landed_state", "target_mask")
FIX_COLUMNS = ("tick", "t_sample_s", "t_available_s", *COLUMNS[1:7], "fix_type", "num_sats")
SUBS = ("idle", "takeoff", "velocity", "position", "posvel")

VEL, VEL_YAW, VEL_YAW_RATE, POS, POSVEL = 3527, 2503, 1479, 0xDF8, 0xDC0


class Flight:
    """One vehicle under a script; what it does is recorded as it flies."""

    def __init__(self, params: dict, *, seed: int, yaw_rad: float = 0.0) -> None:
        self.sim = Simulation(ParamStore(params), seed=seed, yaw_rad=yaw_rad)
        self.rows: list[list[float]] = []
        self.fixes: list[list[float]] = []
        self.events: list[tuple[int, str]] = []

    def _event(self, text: str) -> None:
        self.events.append((self.sim.tick_count, text))

    def call(self, name: str, *args) -> None:
        """autopilot.NAME(*args, t_s, state), its answer recorded."""
        sim = self.sim
        answer = getattr(sim.autopilot, name)(*args, sim.t_s, sim.state)
        self._event(f"{name}{args!r} -> {answer!r}")

    def heartbeat(self) -> None:
        self.sim.autopilot.gcs_heartbeat(self.sim.t_s)

    def setpoint(self, req: SetpointRequest) -> None:
        sim, st = self.sim, self.sim.state
        sp = decode_setpoint(req, p_ned_m=st.p_ned_m, yaw_rad=st.yaw_rad)
        answer = sim.autopilot.setpoint(sp, sim.t_s, st)
        self._event(f"setpoint {sp.kind.name} {sp.reason} -> {answer}")

    def set_param(self, name: str, value: float) -> None:
        self.sim.params.set(name, value)
        self._event(f"param {name}={value!r}")

    def teleport(self, state: VehicleState) -> None:
        self.sim.state = state
        self._event("teleport")

    def tick(self) -> None:
        sim = self.sim
        sim.tick()
        k = sim.tick_count
        for f in sim.new_fixes:
            self.fixes.append(
                [
                    k,
                    f.t_sample_s,
                    f.t_available_s,
                    *np.asarray(f.p_ned_m, float),
                    *np.asarray(f.v_ned_mps, float),
                    f.fix_type,
                    f.num_sats,
                ]
            )
        for t in sim.autopilot.drain_texts():
            self._event(f"text {t.severity} {t.text}")
        if k % STRIDE == 0:
            self.rows.append(self._row())

    def _row(self) -> list[float]:
        sim, ap, st = self.sim, self.sim.autopilot, self.sim.state
        te = ap.target_echo(st)
        if te is None:
            target = [-1.0] + [0.0] * 8
        else:
            target = [
                te.type_mask,
                *np.asarray(te.p_ned_m, float),
                *np.asarray(te.v_ned_mps, float),
                te.yaw_rad,
                te.yaw_rate_radps,
            ]
        roll, pitch, _ = st.attitude_rad()
        return [
            sim.t_s,
            *np.asarray(st.p_ned_m, float),
            *np.asarray(st.v_ned_mps, float),
            st.yaw_rad,
            float(st.landed),
            *np.asarray(st.v_err_int_ned_m, float),
            *np.asarray(st.a_cmd_ned_mps2, float),
            st.yaw_rate_radps,
            roll,
            pitch,
            *np.asarray(sim.wind_ned_mps, float),
            float(int(ap.mode)),
            float(ap.armed),
            float(ap.failsafe_gcs),
            float(SUBS.index(ap.guided_sub.value)),
            float(ap.landed_state(st)),
            *target,
        ]

    def recording(self) -> dict[str, np.ndarray]:
        return {
            "columns": np.array(COLUMNS),
            "rows": np.array(self.rows, dtype=float).reshape(-1, len(COLUMNS)),
            "fix_columns": np.array(FIX_COLUMNS),
            "fixes": np.array(self.fixes, dtype=float).reshape(-1, len(FIX_COLUMNS)),
            "event_ticks": np.array([k for k, _ in self.events], dtype=np.int64),
            "event_texts": np.array([t for _, t in self.events], dtype=str),
        }


def _vel(vx: float, vy: float, vz: float = 0.0, *, mask: int = VEL, frame: int = 1, **kw):
    return SetpointRequest(frame=frame, type_mask=mask, vx_mps=vx, vy_mps=vy, vz_mps=vz, **kw)


def paper(**params: float) -> Flight:
    """The vehicle's part of `groundstation fly missions/paper.toml`: its parameters (and any
    given here), take-off to 100 m, a 60 s velocity mission at 10 Hz up to 30 m/s in steady wind
    and Dryden turbulence, LAND to disarm."""
    f = Flight({**PAPER_PARAMS, **params}, seed=1)
    for k in range(14_300):
        if k % 10 == 0:
            f.heartbeat()
        if k == 300:
            f.call("set_mode", int(Mode.GUIDED))
        elif k == 400:
            f.call("arm", True, False)
        elif k == 500:
            f.call("takeoff", 100.0)
        elif (req := paper_setpoint(k, float(f.sim.state.p_ned_m[2]))) is not None:
            f.setpoint(req)
        elif k == 9000:
            f.call("land")
        f.tick()
    return f


def guided() -> Flight:
    """GUIDED: take-off, then every setpoint kind (velocity with and without yaw / yaw rate, body
    and offset frames, position, position+velocity, invalid and ignored ones), the setpoint
    timeout, ArduCopter's command shaping, the I gain with a saturating tilt limit; gusty,
    turbulent wind; a 10 Hz GPS with lag and dropouts; LAND to disarm."""
    f = Flight(
        {
            "SIM_WIND_SPD": 4.0,
            "SIM_WIND_DIR": 45.0,
            "SIM_WIND_TURB": 0.8,
            "SIM_GUST_RATE": 0.2,
            "SIM_GUST_AMP": 3.0,
            "SIM_GUST_DUR": 1.5,
            "SIM_GPS1_HZ": 10,
            "SIM_GPS1_LAG_MS": 150,
            "SIM_GPS1_DROP_P": 0.05,
            "FS_GCS_ENABLE": 0,
        },
        seed=7,
        yaw_rad=0.3,
    )
    nan = math.nan
    script: dict[int, Callable[[], None]] = {
        100: lambda: f.call("set_mode", int(Mode.GUIDED)),
        150: lambda: f.call("arm", True, False),
        200: lambda: f.call("takeoff", 15.0),
        4200: lambda: f.setpoint(SetpointRequest(frame=1, type_mask=POS, x_m=20, y_m=10, z_m=-20)),
        5000: lambda: f.setpoint(SetpointRequest(frame=7, type_mask=POS, x_m=-10, y_m=5, z_m=0)),
        5600: lambda: f.setpoint(
            SetpointRequest(frame=9, type_mask=POS & ~(1 << 10), x_m=5, y_m=0, z_m=-1, yaw_rad=0.5)
        ),
        7100: lambda: f.setpoint(SetpointRequest(frame=1, type_mask=POS, x_m=nan, z_m=-10)),
        7200: lambda: f.setpoint(SetpointRequest(frame=6, type_mask=VEL, vx_mps=1.0)),
        7300: lambda: f.setpoint(SetpointRequest(frame=1, type_mask=0b1110_0011_1111)),  # force
        7400: lambda: f.setpoint(SetpointRequest(frame=1, type_mask=0b1100_0011_1111)),
        7450: lambda: f.setpoint(_vel(1.0e4, 0.0)),  # absurd: hold
        7500: lambda: f.set_param("SIM_GUID_SHAPE", 1),
        8500: lambda: (f.set_param("PSC_VELXY_I", 1.0), f.set_param("ANGLE_MAX", 1000)),
        9600: lambda: f.call("land"),
        9700: lambda: f.call("arm", False, False),  # refused: flying
    }
    for k in range(13_500):
        if k in script:
            script[k]()
        elif k % 10 == 0:
            if 1500 <= k < 2500:
                f.setpoint(_vel(4.0, -2.0))
            elif 2500 <= k < 3000:
                f.setpoint(_vel(2.0, 2.0, -0.5, mask=VEL_YAW, yaw_rad=1.0))
            elif 3000 <= k < 3500:
                f.setpoint(_vel(3.0, 0.0, 0.3, mask=VEL_YAW_RATE, frame=8, yaw_rate_radps=0.5))
            elif 6200 <= k < 7000:
                x = 0.02 * (k - 6200)
                f.setpoint(
                    SetpointRequest(
                        frame=1,
                        type_mask=POSVEL,
                        x_m=x,
                        y_m=-5.0,
                        z_m=-18.0,
                        vx_mps=2.0,
                        vy_mps=0.0,
                        vz_mps=0.0,
                    )
                )
            elif 7500 <= k < 8500:
                f.setpoint(_vel(6.0 if (k // 200) % 2 else -6.0, 3.0))
            elif 8500 <= k < 9500:
                f.setpoint(_vel(15.0, 5.0))
        f.tick()
    return f


def modes_failsafes() -> Flight:
    """Modes and failsafes: arming refused and auto-disarm, LOITER, BRAKE, STABILIZE, an unknown
    mode, RTL (climb, return, land, disarm); the GCS failsafe's RTL, its clearing, its LAND
    (FS_GCS_ENABLE 5) and its disarm on the ground; steady wind changing with a lag, a GPS
    outage and a rate change mid-flight."""
    f = Flight(
        {
            "FS_GCS_ENABLE": 1,
            "RTL_ALT_M": 15.0,
            "SIM_WIND_SPD": 2.0,
            "SIM_WIND_DIR": 200.0,
            "SIM_WIND_TC": 2.0,
            "SIM_GPS1_OUT_T": 30.0,
            "SIM_GPS1_OUT_S": 3.0,
            "WPNAV_SPEED": 500.0,
            "DISARM_DELAY": 2,
        },
        seed=3,
    )
    gaps = [(10_500, 13_000), (20_000, 24_000), (25_500, 27_000)]
    script: dict[int, Callable[[], None]] = {
        50: lambda: f.call("arm", True, False),  # STABILIZE, on the ground: auto-disarm after 2 s
        400: lambda: f.call("set_mode", int(Mode.RTL)),
        420: lambda: f.call("arm", True, False),  # refused: RTL is not armable
        450: lambda: f.call("takeoff", 5.0),  # refused: not GUIDED
        500: lambda: f.call("set_mode", int(Mode.GUIDED)),
        520: lambda: f.call("arm", True, False),
        550: lambda: f.call("takeoff", 10.0),
        1800: lambda: f.call("set_mode", int(Mode.LOITER)),
        2500: lambda: f.call("set_mode", int(Mode.BRAKE)),
        2800: lambda: f.set_param("SIM_WIND_SPD", 6.0),
        3000: lambda: f.call("set_mode", int(Mode.STABILIZE)),
        3500: lambda: f.call("set_mode", 3),  # unknown: DENIED
        3600: lambda: f.call("set_mode", int(Mode.RTL)),
        8500: lambda: f.call("set_mode", int(Mode.GUIDED)),
        8520: lambda: f.call("arm", True, False),
        8550: lambda: f.call("takeoff", 20.0),
        10_000: lambda: f.set_param("SIM_GPS1_HZ", 8),
        16_000: lambda: f.set_param("FS_GCS_ENABLE", 5),
        16_100: lambda: f.call("set_mode", int(Mode.GUIDED)),
        16_120: lambda: f.call("arm", True, False),
        16_150: lambda: f.call("takeoff", 12.0),
        24_900: lambda: f.set_param("DISARM_DELAY", 0),
        25_000: lambda: f.call("arm", True, True),  # forced, on the ground: failsafe disarms it
    }
    for k in range(28_000):
        if k % 100 == 0 and not any(a <= k < b for a, b in gaps):
            f.heartbeat()
        if k in script:
            script[k]()
        elif k % 10 == 0 and (1500 <= k < 1800 or 9500 <= k < 10_500):
            f.setpoint(_vel(5.0, 1.0))
        f.tick()
    return f


ARDUCOPTER_FLAVOUR = {  # the physics groundstation/vehicle_child.py gives vehicle.flavour "arducopter"
    "SIM_GUID_SHAPE": 1,
    "PSC_JERK_XY": 5.0,
    "WPNAV_ACCEL": 500.0,
    "PSC_VELXY_P": 2.0,
    "PSC_VELXY_I": 1.0,
    "ANGLE_MAX": 3000,
    "SIM_DRAG_COEF": 0.264,
    "SIM_DRAG_QUAD": 0.0276,
    "SIM_WIND_T": 0,
    "SIM_PSC_AC": 1,
    "WP_YAW_BEHAVIOR": 2,
    "SIM_VEL_MAX": 50.0,
    "WPNAV_SPEED_UP": 250.0,
    "WPNAV_SPEED_DN": 150.0,
    "SIM_GPS1_STAMP": 1,
}


def arducopter_wind() -> Flight:
    """The ArduCopter flavour in the wind: take-off to 30 m (below SIM_WIND_T_ALT: the square-law
    profile), wind set in flight (4 m/s from 120 deg, then 8 m/s from 0 deg with turbulence), 20
    m/s steps into, across and with it (the tilt limit, the frame drag, the position target held
    at the limit, the yaw along the travel), a climb, a velocity with a yaw, LAND."""
    f = Flight(ARDUCOPTER_FLAVOUR, seed=5, yaw_rad=-0.1)
    script: dict[int, Callable[[], None]] = {
        100: lambda: f.call("set_mode", int(Mode.GUIDED)),
        150: lambda: f.call("arm", True, False),
        200: lambda: f.call("takeoff", 30.0),
        1600: lambda: (f.set_param("SIM_WIND_DIR", 120.0), f.set_param("SIM_WIND_SPD", 4.0)),
        4400: lambda: (
            f.set_param("SIM_WIND_DIR", 0.0),
            f.set_param("SIM_WIND_SPD", 8.0),
            f.set_param("SIM_WIND_TURB", 1.0),
        ),
        8300: lambda: f.call("land"),
    }
    legs = (  # (first tick, last tick, north, east, down) at 10 Hz
        (1800, 2600, -10.0, 17.3, 0.0),  # into 4 m/s from 120 deg
        (2600, 3400, 10.0, -17.3, 0.0),  # with it
        (3400, 4200, 17.3, 10.0, -1.0),  # across it, climbing
        (4600, 5600, 20.0, 0.0, 0.0),  # into 8 m/s from 0 deg
        (5600, 6600, 0.0, 20.0, 0.0),  # across
        (6600, 7600, -20.0, 0.0, 0.0),  # with
    )
    for k in range(10_500):
        if k % 10 == 0:
            f.heartbeat()
        if k in script:
            script[k]()
        elif k % 10 == 0:
            for k0, k1, vn, ve, vd in legs:
                if k0 <= k < k1:
                    f.setpoint(_vel(vn, ve, vd))
            if 7600 <= k < 8200:
                f.setpoint(_vel(3.0, 3.0, mask=VEL_YAW, yaw_rad=2.0))
        f.tick()
    return f


PARAM_CHOICES = {
    "SIM_GUID_SHAPE": (0, 0, 1),
    "PSC_VELXY_I": (0.0, 1.0),
    "PSC_JERK_XY": (5.0, 20.0),
    "WPNAV_ACCEL": (250.0, 500.0, 900.0),
    "ANGLE_MAX": (3000, 4500, 1000),
    "SIM_WIND_SPD": (0.0, 3.0, 8.0),
    "SIM_WIND_DIR": (0.0, 270.0, 135.0),
    "SIM_WIND_TURB": (0.0, 0.5, 2.0),
    "SIM_WIND_TC": (0.0, 0.0, 2.0),
    "SIM_GUST_RATE": (0.0, 0.0, 0.5),
    "SIM_GUST_AMP": (3.0,),
    "SIM_GPS1_DROP_P": (0.0, 0.0, 0.2),
    "SIM_GPS1_HZ": (5, 10),
    "SIM_GPS1_LAG_MS": (100, 0, 250),
    "SIM_GPS1_OUT_T": (0.0, 12.0),
    "SIM_GPS1_OUT_S": (0.0, 3.0),
    "FS_GCS_ENABLE": (0, 1, 5),
    "RTL_ALT_M": (0.0, 15.0, 40.0),
    "WPNAV_SPEED": (1000.0, 300.0),
    "LAND_SPEED_HIGH": (0.0, 250.0),
    "DISARM_DELAY": (10, 0, 2),
    "SIM_VEL_MAX": (40.0, 12.0),
    "SIM_DRAG_COEF": (0.3, 0.0),
}
MID_FLIGHT = {
    "SIM_WIND_SPD": (1.0, 6.0),
    "WPNAV_ACCEL": (300.0, 800.0),
    "SIM_GPS1_HZ": (5, 8),
    "SIM_WIND_DIR": (90.0, 300.0),
    "SIM_GUID_SHAPE": (0, 1),
    "PSC_VELXY_P": (1.5, 2.5),
    "SIM_WIND_TURB": (0.0, 1.0),
    "GUID_TIMEOUT": (0.5, 3.0),
}
MASKS = (VEL, VEL_YAW, VEL_YAW_RATE, POS, POSVEL, 0xFFF, 0xC3F)
MODES = (Mode.GUIDED, Mode.LOITER, Mode.LAND, Mode.RTL, Mode.BRAKE, Mode.STABILIZE, 3)


def _pick(rng, xs):
    return xs[int(rng.integers(len(xs)))]


def _request(rng) -> SetpointRequest:
    big = rng.random() < 0.1
    return SetpointRequest(
        frame=_pick(rng, (1, 1, 1, 7, 8, 9, 6)),
        type_mask=_pick(rng, MASKS),
        x_m=float(rng.normal() * 30),
        y_m=float(rng.normal() * 30),
        z_m=float(-abs(rng.normal() * 20) - 2),
        vx_mps=float(rng.normal() * (40 if big else 6)),
        vy_mps=float(rng.normal() * (40 if big else 6)),
        vz_mps=float(rng.normal() * 2),
        yaw_rad=float(rng.uniform(-3, 3)),
        yaw_rate_radps=float(rng.normal()),
    )


def random_flight(seed: int, ticks: int = 4000) -> Flight:
    """Random parameters, random calls at random ticks (modes, arming, forced disarming, take-offs,
    setpoints of every mask and frame, heartbeat gaps, parameter changes, teleports)."""
    rng = np.random.default_rng(seed)
    params = {k: _pick(rng, v) for k, v in PARAM_CHOICES.items()}
    f = Flight(params, seed=int(rng.integers(1000)), yaw_rad=float(rng.uniform(-3, 3)))
    hb_gap = 0
    for k in range(ticks):
        if k % 100 == 0 and hb_gap <= 0:
            f.heartbeat()
        hb_gap -= 1
        r = rng.random()
        if k == 20:
            f.call("set_mode", int(Mode.GUIDED))
        elif k == 30 or (r < 0.004 and k > 30):
            f.call("arm", True, bool(rng.random() < 0.3))
        elif k == 40 or r < 0.008:
            f.call("takeoff", float(rng.uniform(3, 40)))
        elif r < 0.012:
            f.call("set_mode", int(_pick(rng, MODES)))
        elif r < 0.014:
            f.call("land")
        elif r < 0.016:
            f.call("arm", False, bool(rng.random() < 0.5))
        elif r < 0.018:
            hb_gap = int(rng.integers(300, 900))  # long enough for the GCS failsafe (5 s)
        elif r < 0.020:
            name = _pick(rng, sorted(MID_FLIGHT))
            f.set_param(name, _pick(rng, MID_FLIGHT[name]))
        elif r < 0.021:
            f.teleport(
                VehicleState(
                    p_ned_m=(*(rng.normal(size=2) * 10).tolist(), -abs(rng.normal() * 10) - 1),
                    v_ned_mps=tuple(rng.normal(size=3).tolist()),
                    yaw_rad=float(rng.uniform(-3, 3)),
                    landed=False,
                    v_err_int_ned_m=(*rng.normal(size=2).tolist(), 0.0),
                    a_cmd_ned_mps2=tuple(rng.normal(size=3).tolist()),
                )
            )
        elif k % 10 == 0 and r < 0.5:
            f.setpoint(_request(rng))
        f.tick()
    return f


FLIGHTS: dict[str, Callable[[], Flight]] = {
    "paper": paper,
    "guided": guided,
    "modes_failsafes": modes_failsafes,
    "arducopter_wind": arducopter_wind,
    **{f"random_{s}": (lambda s=s: random_flight(s)) for s in (0, 3, 11, 14)},
}


def path_of(name: str) -> Path:
    return DATA_DIR / f"{name}.npz"


def load(name: str) -> dict[str, np.ndarray]:
    with np.load(path_of(name), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def compare(want: dict[str, np.ndarray], got: dict[str, np.ndarray]) -> tuple[list[str], float]:
    """(what differs, the largest float deviation |got - want| / (ATOL + RTOL |want|) x RTOL)."""
    problems = []
    for key in ("columns", "fix_columns", "event_ticks", "event_texts"):
        if want[key].shape != got[key].shape or not np.array_equal(want[key], got[key]):
            problems.append(f"{key} differ")
    worst = 0.0
    for key in ("rows", "fixes"):
        a, b = want[key], got[key]
        if a.shape != b.shape:
            problems.append(f"{key}: shape {b.shape}, recorded {a.shape}")
            continue
        names = list(want["columns"] if key == "rows" else want["fix_columns"])
        for j, name in enumerate(names):
            if name in DISCRETE or name in ("tick", "fix_type", "num_sats"):
                if not np.array_equal(a[:, j], b[:, j]):
                    i = int(np.flatnonzero(a[:, j] != b[:, j])[0])
                    problems.append(f"{key}.{name} row {i}: {b[i, j]!r}, recorded {a[i, j]!r}")
                continue
            dev = np.abs(b[:, j] - a[:, j]) / (ATOL + RTOL * np.abs(a[:, j]))
            if dev.size and not np.all(dev <= 1.0):
                i = int(np.argmax(~(dev <= 1.0)))
                problems.append(f"{key}.{name} row {i}: {b[i, j]!r}, recorded {a[i, j]!r}")
            elif dev.size:
                worst = max(worst, float(dev.max()) * RTOL)
    return problems, worst


def main(argv: list[str]) -> int:
    write = "--write" in argv
    names = [a for a in argv if not a.startswith("--")] or list(FLIGHTS)
    status = 0
    for name in names:
        rec = FLIGHTS[name]().recording()
        if write:
            DATA_DIR.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(path_of(name), **rec)
            print(
                f"{name}: wrote {path_of(name)} ({len(rec['rows'])} rows, "
                f"{len(rec['fixes'])} fixes, {len(rec['event_ticks'])} events)"
            )
            continue
        problems, worst = compare(load(name), rec)
        print(
            f"{name}: {'OK' if not problems else 'DIFFERS'}, largest deviation {worst:.3g} "
            f"(relative, ATOL {ATOL:g} for values near 0)"
        )
        for p in problems[:10]:
            print(f"  {p}")
        status |= bool(problems)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
