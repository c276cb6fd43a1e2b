"""Mission files (TOML) -> one frozen, validated :class:`Mission`.

A mission file has one table per section; every key carries its unit. Unknown sections and keys,
wrong types and impossible values are rejected with a :class:`MissionError` whose message names the
dotted key, the value and what was expected. ``--set section.key=value`` overrides use the same
names and the same checks.

Frames: the paper's ``[x, y]`` is ``[north, east]`` in metres in a local NED frame whose origin is
the geodetic point ``[origin]``. The vehicle's home is ``scene.start_m`` at ground level.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class MissionError(ValueError):
    """A mission file or override is invalid; the message is meant for the user."""


# --------------------------------------------------------------------------------------------------
# Field declarations: type + check + a human description of what is expected.

_Check = Callable[[Any], bool]


def _spec(
    kind: str, check: _Check | None = None, expect: str = "", default: Any = dataclasses.MISSING
):
    meta = {"kind": kind, "check": check, "expect": expect}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    if isinstance(default, list | tuple):
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def _positive(x: float) -> bool:
    return x > 0 and math.isfinite(x)


def _finite(x: float) -> bool:
    return math.isfinite(x)


def _pos(expect: str = "a finite number > 0", default: Any = dataclasses.MISSING):
    return _spec("float", _positive, expect, default)


def _num(
    expect: str = "a finite number", check: _Check = _finite, default: Any = dataclasses.MISSING
):
    return _spec("float", check, expect, default)


def _one_of(choices: dict[str, str], default: Any = dataclasses.MISSING):
    """A string field that takes one of ``choices`` (each with what it means, or "")."""
    names = tuple(choices)
    expect = ", ".join(f"'{c}' ({d})" if d else f"'{c}'" for c, d in choices.items())
    return _spec("str", lambda s: s in names, "one of " + expect, default)


def _within(expect: str, lo: float, hi: float, default: Any = dataclasses.MISSING):
    """A number in [lo, hi] (NaN is not)."""
    return _spec("float", lambda x: lo <= x <= hi, expect, default)


def _point(default: Any = dataclasses.MISSING):
    return _spec("vec2", None, "[north, east] in metres: a list of 2 finite numbers", default)


@dataclass(frozen=True, kw_only=True)
class MissionSection:
    name: str = _spec(
        "str", lambda s: bool(s.strip()) and "/" not in s, "a non-empty name without '/'", "mission"
    )
    duration_s: float = _pos("a duration in seconds > 0")
    altitude_m: float = _pos("an altitude above home in metres > 0")


@dataclass(frozen=True, kw_only=True)
class OriginSection:
    lat_deg: float = _within("a latitude in degrees within [-90, 90]", -90, 90)
    lon_deg: float = _within("a longitude in degrees within [-180, 180]", -180, 180)
    alt_m: float = _within("a ground altitude AMSL in metres within [-500, 9000]", -500, 9000)


@dataclass(frozen=True, kw_only=True)
class EveDisc:
    """One eavesdropper known to a disc on the ground: centre ``position_m`` [north, east] m,
    ``radius_m`` >= 0 (0: a known point)."""

    position_m: tuple[float, float]
    radius_m: float = 0.0


_EVE_EXPECT = "a list of [[scene.eve]] tables, each with position_m = [north, east] and radius_m"


@dataclass(frozen=True, kw_only=True)
class SceneSection:
    """``eve_m`` (one known eavesdropper) or ``[[scene.eve]]`` entries (several, each known to a
    disc); after loading both are set: ``eve`` holds every disc, ``eve_m`` the first centre."""

    bs_m: tuple[float, float] = _point()
    bob_m: tuple[float, float] = _point()
    eve_m: tuple[float, float] | None = _point(None)
    eve: tuple[EveDisc, ...] = _spec("eves", None, _EVE_EXPECT, ())
    start_m: tuple[float, float] = _point()
    end_m: tuple[float, float] = _point()


@dataclass(frozen=True, kw_only=True)
class RadioSection:
    ref_gain_db: float = _num(
        "a channel gain at 1 m in dB (finite, < 0)", lambda x: math.isfinite(x) and x < 0
    )
    noise_dbm: float = _num("a noise power in dBm (finite)")
    bs_power_w: float = _pos("a BS transmit power in watts > 0")
    uav_avg_power_w: float = _pos("an average UAV transmit power in watts > 0")
    uav_peak_power_w: float = _spec(
        "float", lambda x: x > 0, "a peak UAV power in watts > 0 (inf = no peak limit)", math.inf
    )


@dataclass(frozen=True, kw_only=True)
class PlannerSection:
    slot_s: float = _pos("a planning slot in seconds > 0")
    model: str = _one_of(
        {"accel": "|dv/dt| <= accel_max", "thrust": "|dv/dt + drag (v - wind)| <= accel_max"},
        "thrust",
    )
    # None: vehicle.accel_max_mps2 (resolved in _check_planner); inf: the paper's plan unchanged
    accel_max_mps2: float | None = _spec(
        "float",
        lambda x: x > 0,
        "the planner's acceleration bound in m/s^2 > 0 (inf = none: the paper's plan)",
        None,
    )
    # false: the paper's (13e) fixes the end point only; arriving at rest costs 2.7 % of the
    # flown secrecy (docs/control.md) and the vehicle stops after the mission anyway
    end_at_rest: bool = _spec("bool", None, "true or false (arrive at the end at rest)", False)
    # replanning in flight (docs/planning.md "Replanning in flight"); "on"/"off" or true/false
    replan: bool = _spec("switch", None, "'on' or 'off' (or true/false): replan in flight", False)
    replan_period_s: float = _within("a replanning period in seconds within [1, 600]", 1, 600, 5.0)
    # None: "worst_case" when any [[scene.eve]] radius_m > 0, else "nominal" (_check_eves)
    objective: str | None = _one_of(
        {
            "nominal": "plan for the eavesdroppers' centre points",
            "worst_case": "for the worst point of each disc",
        },
        None,
    )
    # What the planner knows of [wind]: "announced", the mission's wind (the operator's forecast,
    # also the child vehicle's); "learned", nothing before take-off: the child vehicle flies in
    # [wind] but the first plan is for still air, and the ground station learns the wind in a
    # hover at the start and plans again in it (flight/wind_step.py, docs/control.md).
    wind: str = _one_of(
        {"announced": "plan in [wind]", "learned": "learn the wind in a hover, then plan"},
        "announced",
    )
    # with "learned": the in-flight estimate's move (m/s) from the plan's wind that replans the
    # rest of the mission in the new wind (flight/wind_watch.py); inf: never
    wind_replan_mps: float = _spec(
        "float", lambda x: x > 0, "a wind change in m/s > 0 (inf: no wind replans)", 1.0
    )


@dataclass(frozen=True, kw_only=True)
class VehicleSection:
    vmax_mps: float = _pos("the planning speed limit Vmax in m/s > 0")
    command_limit_mps: float = _pos(
        "the vehicle's horizontal velocity-command limit in m/s > 0", 40.0
    )
    accel_max_mps2: float = _pos("a horizontal acceleration limit in m/s^2 > 0", 5.0)
    climb_mps: float = _pos("a climb/descent speed in m/s > 0", 5.0)
    velocity_gain_per_s: float = _pos("the vehicle's velocity-loop gain in 1/s > 0", 2.0)
    drag_per_s: float = _num("the vehicle's linear drag in 1/s >= 0", lambda x: 0 <= x < 100, 0.3)
    # How the simulated vehicle (the child sim-vehicle, not --connect) behaves: "sim_vehicle", its
    # defaults; "arducopter", like ArduCopter SITL where a ground station notices (wiring.py:
    # --streams requested, --boot arducopter, GUIDED shaping SIM_GUID_SHAPE with PSC_JERK_XY =
    # control.jerk_mps3, PSC_VELXY_P 2 / I 1, ANGLE_MAX 3000, WPNAV_SPEED_UP/DN; docs/vehicle.md);
    # "px4", like PX4 SITL (sim-vehicle --flavour px4, PX4's parameter names).
    flavour: str = _one_of(
        {
            "sim_vehicle": "its defaults",
            "arducopter": "the child behaves like ArduCopter SITL",
            "px4": "the child behaves like PX4 SITL",
        },
        "sim_vehicle",
    )


@dataclass(frozen=True, kw_only=True)
class ControlSection:
    controller: str = _one_of({"mpc": "", "pid": ""}, "mpc")
    dt_s: float = _pos("a control period in seconds > 0", 0.1)
    horizon: int = _spec(
        "int", lambda n: 1 <= n <= 200, "an MPC horizon N1 in steps within [1, 200]", 20
    )
    r1_diag: tuple[float, ...] = _spec(
        "vec",
        lambda v: len(v) == 4 and all(x >= 0 for x in v),
        "a list of 4 numbers >= 0",
        (1.0, 1.0, 1.0, 1.0),
    )
    r2_diag: tuple[float, ...] = _spec(
        "vec",
        lambda v: len(v) == 2 and all(x > 0 for x in v),
        "a list of 2 numbers > 0",
        (1.0, 1.0),
    )
    offset_free: bool = _spec("bool", None, "true or false", True)
    model: str = _one_of(
        {
            "paper": "the paper's kinematic MPC",
            "lag": "with the vehicle's velocity response",
            "arducopter": "ArduCopter's GUIDED shaping: gain jerk_mps3 / vehicle.accel_max_mps2",
            "px4": "PX4's OFFBOARD velocity response, identified on PX4 SITL",
        },
        "paper",
    )
    jerk_mps3: float = _pos(
        "the vehicle's horizontal jerk limit in m/s^3 > 0 (PSC_JERK_XY; model 'arducopter')", 5.0
    )
    disturbance: str = _one_of(
        {"drift": "the EKF's wind drift", "observed": "estimated velocity minus command"}, "drift"
    )
    interpolation: str = _one_of({"linear": "", "pchip": "", "slot_average": ""}, "pchip")
    kp_per_s: float = _pos("a proportional gain in 1/s > 0 (pid controller)", 0.8)


@dataclass(frozen=True, kw_only=True)
class EstimationSection:
    method: str = _one_of({"ekf": "", "raw": ""}, "ekf")
    degraded_hold_s: float = _pos("seconds to hold without fixes before landing > 0", 5.0)
    # What GPS_RAW_INT.time_usec means: "sample", the fix's sample time (sim_vehicle); "received",
    # when the autopilot received the fix, sensors.gps_lag_s after its sample (ArduPilot: it
    # sends AP_GPS's last_fix_time_ms). The EKF fuses each fix at its sample time.
    gps_stamp: str = _one_of(
        {
            "sample": "GPS_RAW_INT.time_usec is the fix's sample time, sim_vehicle",
            "received": "the time the autopilot received it, sensors.gps_lag_s later: ArduPilot",
        },
        "sample",
    )


def _wind_speed():
    return _within("a steady wind speed in m/s within [0, 30]", 0, 30, 0.0)


def _wind_from():
    return _within("the direction the wind comes FROM, degrees within [0, 360]", 0, 360, 0.0)


@dataclass(frozen=True, kw_only=True)
class WindSection:
    speed_mps: float = _wind_speed()
    from_deg: float = _wind_from()
    turbulence_mps: float = _within("a turbulence intensity in m/s within [0, 10]", 0, 10, 0.0)
    seed: int = _spec("int", lambda n: 0 <= n < 2**31, "an integer seed within [0, 2^31)", 0)
    # a step of the child vehicle's steady wind at this mission time (0: none): the ground
    # station sets its SIM_WIND_SPD / SIM_WIND_DIR then (flight/wind_change.py)
    change_at_s: float = _within(
        "a mission time in s within [0, 3600] (0: no change)", 0, 3600, 0.0
    )
    change_speed_mps: float = _wind_speed()
    change_from_deg: float = _wind_from()


@dataclass(frozen=True, kw_only=True)
class SensorsSection:
    gps_noise_m: float = _within("a GPS horizontal noise sigma in m within [0, 50]", 0, 50, 1.0)
    gps_rate_hz: int = _spec(
        "int", lambda n: 1 <= n <= 50, "a GPS rate in whole Hz within [1, 50]", 5
    )
    gps_lag_s: float = _within("a GPS latency in s within [0, 1]", 0, 1, 0.1)
    # a scheduled GPS outage of the child vehicle (SIM_GPS1_OUT_T / SIM_GPS1_OUT_S)
    gps_outage_start_s: float = _within(
        "a GPS outage start in s of vehicle time since boot within [0, 1e6]", 0, 1e6, 0.0
    )
    gps_outage_s: float = _within(
        "a GPS outage duration in s within [0, 600] (0: none)", 0, 600, 0.0
    )


@dataclass(frozen=True, kw_only=True)
class LinkSection:
    """``[link]``: impairment of the child vehicle's MAVLink link, both directions (sim-vehicle's
    SIM_LINK_* parameters; docs/links.md). All zero: a perfect loopback link."""

    loss_pct: float = _within("a datagram loss in percent within [0, 100]", 0, 100, 0.0)
    latency_ms: float = _within("a one-way latency in ms within [0, 5000]", 0, 5000, 0.0)
    jitter_ms: float = _within("a jitter in ms within [0, 5000]", 0, 5000, 0.0)
    dup_pct: float = _within("a duplication in percent within [0, 100]", 0, 100, 0.0)
    reorder_pct: float = _within("a reordering in percent within [0, 100]", 0, 100, 0.0)
    outage_start_s: float = _within(
        "a blackout start in s of vehicle time since boot within [0, 1e6]", 0, 1e6, 0.0
    )
    outage_s: float = _within("a blackout duration in s within [0, 3600] (0: none)", 0, 3600, 0.0)
    seed: int = _spec(
        "int", lambda n: 0 <= n < 2**24, "an integer seed within [0, 2^24) (0: wind.seed)", 0
    )


@dataclass(frozen=True, kw_only=True)
class AutopilotParamsSection:
    """``[autopilot_params]``: parameters the ground station sets on the vehicle before the
    flight (PARAM_SET, read back to verify) and restores after it, e.g. ``WPNAV_ACCEL = 500``.
    ArduPilot's names and units; empty by default."""

    values: tuple[tuple[str, float], ...] = ()

    def as_dict(self) -> dict[str, float]:
        return dict(self.values)


