"""The vehicle's parameter table (ArduPilot names where they exist) and a validated store.

Every parameter has a default, a type (INT32 or REAL32 on the wire), a range and a unit. The
store is the only mutable holder of values; cores get frozen parameter objects built from it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), default, integer or real, inclusive range, unit, doc."""

    name: str
    default: float
    is_int: bool
    lo: float
    hi: float
    unit: str
    doc: str

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > 16 or not self.name.isascii():
            raise ValueError(f"ParamSpec.name={self.name!r}: expected 1..16 ASCII characters")
        if not self.lo <= self.default <= self.hi:
            raise ValueError(
                f"ParamSpec.default={self.default!r} for {self.name}: "
                f"expected within [{self.lo}, {self.hi}]"
            )

    @property
    def mav_type(self) -> int:
        """MAV_PARAM_TYPE used on the wire."""
        return MAV_PARAM_TYPE_INT32 if self.is_int else MAV_PARAM_TYPE_REAL32


def param(name, default, is_int, lo, hi, unit, doc) -> ParamSpec:
    """A ParamSpec from one row of a parameter table."""
    return ParamSpec(name=name, default=default, is_int=is_int, lo=lo, hi=hi, unit=unit, doc=doc)


# fmt: off
PARAM_SPECS: tuple[ParamSpec, ...] = (
    # Position/velocity controller (ArduCopter AC_PosControl names).
    param("PSC_VELXY_P",      2.0,    False, 0.0,   20.0,     "1/s",    "horizontal velocity loop P gain"),
    param("PSC_VELXY_I",      0.0,    False, 0.0,   20.0,     "1/s^2",  "horizontal velocity loop I gain (ArduCopter: 1.0; 0 here so steady wind leaves a drift)"),
    param("PSC_VELZ_P",       5.0,    False, 0.0,   20.0,     "1/s",    "vertical velocity loop P gain"),
    param("PSC_POSXY_P",      1.0,    False, 0.0,   10.0,     "1/s",    "horizontal position loop P gain"),
    param("PSC_POSZ_P",       1.0,    False, 0.0,   10.0,     "1/s",    "vertical position loop P gain"),
    param("ANGLE_MAX",        4500,   True,  1000,  8000,     "cdeg",   "tilt limit; horizontal accel limit = g tan(ANGLE_MAX) (ArduCopter default 3000)"),
    param("WPNAV_ACCEL",      250.0,  False, 50.0,  2000.0,   "cm/s^2", "accel limit of autopilot navigation (position targets, RTL, LOITER, LAND)"),
    param("WPNAV_SPEED",      1000.0, False, 20.0,  5000.0,   "cm/s",   "horizontal speed to position targets"),
    param("WPNAV_SPEED_UP",   500.0,  False, 10.0,  2000.0,   "cm/s",   "maximum climb rate"),
    param("WPNAV_SPEED_DN",   300.0,  False, 10.0,  1000.0,   "cm/s",   "maximum descent rate"),
    param("LAND_SPEED",       50.0,   False, 30.0,  200.0,    "cm/s",   "final descent rate below 10 m"),
    param("LAND_SPEED_HIGH",  0.0,    False, 0.0,   1000.0,   "cm/s",   "descent above 10 m (0: WPNAV_SPEED_DN)"),
    param("RTL_ALT_M",        15.0,   False, 0.0,   300.0,    "m",      "RTL return altitude above home (0: current)"),
    param("PSC_JERK_XY",      5.0,    False, 0.1,   100.0,    "m/s^3",  "horizontal jerk limit (SIM_GUID_SHAPE)"),
    param("SIM_GUID_SHAPE",   0,      True,  0,     1,        "",       "1: shape horizontal velocity commands as ArduCopter (WPNAV_ACCEL, PSC_JERK_XY); 0: not"),
    param("WP_YAW_BEHAVIOR",  0,      True,  0,     3,        "",       "0 keep the yaw; 1-3 GUIDED velocity control without a yaw faces the target velocity (ArduCopter's default 2)"),
    param("GUID_TIMEOUT",     3.0,    False, 0.1,   60.0,     "s",      "GUIDED velocity setpoint timeout"),
    param("DISARM_DELAY",     10,     True,  0,     127,      "s",      "auto-disarm delay when landed (0: never)"),
    param("FS_GCS_ENABLE",    5,      True,  0,     7,        "",       "GCS failsafe: 0 off, 1/3/6 RTL, 2/4/5/7 LAND"),
    param("FS_GCS_TIMEOUT",   5.0,    False, 2.0,   120.0,    "s",      "GCS heartbeat loss timeout (sim time)"),
    param("SIM_SPEEDUP",      1.0,    False, 0.01,  1000.0,   "",       "sim time / wall time in realtime|speedup"),
    # Vehicle physics.
    param("SIM_DRAG_COEF",    0.3,    False, 0.0,   5.0,      "1/s",    "linear drag per unit mass, relative to air"),
    param("SIM_DRAG_QUAD",    0.0,    False, 0.0,   1.0,      "1/m",    "quadratic drag per unit mass on each horizontal body axis, relative to air (ArduPilot SITL's frame drag; 0: linear drag only)"),
    param("SIM_PSC_AC",       0,      True,  0,     1,        "",       "1: ArduCopter's AC_PosControl in shaped GUIDED velocity control (a position target, the tilt limit cross-track first, its integrator's anti-windup); 0: the plain loop"),
    param("SIM_VEL_MAX",      30.0,   False, 1.0,   100.0,    "m/s",    "vehicle horizontal speed limit"),
    param("SIM_ACCZ_MAX",     5.0,    False, 0.5,   30.0,     "m/s^2",  "vertical acceleration limit"),
    param("SIM_YAWRATE_MAX",  90.0,   False, 1.0,   720.0,    "deg/s",  "yaw rate limit"),
    # Wind.
    param("SIM_WIND_SPD",     0.0,    False, 0.0,   50.0,     "m/s",    "steady wind speed"),
    param("SIM_WIND_DIR",     0.0,    False, 0.0,   360.0,    "deg",    "direction the steady wind comes FROM"),
    param("SIM_WIND_SPDZ",    0.0,    False, -10.0, 10.0,     "m/s",    "steady vertical wind, positive down"),
    param("SIM_WIND_TURB",    0.0,    False, 0.0,   10.0,     "m/s",    "Dryden sigma_w = 0.1 W20; sigma_u,v grow as altitude drops (0: off)"),
    param("SIM_WIND_T",       1,      True,  0,     1,        "",       "wind profile: 0 square law below SIM_WIND_T_ALT (ArduPilot SITL's default), 1 none"),
    param("SIM_WIND_T_ALT",   60.0,   False, 1.0,   1000.0,   "m",      "full-strength wind altitude (WIND_T 0)"),
    param("SIM_WIND_TC",      0.0,    False, 0.0,   600.0,    "s",      "time constant of steady wind changes"),
    param("SIM_GUST_RATE",    0.0,    False, 0.0,   1.0,      "1/s",    "mean rate of random 1-cosine gusts"),
    param("SIM_GUST_AMP",     3.0,    False, 0.0,   30.0,     "m/s",    "peak speed of random gusts"),
    param("SIM_GUST_DUR",     2.0,    False, 0.1,   30.0,     "s",      "duration of random gusts"),
    # GPS.
    param("SIM_GPS1_DISABLE", 0,      True,  0,     1,        "",       "1: GPS produces no fixes"),
    param("SIM_GPS1_HZ",      5.0,    False, 0.1,   50.0,     "Hz",     "GPS fix rate"),
    param("SIM_GPS1_LAG_MS",  100,    True,  0,     2000,     "ms",     "GPS latency (sample to delivery)"),
    param("SIM_GPS1_STAMP",   0,      True,  0,     1,        "",       "GPS_RAW_INT stamp: 0 sample, 1 delivery (ArduPilot)"),
    param("SIM_GPS1_NOISE",   1.0,    False, 0.0,   100.0,    "m",      "horizontal position noise sigma per axis"),
    param("SIM_GPS1_NOISE_Z", 1.5,    False, 0.0,   100.0,    "m",      "vertical position noise sigma"),
    param("SIM_GPS1_VNOISE",  0.1,    False, 0.0,   10.0,     "m/s",    "horizontal velocity noise sigma/axis"),
    param("SIM_GPS1_VNOISEZ", 0.15,   False, 0.0,   10.0,     "m/s",    "vertical velocity noise sigma"),
    param("SIM_GPS1_NUMSATS", 10,     True,  0,     40,       "",       "satellites reported"),
    param("SIM_GPS1_DROP_P",  0.0,    False, 0.0,   1.0,      "",       "probability per fix that an outage starts"),
    param("SIM_GPS1_DROP_S",  1.0,    False, 0.0,   60.0,     "s",      "outage duration"),
    param("SIM_GPS1_OUT_T",   0.0,    False, 0.0,   1e6,      "s",      "scheduled outage start, sim time since boot"),
    param("SIM_GPS1_OUT_S",   0.0,    False, 0.0,   600.0,    "s",      "scheduled outage duration (0: none)"),
    # Link impairment, both directions, per datagram (sim_vehicle/impairment.py; ArduPilot SITL
    # has SIM_UART_LOSS and the per-port SIM_Sn_PKT_LOSS / SIM_Sn_DELAY).
    param("SIM_LINK_LOSS",    0.0,    False, 0.0,   100.0,    "%",      "datagram loss, each direction"),
    param("SIM_LINK_LAT_MS",  0.0,    False, 0.0,   5000.0,   "ms",     "one-way latency (sim time)"),
    param("SIM_LINK_JIT_MS",  0.0,    False, 0.0,   5000.0,   "ms",     "extra one-way delay, uniform 0..JIT"),
    param("SIM_LINK_DUP",     0.0,    False, 0.0,   100.0,    "%",      "datagrams delivered twice"),
    param("SIM_LINK_REORD",   0.0,    False, 0.0,   100.0,    "%",      "datagrams held 50 ms (overtaken)"),
    param("SIM_LINK_OUT_T",   0.0,    False, 0.0,   1e6,      "s",      "link blackout start, sim time since boot"),
    param("SIM_LINK_OUT_S",   0.0,    False, 0.0,   3600.0,   "s",      "link blackout duration (0: none)"),
    param("SIM_LINK_SEED",    0,      True,  0,     16777215, "",       "impairment seed (0: from --seed)"),
)
# fmt: on

