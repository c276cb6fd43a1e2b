"""The physics tick on floats (helper vtick, issue 14) against the array code it replaced,
digit for digit: tests/sim_vehicle/vtick_reference.py is sim_vehicle's autopilot, wind, GPS,
shaper and Simulation at main fa5ad4f, verbatim. Two vehicles, one of each, get the same inputs
(mode changes, arming, take-offs, every kind of GUIDED setpoint, heartbeats and their loss,
parameter changes, teleports) and must give the same state, wind, fixes, target, landed state,
mode, texts and answers at every tick, compared by repr (so -0.0 and 0.0 differ)."""

from __future__ import annotations

import numpy as np
import pytest
import vtick_reference as ref

from sim_vehicle.autopilot import Autopilot
from sim_vehicle.bench import PAPER_PARAMS, paper_setpoint
from sim_vehicle.dynamics import VehicleState
from sim_vehicle.modes import Mode
from sim_vehicle.params import ParamStore
from sim_vehicle.setpoint import SetpointRequest, decode_setpoint
from sim_vehicle.shaping import shape_horizontal, shape_horizontal_floats
from sim_vehicle.simulation import Simulation

MASKS = (3527, 2503, 1479, 0xDF8, 0xDC0, 0xFFF, 0xC3F)  # vel, +yaw, +yaw rate, pos, pos+vel, ...
MODES = (Mode.GUIDED, Mode.LOITER, Mode.LAND, Mode.RTL, Mode.BRAKE, Mode.STABILIZE, 3)


def _vec(x) -> tuple:
    return tuple(np.asarray(x, dtype=float).tolist())


def _fix(f) -> tuple | None:
    if f is None:
        return None
    return (f.t_sample_s, f.t_available_s, _vec(f.p_ned_m), _vec(f.v_ned_mps), f.fix_type,
            f.num_sats, f.pos_sigma_h_m, f.pos_sigma_v_m, f.vel_sigma_h_mps)  # fmt: skip


def _state(s: VehicleState) -> tuple:
    for name in ("p_ned_m", "v_ned_mps", "v_err_int_ned_m", "a_cmd_ned_mps2"):
        a = getattr(s, name)
        assert a.dtype == np.float64 and a.shape == (3,) and not a.flags.writeable, name
    return (_vec(s.p_ned_m), _vec(s.v_ned_mps), s.yaw_rad, s.landed, _vec(s.v_err_int_ned_m),
            _vec(s.a_cmd_ned_mps2), s.yaw_rate_radps, s.attitude_rad())  # fmt: skip


def snapshot(sim) -> str:
    """Everything the MAVLink server reads from a Simulation, as one exact string."""
    ap, s = sim.autopilot, sim.state
    te = ap.target_echo(s)
    if te is not None:
        te = (te.type_mask, _vec(te.p_ned_m), _vec(te.v_ned_mps), te.yaw_rad, te.yaw_rate_radps)
    return repr((sim.t_us, sim.t_s, _state(s), _vec(sim.wind_ned_mps),
                 [_fix(f) for f in sim.new_fixes], _fix(sim.latest_fix), te,
                 ap.landed_state(s), int(ap.mode), ap.armed, ap.failsafe_gcs,
                 ap.guided_sub.value, [(t.severity, t.text) for t in ap.drain_texts()]))  # fmt: skip