_PARAM_NAME = re.compile(r"[A-Z][A-Z0-9_]{0,15}")


def _build_autopilot_params(table: Mapping[str, Any]) -> AutopilotParamsSection:
    values = []
    for name, value in table.items():
        if not _PARAM_NAME.fullmatch(name):
            raise MissionError(
                f"autopilot_params.{name}: expected a parameter name of up to 16 upper-case "
                "letters, digits and underscores (ArduPilot's, e.g. WPNAV_ACCEL)"
            )
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise MissionError(f"autopilot_params.{name} = {value!r}: expected a finite number")
        values.append((name, float(value)))
    return AutopilotParamsSection(values=tuple(sorted(values)))


@dataclass(frozen=True, kw_only=True)
class Mission:
    """The whole mission, every section validated."""

    mission: MissionSection
    origin: OriginSection
    scene: SceneSection
    radio: RadioSection
    planner: PlannerSection
    vehicle: VehicleSection
    control: ControlSection = field(default_factory=ControlSection)
    estimation: EstimationSection = field(default_factory=EstimationSection)
    wind: WindSection = field(default_factory=WindSection)
    sensors: SensorsSection = field(default_factory=SensorsSection)
    link: LinkSection = field(default_factory=LinkSection)
    autopilot_params: AutopilotParamsSection = field(default_factory=AutopilotParamsSection)
    source: str = ""

    @property
    def name(self) -> str:
        return self.mission.name

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (for summaries and recordings); inf is kept as a float."""
        out = {s.name: dataclasses.asdict(getattr(self, s.name)) for s in _sections()}
        out["autopilot_params"] = self.autopilot_params.as_dict()  # NAME = value, as in the file
        return out


def _sections() -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(Mission) if f.name != "source"]


# --------------------------------------------------------------------------------------------------
# Loading


def _coerce(key: str, value: Any, meta: Mapping[str, Any]) -> Any:
    kind, check, expect = meta["kind"], meta["check"], meta["expect"]

    def fail() -> MissionError:
        return MissionError(f"{key} = {value!r}: expected {expect}")

    def number(x: Any) -> float:
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise fail()
        return float(x)

    if kind == "float":
        out: Any = number(value)
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail()
        out = value
    elif kind == "bool":
        if not isinstance(value, bool):
            raise fail()
        out = value
    elif kind == "switch":  # a bool, also written "on" / "off"
        out = {"on": True, "off": False}.get(value, value) if isinstance(value, str) else value
        if not isinstance(out, bool):
            raise fail()
    elif kind == "str":
        if not isinstance(value, str):
            raise fail()
        out = value
    elif kind in ("vec2", "vec"):
        if not isinstance(value, list | tuple):
            raise fail()
        out = tuple(number(x) for x in value)
        if not all(math.isfinite(x) for x in out) or (kind == "vec2" and len(out) != 2):
            raise fail()
    elif kind == "eves":
        return _eves(key, value)
    else:  # pragma: no cover - a declaration bug
        raise AssertionError(kind)
    if check is not None and not check(out):
        raise fail()
    return out


def _eves(key: str, value: Any) -> tuple[EveDisc, ...]:
    """``[[scene.eve]]`` entries -> discs; each entry's keys checked as a section's."""
    if not isinstance(value, list | tuple):
        raise MissionError(f"{key} = {value!r}: expected {_EVE_EXPECT}")
    if not value:
        raise MissionError(
            f"{key} = []: expected at least one [[scene.eve]] entry with position_m and radius_m"
        )
    out = []
    for i, entry in enumerate(value):
        name = f"{key}[{i}]"
        if not isinstance(entry, Mapping):
            raise MissionError(f"{name} = {entry!r}: expected a table with position_m, radius_m")
        unknown = sorted(set(entry) - {"position_m", "radius_m"})
        if unknown:
            raise MissionError(f"{name}.{unknown[0]}: unknown key; expected position_m, radius_m")
        if "position_m" not in entry:
            raise MissionError(f"{name}.position_m: missing; expected [north, east] in metres")
        pos = _coerce(f"{name}.position_m", entry["position_m"], _EVE_FIELDS["position_m"])
        radius = _coerce(f"{name}.radius_m", entry.get("radius_m", 0.0), _EVE_FIELDS["radius_m"])
        out.append(EveDisc(position_m=pos, radius_m=radius))
    return tuple(out)


_EVE_FIELDS = {
    "position_m": {"kind": "vec2", "check": None, "expect": "[north, east] in metres"},
    "radius_m": {
        "kind": "float",
        "check": lambda r: 0 <= r < math.inf,
        "expect": "a radius in metres >= 0 (0: a known point)",
    },
}


def _build_section(cls: type, name: str, table: Any) -> Any:
    if not isinstance(table, Mapping):
        raise MissionError(f"[{name}] = {table!r}: expected a table of keys")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise MissionError(
            f"{name}.{unknown[0]}: unknown key; expected one of {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for fname, f in fields.items():
        if fname in table:
            kwargs[fname] = _coerce(f"{name}.{fname}", table[fname], f.metadata)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise MissionError(f"{name}.{fname}: missing; expected {f.metadata['expect']}")
    return cls(**kwargs)


def parse_override(text: str) -> tuple[str, str, Any]:
    """``section.key=value`` -> (section, key, value); the value is read as TOML, else as text."""
    if "=" not in text:
        raise MissionError(
            f"--set {text!r}: expected KEY=VALUE with a dotted key such as radio.bs_power_w=5"
        )
    dotted, raw = text.split("=", 1)
    parts = dotted.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise MissionError(
            f"--set {text!r}: expected a dotted key section.key, such as wind.speed_mps"
        )
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return parts[0], parts[1], value


def mission_from_dict(
    data: Mapping[str, Any], overrides: Iterable[str] = (), *, source: str = ""
) -> Mission:
    """Validate a parsed mission table (plus ``--set`` overrides) into a :class:`Mission`."""
    tables: dict[str, dict[str, Any]] = {}
    sections = {f.name: f for f in _sections()}
    for key, table in data.items():
        if key not in sections:
            raise MissionError(f"[{key}]: unknown section; expected one of {', '.join(sections)}")
        if not isinstance(table, Mapping):
            raise MissionError(f"[{key}] = {table!r}: expected a table of keys")
        tables[key] = dict(table)
    for text in overrides:
        sec, key, value = parse_override(text)
        if sec not in sections:
            raise MissionError(
                f"--set {text!r}: unknown section {sec!r}; expected one of {', '.join(sections)}"
            )
        tables.setdefault(sec, {})[key] = value
    built = {}
    for name, f in sections.items():
        if name == "autopilot_params" and name in tables:
            built[name] = _build_autopilot_params(tables[name])
        elif name in tables:
            built[name] = _build_section(_SECTION_TYPES[name], name, tables[name])
        elif f.default_factory is dataclasses.MISSING:
            raise MissionError(f"[{name}]: missing section")
    mission = Mission(**built, source=source)
    mission = _check_eves(mission)
    mission = _check_planner(mission)
    _check_scene(mission)
    return mission


_SECTION_TYPES: dict[str, type] = {
    "mission": MissionSection,
    "origin": OriginSection,
    "scene": SceneSection,
    "radio": RadioSection,
    "planner": PlannerSection,
    "vehicle": VehicleSection,
    "control": ControlSection,
    "estimation": EstimationSection,
    "wind": WindSection,
    "sensors": SensorsSection,
    "link": LinkSection,
}


def _check_eves(m: Mission) -> Mission:
    """``scene.eve_m`` or ``[[scene.eve]]`` (not both, not neither) -> both set; no disc may
    cover Bob (no secrecy is possible there). ``planner.objective`` defaults to "worst_case"
    when any radius is positive."""
    sc = m.scene
    # both: only as Mission.to_dict() writes them (eve_m the first centre), e.g. on replay
    if sc.eve_m is not None and sc.eve and sc.eve_m != sc.eve[0].position_m:
        raise MissionError(
            f"scene.eve_m = {list(sc.eve_m)} and [[scene.eve]]: both given; expected one of them "
            "(scene.eve_m is one [[scene.eve]] entry with radius_m = 0)"
        )
    if sc.eve_m is None and not sc.eve:
        raise MissionError(
            "scene.eve_m: missing; expected [north, east] in metres (or [[scene.eve]] entries)"
        )
    eve = sc.eve or (EveDisc(position_m=sc.eve_m, radius_m=0.0),)
    for i, disc in enumerate(eve):
        gap = math.dist(disc.position_m, sc.bob_m)
        if disc.radius_m > 0 and gap <= disc.radius_m:
            raise MissionError(
                f"scene.eve[{i}].radius_m = {disc.radius_m!r}: the disc covers scene.bob_m = "
                f"{list(sc.bob_m)} ({gap:.1f} m from its centre); expected a radius < {gap:.1f} m"
            )
    sc = dataclasses.replace(sc, eve=eve, eve_m=eve[0].position_m)
    pl = m.planner
    if pl.objective is None:
        robust = any(d.radius_m > 0 for d in eve)
        pl = dataclasses.replace(pl, objective="worst_case" if robust else "nominal")
    return dataclasses.replace(m, scene=sc, planner=pl)


def _check_planner(m: Mission) -> Mission:
    """``planner.accel_max_mps2`` defaults to ``vehicle.accel_max_mps2``; with the thrust model
    the bound must exceed the thrust that holds a hover against the steady wind."""
    pl = m.planner
    if pl.accel_max_mps2 is None:
        pl = dataclasses.replace(pl, accel_max_mps2=m.vehicle.accel_max_mps2)
        m = dataclasses.replace(m, planner=pl)
    hover = m.vehicle.drag_per_s * m.wind.speed_mps
    if pl.model == "thrust" and pl.accel_max_mps2 <= hover:
        raise MissionError(
            f"planner.accel_max_mps2 = {pl.accel_max_mps2!r}: expected more than "
            f"vehicle.drag_per_s * wind.speed_mps = {hover:.6g} m/s^2 with planner.model = "
            "'thrust' (the thrust that holds a hover against the wind)"
        )
    return m


def _check_scene(m: Mission) -> None:
    """Cross-field checks: what no single key can say."""
    n_slots = m.mission.duration_s / m.planner.slot_s
    if abs(n_slots - round(n_slots)) > 1e-9 or round(n_slots) < 2:
        raise MissionError(
            f"planner.slot_s = {m.planner.slot_s!r}: expected a slot that divides "
            f"mission.duration_s = {m.mission.duration_s!r} into at least 2 slots"
        )
    dx = math.dist(m.scene.start_m, m.scene.end_m)
    # q_1 = start at t = 0 and q_N = end at t = (N - 1) * slot: N - 1 moves of at most vmax * slot.
    t_fly = m.mission.duration_s - m.planner.slot_s
    if dx > m.vehicle.vmax_mps * t_fly + 1e-9:
        need = dx / m.vehicle.vmax_mps + m.planner.slot_s
        raise MissionError(
            f"mission.duration_s = {m.mission.duration_s!r}: the end is {dx:.1f} m from the start, "
            f"expected at least {need:.2f} s at vehicle.vmax_mps = {m.vehicle.vmax_mps!r}"
        )
    if m.vehicle.command_limit_mps < m.vehicle.vmax_mps:
        raise MissionError(
            f"vehicle.command_limit_mps = {m.vehicle.command_limit_mps!r}: expected at least "
            f"vehicle.vmax_mps = {m.vehicle.vmax_mps!r} (drag and wind need a margin to fly Vmax)"
        )
    ratio = m.planner.slot_s / m.control.dt_s
    if m.planner.replan and abs(ratio - round(ratio)) > 1e-9:
        raise MissionError(
            f"planner.slot_s = {m.planner.slot_s!r}: expected a whole multiple of control.dt_s = "
            f"{m.control.dt_s!r} with planner.replan = 'on' (a new plan is spliced in at a tick)"
        )
    if m.control.dt_s > m.planner.slot_s:
        raise MissionError(
            f"control.dt_s = {m.control.dt_s!r}: expected a control period <= "
            f"planner.slot_s = {m.planner.slot_s!r}"
        )


def load_mission(path: str | Path, overrides: Iterable[str] = ()) -> Mission:
    """Read and validate a mission file. Raises :class:`MissionError` with a user-facing message."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError(f"mission file {str(p)!r}: not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise MissionError(f"mission file {str(p)!r}: cannot be read ({e})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MissionError(f"mission file {str(p)!r}: not valid TOML ({e})") from None
    data.setdefault("mission", {}).setdefault("name", p.stem)
    return mission_from_dict(data, overrides, source=str(p))