SPECS_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in PARAM_SPECS}


class ParamError(ValueError):
    """Unknown parameter name or out-of-range value."""


def validate_param(
    name: str, value: float, specs_by_name: Mapping[str, ParamSpec] = SPECS_BY_NAME
) -> float:
    """Return the value as stored (ints rounded), or raise ParamError naming name/value/range."""
    spec = specs_by_name.get(name)
    if spec is None:
        raise ParamError(f"parameter {name!r}: unknown name (see `sim-vehicle --help`)")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParamError(f"parameter {name}={value!r}: expected a number") from None
    if not math.isfinite(v):
        raise ParamError(f"parameter {name}={value!r}: expected a finite number")
    if spec.is_int:
        if abs(v - round(v)) > 1e-6:
            raise ParamError(f"parameter {name}={value!r}: expected an integer")
        v = float(round(v))
    if not spec.lo <= v <= spec.hi:
        raise ParamError(
            f"parameter {name}={value!r}: expected {spec.lo:g}..{spec.hi:g} {spec.unit}".rstrip()
        )
    return v


@dataclass(frozen=True, kw_only=True)
class ParamView:
    """The parameters an autopilot flavour shows on the wire, over the internal table.

    ``specs`` are the names a client reads and sets (PARAM_REQUEST_LIST order); ``derive(name,
    value)`` gives the internal parameters (PARAM_SPECS names, read by the cores) that a visible
    value sets; ``fixed`` are internal values the flavour pins."""

    specs: tuple[ParamSpec, ...]
    derive: Callable[[str, float], Mapping[str, float]]
    fixed: Mapping[str, float]