PARAM_CHOICES = {
    "SIM_GUID_SHAPE": (0, 0, 1),
    "PSC_VELXY_I": (0.0, 1.0),
    "PSC_JERK_XY": (5.0, 20.0),
    "WPNAV_ACCEL": (250.0, 500.0, 900.0),
    "ANGLE_MAX": (3000, 4500, 1000),  # 1000: the tilt limit saturates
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
MID_FLIGHT = {"SIM_WIND_SPD": (1.0, 6.0), "WPNAV_ACCEL": (300.0, 800.0), "SIM_GPS1_HZ": (5, 8),
              "SIM_WIND_DIR": (90.0, 300.0), "SIM_GUID_SHAPE": (0, 1), "PSC_VELXY_P": (1.5, 2.5),
              "SIM_WIND_TURB": (0.0, 1.0), "GUID_TIMEOUT": (0.5, 3.0)}  # fmt: skip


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


class Pair:
    """The vehicle under test and the reference, driven together; every answer compared."""

    def __init__(self, params: dict, seed: int, yaw_rad: float) -> None:
        self.new = Simulation(ParamStore(params), seed=seed, yaw_rad=yaw_rad)
        self.ref = ref.Simulation(ParamStore(params), seed=seed, yaw_rad=yaw_rad)
        self.seen: set = set()

    def both(self, fn) -> None:
        a, b = fn(self.new), fn(self.ref)
        assert a == b, (a, b)

    def call(self, name: str, *args) -> None:
        """autopilot.NAME(*args, t_s, state) on both, the answers compared."""
        self.both(lambda s: getattr(s.autopilot, name)(*args, s.t_s, s.state))

    def tick(self, compare: bool) -> None:
        self.new.tick()
        self.ref.tick()
        if compare:
            a, b = snapshot(self.new), snapshot(self.ref)
            assert a == b, f"tick {self.new.tick_count}:\n{a}\n{b}"
            ap, s = self.ref.autopilot, self.ref.state
            self.seen.add((ap.mode.name, ap.guided_sub.value, s.landed, ap.armed))


def _fly_random(seed: int, ticks: int) -> set:
    rng = np.random.default_rng(seed)
    params = {k: _pick(rng, v) for k, v in PARAM_CHOICES.items()}
    pair = Pair(params, seed=int(rng.integers(1000)), yaw_rad=float(rng.uniform(-3, 3)))
    hb_gap = 0
    for k in range(ticks):
        if k % 100 == 0 and hb_gap <= 0:
            pair.both(lambda s: s.autopilot.gcs_heartbeat(s.t_s))
        hb_gap -= 1
        r = rng.random()
        if k == 20:
            pair.call("set_mode", int(Mode.GUIDED))
        elif k == 30 or (r < 0.004 and k > 30):
            force = bool(rng.random() < 0.3)
            pair.call("arm", True, force)
        elif k == 40 or (r < 0.008):
            alt = float(rng.uniform(3, 40))
            pair.call("takeoff", alt)
        elif r < 0.012:
            mode = int(_pick(rng, MODES))
            pair.call("set_mode", mode)
        elif r < 0.014:
            pair.call("land")
        elif r < 0.016:
            force = bool(rng.random() < 0.5)
            pair.call("arm", False, force)
        elif r < 0.018:
            hb_gap = int(rng.integers(300, 900))  # long enough for the GCS failsafe (5 s)
        elif r < 0.020:
            name = _pick(rng, sorted(MID_FLIGHT))
            value = _pick(rng, MID_FLIGHT[name])
            pair.both(lambda s, name=name, value=value: s.params.set(name, value))
        elif r < 0.021:  # a teleport through the state setter
            st = VehicleState(
                p_ned_m=np.r_[rng.normal(size=2) * 10, -abs(rng.normal() * 10) - 1],
                v_ned_mps=rng.normal(size=3),
                yaw_rad=float(rng.uniform(-3, 3)),
                landed=False,
                v_err_int_ned_m=np.r_[rng.normal(size=2), 0.0],
                a_cmd_ned_mps2=rng.normal(size=3),
            )
            pair.new.state, pair.ref.state = st, st
        elif k % 10 == 0 and r < 0.5:
            req = _request(rng)

            def send(s, req=req):
                sp = decode_setpoint(req, p_ned_m=s.state.p_ned_m, yaw_rad=s.state.yaw_rad)
                return s.autopilot.setpoint(sp, s.t_s, s.state)

            pair.both(send)
        # read the state on most ticks, and sometimes leave it unread for a while (lazily built)
        pair.tick(compare=(k % 7 != 3) or rng.random() < 0.2)
    pair.tick(compare=True)
    return pair.seen


@pytest.mark.parametrize("seed", range(10))
def test_random_flights_are_the_reference_digit_for_digit(seed):
    seen = _fly_random(seed, 4000)
    assert any(s[0] == "GUIDED" and not s[2] for s in seen), seen  # it flew


def test_random_flights_reach_every_mode_and_guided_sub_mode():
    seen = set()
    for seed in range(10, 16):
        seen |= _fly_random(seed, 3000)
    modes = {s[0] for s in seen if s[3] and not s[2]}  # armed, airborne
    subs = {s[1] for s in seen if s[0] == "GUIDED" and not s[2]}
    assert {"GUIDED", "LOITER", "LAND", "RTL"} <= modes, seen
    assert {"takeoff", "velocity", "position", "posvel"} <= subs, seen


def test_a_paper_like_flight_is_the_reference_digit_for_digit():
    """The flight `groundstation fly missions/paper.toml` gives its vehicle: its parameters,
    take-off to 100 m, a 60 s velocity mission at 10 Hz up to 30 m/s, LAND to disarm."""
    pair = Pair(PAPER_PARAMS, seed=1, yaw_rad=0.0)
    phase = []
    for k in range(16000):
        if k % 100 == 0:
            pair.both(lambda s: s.autopilot.gcs_heartbeat(s.t_s))
        if k == 300:
            pair.call("set_mode", int(Mode.GUIDED))
        elif k == 400:
            pair.call("arm", True, False)
        elif k == 500:
            pair.call("takeoff", 100.0)
        elif (req := paper_setpoint(k, float(pair.new.state.p_ned_m[2]))) is not None:

            def send(s, req=req):
                sp = decode_setpoint(req, p_ned_m=s.state.p_ned_m, yaw_rad=s.state.yaw_rad)
                return s.autopilot.setpoint(sp, s.t_s, s.state)

            pair.both(send)
        elif k == 9000:
            pair.call("land")
        pair.tick(compare=True)
        phase.append((pair.ref.autopilot.mode.name, pair.ref.state.landed))
    assert ("GUIDED", False) in phase and ("LAND", False) in phase
    assert phase[-1] == ("LAND", True) and not pair.new.autopilot.armed  # landed and disarmed


def test_autopilot_update_is_the_reference_on_random_states():
    """Autopilot.update (the array API, through update_floats) against the old update."""
    rng = np.random.default_rng(5)
    for trial in range(300):
        params = ParamStore({"FS_GCS_ENABLE": _pick(rng, (0, 1, 5)), "WPNAV_SPEED": 500.0})
        a, b = Autopilot(params), ref.Autopilot(params)
        ground, alt = VehicleState.on_ground(), float(rng.uniform(5, 50))
        for ap in (a, b):
            ap.set_mode(int(Mode.GUIDED), 0.0, ground)
            ap.arm(True, False, 0.0, ground)
            ap.takeoff(alt, 0.0, ground)
        t = 0.0
        for _ in range(60):
            t += float(rng.choice([0.01, 0.1, 3.0]))
            st = VehicleState(
                p_ned_m=rng.normal(size=3) * 40,
                v_ned_mps=rng.normal(size=3) * 5,
                landed=bool(rng.random() < 0.05),
            )
            if rng.random() < 0.1:
                mode = int(_pick(rng, MODES))
                assert a.set_mode(mode, t, st) == b.set_mode(mode, t, st)
            if rng.random() < 0.3:
                sp = decode_setpoint(_request(rng), p_ned_m=st.p_ned_m, yaw_rad=st.yaw_rad)
                assert a.setpoint(sp, t, st) == b.setpoint(sp, t, st)
            if rng.random() < 0.05:
                a.gcs_heartbeat(t)
                b.gcs_heartbeat(t)
            ca, cb = a.update(t, st), b.update(t, st)
            assert repr(_vec(ca.v_cmd_ned_mps)) == repr(_vec(cb.v_cmd_ned_mps)), trial
            assert (ca.yaw_target_rad, ca.yaw_rate_cmd_radps, ca.motors_on) == (
                cb.yaw_target_rad,
                cb.yaw_rate_cmd_radps,
                cb.motors_on,
            )
            assert [(x.severity, x.text) for x in a.drain_texts()] == [
                (x.severity, x.text) for x in b.drain_texts()
            ]


def test_shaper_on_floats_is_the_vector_form():
    rng = np.random.default_rng(2)
    for _ in range(20000):
        vt, at, cmd = (rng.normal(size=2) * rng.choice([0.01, 1.0, 20.0]) for _ in range(3))
        if rng.random() < 0.05:
            cmd = vt.copy()  # no error: the n > 0 branch not taken
        accel, jerk = float(rng.uniform(1, 10)), float(rng.uniform(0.5, 30))
        dt = float(rng.choice([0.01, 0.1]))
        want_v, want_a = ref.shape_horizontal(vt, at, cmd, accel, jerk, dt)
        got = shape_horizontal_floats(*vt.tolist(), *at.tolist(), *cmd.tolist(), accel, jerk, dt)
        assert repr(got) == repr((*want_v.tolist(), *want_a.tolist()))
        got_v, got_a = shape_horizontal(vt, at, cmd, accel, jerk, dt)
        assert repr((got_v.tolist(), got_a.tolist())) == repr((want_v.tolist(), want_a.tolist()))


def test_state_and_wind_are_built_when_read_and_the_same_object_within_a_tick():
    sim = Simulation(ParamStore({"SIM_WIND_TURB": 1.0}), seed=0)
    sim.tick()
    s, w = sim.state, sim.wind_ned_mps
    assert sim.state is s and sim.wind_ned_mps is w
    sim.tick()
    assert sim.state is not s and sim.wind_ned_mps is not w
    new = VehicleState(p_ned_m=np.array([1.0, 2.0, -3.0]), landed=False)
    sim.state = new
    assert sim.state is new
