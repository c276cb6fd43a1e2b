"""`sim-vehicle`: a simulated ArduCopter (GUIDED) speaking MAVLink 2 over UDP.

The only wiring point of sim_vehicle: parses flags into a VehicleConfig and runs the server.
The parser needs only the parameter table and the clock's names, so ``sim-vehicle --help``
imports neither numpy nor pymavlink (tests/sim_vehicle/test_vehicle_cli_clock.py checks it);
the configuration and the server are imported once the flags are parsed.
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys

from mavlink_signing import KEY_ON_COMMAND_LINE_HELP
from sim_vehicle.clock import PHYSICS_RATE_HZ, ClockMode
from sim_vehicle.params import PARAM_SPECS
from sim_vehicle.px4_params import PX4_SPECS

# One BLAS thread unless the user says otherwise, before numpy is imported (after parsing):
# the simulator's arrays are 3-vectors, and OpenBLAS's extra thread only costs start-up and
# spinning beside the ground station (docs/performance.md).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"sim-vehicle: error: {message}\n")


def _param_help() -> str:
    lines = [f"  {s.name:<17} {s.default:g} {s.unit:<6} {s.doc}" for s in PARAM_SPECS]
    px4 = [f"  {s.name:<17} {s.default:g} {s.unit:<6} {s.doc}" for s in PX4_SPECS]
    return (
        "parameters (--param NAME=VALUE, PARAM_SET at run time):\n"
        + "\n".join(lines)
        + "\n\n--flavour px4: PX4's names for these (and the SIM_WIND/GUST/GPS1/LINK ones):\n"
        + "\n".join(px4)
    )


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="sim-vehicle",
        description=(
            "Simulated multirotor behaving like ArduCopter SITL in GUIDED mode: MAVLink 2 over "
            f"UDP, point mass with an onboard velocity loop at {PHYSICS_RATE_HZ} Hz, wind, noisy "
            "GPS. Sends its streams from one UDP socket to every --out endpoint and to every "
            "address that sends it a packet."
        ),
        epilog=_param_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--out",
        action="append",
        metavar="HOST:PORT",
        help="send streams to this endpoint (repeatable; default 127.0.0.1:14550 and "
        "127.0.0.1:14540, like udpout; --flavour px4: 127.0.0.1:14540, PX4's API link)",
    )
    p.add_argument(
        "--bind",
        default="127.0.0.1:0",
        metavar="HOST:PORT",
        help="local address of the vehicle's socket (default 127.0.0.1:0 = ephemeral port)",
    )
    p.add_argument(
        "--home",
        metavar="LAT,LON,ALT_AMSL_M,HEADING_DEG",
        help="home/ground point (default: the paper's start point [500 N, 0 E] m from "
        "-35.363261,149.165230, 584 m AMSL, heading 0)",
    )
    p.add_argument(
        "--clock",
        default="realtime",
        metavar="realtime|lockstep|speedup",
        help="realtime (default); lockstep: sim time advances only on COMMAND_LONG 31010 "
        "(SIM_STEP, param1 = seconds, 0 < dt <= 1); speedup: sim time = K x wall time",
    )
    p.add_argument(
        "--speedup", default="1", metavar="K", help="speed-up factor for --clock speedup"
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter at boot (repeatable; list below)",
    )
    p.add_argument("--seed", default="0", metavar="N", help="random seed (default 0)")
    p.add_argument("--sysid", default="1", metavar="N", help="MAVLink system id (default 1)")
    p.add_argument(
        "--lockstep-timeout",
        default="2.0",
        metavar="S",
        help="wall seconds without SIM_STEP after which a lockstep vehicle runs in real time "
        "(default 2.0)",
    )
    p.add_argument(
        "--exit-with-parent",
        action="store_true",
        help="exit once the process that started this one is gone and the vehicle is disarmed on "
        "the ground (after its failsafe has landed it); `groundstation fly` starts its vehicle so",
    )
    p.add_argument(
        "--parent-pid",
        type=int,
        metavar="PID",
        help="with --exit-with-parent: the process to outlive no longer than that, named by its "
        "starter (race-free: a parent gone before this process has started is still noticed); "
        "default: the parent at start-up",
    )
    p.add_argument(
        "--streams",
        default="unasked",
        metavar="unasked|requested",
        help="unasked (default): every stream at its default rate from boot; requested: only "
        "HEARTBEAT until a client asks (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM), as ArduCopter",
    )
    p.add_argument(
        "--boot",
        metavar="instant|arducopter|px4",
        help="instant (default; --flavour px4: px4): position and home from t = 0; arducopter: "
        "ArduCopter's measured cold start (home at 20 s, EKF using GPS and armable at 41.6 s of "
        "sim time); px4: PX4 SITL's (home at 2.2 s, armable at 4.5 s)",
    )
    p.add_argument(
        "--flavour",
        default="arducopter",
        metavar="arducopter|px4",
        help="arducopter (default): ArduCopter's heartbeat, modes (GUIDED) and parameters; px4: "
        "PX4's (autopilot 12, main/sub custom modes, AUTO.TAKEOFF/LOITER/LAND, OFFBOARD with its "
        "setpoint stream and COM_OF_LOSS_T failsafe, MPC_*/COM_*/MIS_* parameters, PX4's API-link "
        "streams and its OFFBOARD velocity response; no signing)",
    )
    p.add_argument(
        "--sih-out",
        metavar="HOST:PORT",
        help="--flavour px4: send the true state as HIL_STATE_QUATERNION at 25 Hz to this "
        "endpoint, as PX4 SITL's SIH display link does (to 127.0.0.1:19410+N); default: none",
    )
    keys = p.add_mutually_exclusive_group()
    keys.add_argument(
        "--signing-key-file",
        metavar="FILE",
        help="MAVLink 2 signing with the key in FILE (one line: 64 hex digits, or a passphrase "
        "hashed with sha256, MAVProxy's convention); FILE must not be accessible by group or "
        "others (chmod 600). The vehicle then signs what it sends and ignores unsigned or badly "
        "signed messages (except RADIO_STATUS). Default: no signing",
    )
    keys.add_argument(
        "--signing-key",
        metavar="KEY",
        help=KEY_ON_COMMAND_LINE_HELP,
    )
    return p


def _number(text: str, flag: str, lo: float, hi: float, *, integer: bool = False) -> int | float:
    """``text`` as an int (``integer``) or a float within [lo, hi]; ValueError naming the flag."""
    expected = f"an integer {lo}..{hi}" if integer else f"a number in [{lo:g}, {hi:g}]"
    try:
        v = int(text) if integer else float(text)
    except ValueError:
        raise ValueError(f"{flag} {text!r}: expected {expected}") from None
    if not lo <= v <= hi:  # also rejects NaN
        raise ValueError(f"{flag} {text!r}: expected {expected}")
    return v


def config_from_args(args: argparse.Namespace):
    """Validated VehicleConfig; ValueError with a one-line message naming the flag."""
    from sim_vehicle.config import (
        DEFAULT_BOOT_BY_FLAVOUR,
        DEFAULT_OUTS_BY_FLAVOUR,
        FLAVOURS,
        VehicleConfig,
        parse_home,
        parse_hostport,
        parse_param,
    )

    try:
        clock = ClockMode(args.clock)
    except ValueError:
        raise ValueError(
            f"--clock {args.clock!r}: expected one of realtime, lockstep, speedup"
        ) from None
    kw = {}
    if args.home is not None:
        kw["home"] = parse_home(args.home)
    flavour = args.flavour
    if flavour not in FLAVOURS:
        raise ValueError(f"--flavour {flavour!r}: expected one of {', '.join(FLAVOURS)}")
    if args.out:
        outs = tuple(parse_hostport(o, "--out") for o in args.out)
    else:
        outs = DEFAULT_OUTS_BY_FLAVOUR[flavour]
    for host, port in outs:
        if port == 0:
            raise ValueError(f"--out {host}:{port}: expected a port 1..65535")
    speedup = _number(args.speedup, "--speedup", 0.01, 1000.0)
    return VehicleConfig(
        outs=outs,
        bind=parse_hostport(args.bind, "--bind"),
        clock=clock,
        speedup=speedup if clock == ClockMode.SPEEDUP else 1.0,
        params=tuple(parse_param(p, flavour) for p in args.param),
        seed=_number(args.seed, "--seed", 0, 2**63 - 1, integer=True),
        sysid=_number(args.sysid, "--sysid", 1, 255, integer=True),
        lockstep_timeout_s=_number(args.lockstep_timeout, "--lockstep-timeout", 0.1, 3600.0),
        signing_key=_signing_key(args),
        streams=args.streams,
        boot=args.boot if args.boot is not None else DEFAULT_BOOT_BY_FLAVOUR[flavour],
        flavour=flavour,
        sih_out=parse_hostport(args.sih_out, "--sih-out") if args.sih_out else None,
        **kw,
    )


def _signing_key(args: argparse.Namespace) -> bytes | None:
    from sim_vehicle.config import parse_signing_key, read_signing_key_file

    if args.signing_key_file is not None:
        return read_signing_key_file(args.signing_key_file)
    if args.signing_key is not None:
        return parse_signing_key(args.signing_key)
    return None


def _glue_values(argv: list[str], value_flags: frozenset[str]) -> list[str]:
    """'--home -35.3,149.1,584,0' -> '--home=-35.3,...' so argparse does not see a flag."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in value_flags and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    started_by = os.getppid()  # as early as can be (see parent_pid below)
    parser = build_parser()
    value_flags = frozenset(  # every flag that takes a value, from the parser itself
        opt for action in parser._actions if action.nargs != 0 for opt in action.option_strings
    )
    args = parser.parse_args(
        _glue_values(list(sys.argv[1:] if argv is None else argv), value_flags)
    )
    if args.parent_pid is not None and args.parent_pid <= 0:
        print(
            f"sim-vehicle: error: --parent-pid {args.parent_pid}: expected a process id > 0",
            file=sys.stderr,
        )
        return 2
    try:
        cfg = config_from_args(args)
    except ValueError as e:
        print(f"sim-vehicle: error: {e}", file=sys.stderr)
        return 2
    if args.signing_key is not None:
        print(
            "sim-vehicle: warning: --signing-key puts the key on the command line, visible to "
            "other local users (ps, /proc/PID/cmdline); use --signing-key-file FILE (chmod 600)",
            file=sys.stderr,
        )
    from sim_vehicle.mavlink_server import VehicleServer

    try:
        server = VehicleServer(cfg)
    except OSError as e:
        print(f"sim-vehicle: error: --bind {args.bind}: {e.strerror}", file=sys.stderr)
        return 2
    stop = {"flag": False}

    def _stop(signum, frame) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    host, port = server.local_addr
    outs = ", ".join(f"{h}:{p}" for h, p in cfg.outs)
    print(
        f"sim-vehicle: sysid {cfg.sysid} on udp {host}:{port} -> {outs}; clock {cfg.clock.value}",
        flush=True,
    )
    # The parent named by the starter when it can: read here, os.getppid() would already be the
    # re-parented one (1) if the starter died during our start-up (about 0.2 s of imports), and
    # the vehicle would then wait for its first SIM_STEP forever.
    parent_pid = args.parent_pid if args.parent_pid is not None else started_by

    def _orphaned_and_safe() -> bool:
        """The parent is gone (we were re-parented) and the vehicle is disarmed on the ground."""
        if not args.exit_with_parent or os.getppid() == parent_pid:
            return False
        return not server.sim.autopilot.armed and server.sim.state.landed

    # what the imports and the set-up left, collected once and frozen out of the collector's
    # sight: its full collections would walk them again through the whole flight (the ground
    # station does the same, docs/performance.md)
    gc.collect()
    gc.freeze()
    try:
        server.run(lambda: stop["flag"] or _orphaned_and_safe())
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