class ParamStore:
    """Current parameter values (validated). Index order is the visible table's order: PARAM_SPECS,
    or a flavour's ``ParamView`` (whose values set internal PARAM_SPECS values through it)."""

    def __init__(
        self, overrides: Mapping[str, float] | None = None, *, view: ParamView | None = None
    ) -> None:
        self._values: dict[str, float] = {s.name: float(s.default) for s in PARAM_SPECS}
        self._view = view
        self._specs = PARAM_SPECS if view is None else view.specs
        self._by_name = SPECS_BY_NAME if view is None else {s.name: s for s in view.specs}
        self._index = {s.name: i for i, s in enumerate(self._specs)}
        if view is not None:
            for name, value in view.fixed.items():
                self._values[name] = validate_param(name, value)
            for spec in view.specs:
                self._values[spec.name] = float(spec.default)
                self._derive(spec.name, float(spec.default))
        self.version = 0  # bumps on every change, so users can cache derived objects
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def _derive(self, name: str, value: float) -> None:
        if self._view is not None:
            for iname, ivalue in self._view.derive(name, value).items():
                self._values[iname] = validate_param(iname, ivalue)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get(self, name: str) -> float:
        """Value of a known parameter (KeyError for unknown names)."""
        return self._values[name]

    def lookup(self, name: str, default: float) -> float:
        """Value of a parameter this table may not have (another flavour's), else default."""
        return self._values.get(name, default)

    def spec(self, name: str) -> ParamSpec:
        """The visible parameter's spec (KeyError for unknown names)."""
        return self._by_name[name]

    def validate(self, name: str, value: float) -> float:
        """validate_param against the visible table."""
        return validate_param(name, value, self._by_name)

    def set(self, name: str, value: float) -> float:
        """Validate and set; returns the stored value. Raises ParamError."""
        v = self.validate(name, value)
        if self._values[name] != v:
            self._values[name] = v
            self._derive(name, v)
            self.version += 1
        return v

    def names(self) -> Iterable[str]:
        return (s.name for s in self._specs)

    def index_of(self, name: str) -> int:
        """Index of a known name in the visible table's order; -1 if unknown."""
        return self._index.get(name, -1)

    def __len__(self) -> int:
        return len(self._specs)
