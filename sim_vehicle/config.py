"""Command-line level configuration of one sim-vehicle process (validated, frozen)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mavlink_signing import parse_signing_key, read_signing_key_file  # noqa: F401 (cli's)
from sim_vehicle.boot import BootTimeline
from sim_vehicle.clock import ClockMode
from sim_vehicle.geo import Home, paper_start_home
from sim_vehicle.params import SPECS_BY_NAME, ParamSpec, validate_param
from sim_vehicle.px4_params import PX4_VIEW

STREAM_POLICIES = ("unasked", "requested")
DEFAULT_OUTS: tuple[tuple[str, int], ...] = (("127.0.0.1", 14550), ("127.0.0.1", 14540))
FLAVOURS = ("arducopter", "px4")
# PX4's API link sends to 14540 (its GCS link's 14550 is left to real PX4 instances)
DEFAULT_OUTS_BY_FLAVOUR = {"arducopter": DEFAULT_OUTS, "px4": (("127.0.0.1", 14540),)}
DEFAULT_BOOT_BY_FLAVOUR = {"arducopter": "instant", "px4": "px4"}
PX4_SIGNING_REFUSED = "PX4 does not support MAVLink signing (no SETUP_SIGNING, never signs)"


def param_specs(flavour: str) -> dict[str, ParamSpec]:
    """The parameters a flavour's vehicle knows, by name."""
    if flavour == "px4":
        return {s.name: s for s in PX4_VIEW.specs}
    return SPECS_BY_NAME


def parse_hostport(text: str, flag: str) -> tuple[str, int]:
    """'HOST:PORT' -> (host, port); ValueError naming the flag otherwise (port 0 allowed)."""
    host, sep, port_s = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"{flag} {text!r}: expected HOST:PORT, e.g. 127.0.0.1:14550")
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"{flag} {text!r}: expected an integer port 0..65535") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"{flag} {text!r}: expected an integer port 0..65535")
    return host, port


def parse_home(text: str) -> Home:
    """'LAT,LON,ALT_AMSL_M,HEADING_DEG' -> Home."""
    parts = text.split(",")
    if len(parts) != 4:
        raise ValueError(f"--home {text!r}: expected LAT,LON,ALT_AMSL_M,HEADING_DEG (4 numbers)")
    try:
        lat, lon, alt, hdg = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--home {text!r}: expected 4 comma-separated numbers") from None
    try:
        return Home(lat_deg=lat, lon_deg=lon, alt_amsl_m=alt, heading_deg=hdg)
    except ValueError as e:
        raise ValueError(f"--home {text!r}: {e}") from None


def parse_param(text: str, flavour: str = "arducopter") -> tuple[str, float]:
    """'NAME=VALUE' -> (NAME, value) validated against the flavour's parameter table."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise ValueError(f"--param {text!r}: expected NAME=VALUE, e.g. SIM_WIND_SPD=5")
    try:
        return name, validate_param(name, value, param_specs(flavour))
    except ValueError as e:
        raise ValueError(f"--param {text!r}: {e}") from None


@dataclass(frozen=True, kw_only=True)
class VehicleConfig:
    """Everything a sim-vehicle process is started with."""

    outs: tuple[tuple[str, int], ...] = DEFAULT_OUTS
    bind: tuple[str, int] = ("127.0.0.1", 0)
    home: Home = field(default_factory=paper_start_home)
    clock: ClockMode = ClockMode.REALTIME
    speedup: float = 1.0
    params: tuple[tuple[str, float], ...] = ()
    seed: int = 0
    sysid: int = 1
    lockstep_timeout_s: float = 2.0
    signing_key: bytes | None = field(default=None, repr=False)  # 32 bytes; never logged
    # ArduCopter-like behaviours a ground station can notice (docs/vehicle.md); the defaults
    # keep what ground stations that do not request streams rely on.
    streams: str = "unasked"  # "requested": nothing but HEARTBEAT until a client asks
    boot: str = "instant"  # "arducopter" / "px4": a measured cold-start timeline (boot.py)
    flavour: str = "arducopter"  # "px4": PX4's identity, modes, parameters, streams (modes.py)
    # PX4's SIH display link: HIL_STATE_QUATERNION (the true state) at 25 Hz to this endpoint
    sih_out: tuple[str, int] | None = None

    def __post_init__(self) -> None:
        if self.signing_key is not None and (
            not isinstance(self.signing_key, bytes) or len(self.signing_key) != 32
        ):
            raise ValueError("--signing-key: expected a 32-byte key")
        if not isinstance(self.clock, ClockMode):
            raise ValueError(f"VehicleConfig.clock={self.clock!r}: expected a ClockMode")
        if not (math.isfinite(self.speedup) and 0.01 <= self.speedup <= 1000.0):
            raise ValueError(f"--speedup {self.speedup!r}: expected a number in [0.01, 1000]")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise ValueError(f"--seed {self.seed!r}: expected an integer >= 0")
        if not (isinstance(self.sysid, int) and 1 <= self.sysid <= 255):
            raise ValueError(f"--sysid {self.sysid!r}: expected an integer 1..255")
        if not (math.isfinite(self.lockstep_timeout_s) and 0.1 <= self.lockstep_timeout_s <= 3600):
            raise ValueError(
                f"--lockstep-timeout {self.lockstep_timeout_s!r}: expected seconds in [0.1, 3600]"
            )
        if self.flavour not in FLAVOURS:
            raise ValueError(f"--flavour {self.flavour!r}: expected one of {', '.join(FLAVOURS)}")
        if self.flavour == "px4" and self.signing_key is not None:
            raise ValueError(f"--flavour px4 with a signing key: {PX4_SIGNING_REFUSED}")
        if self.sih_out is not None and self.flavour != "px4":
            raise ValueError("--sih-out: expected --flavour px4 (PX4's SIH display link)")
        specs = param_specs(self.flavour)
        for name, value in self.params:
            validate_param(name, value, specs)
        if self.streams not in STREAM_POLICIES:
            raise ValueError(
                f"--streams {self.streams!r}: expected one of {', '.join(STREAM_POLICIES)}"
            )
        BootTimeline.named(self.boot)  # raises with the flag's name
