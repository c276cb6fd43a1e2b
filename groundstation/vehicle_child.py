"""``sim-vehicle`` as the flight's child process: its command line from the mission, started
and reaped. Standard library only (with the mission and the frame): ``fly`` starts the child
before it plans, so that the vehicle boots while the plan is computed.

How the child is started is the caller's choice (``VehicleProcess(..., starter=...)``, ``fly
--vehicle-start``): :func:`start_subprocess`, a new interpreter running ``python -m
sim_vehicle`` (the default), or :class:`ForkedVehicle`, the same program
(``sim_vehicle.cli.main``) in a child forked from this process by ``multiprocessing``, for a
process that has the vehicle program imported already (a sweep's flight, forked from its
worker's preloaded forkserver: groundstation/sweep/runner.py). Either way the vehicle is a
process of its own, a child of the flight, in its own session."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, TYPE_CHECKING, Protocol

from .interrupts import deferred_interrupt

if TYPE_CHECKING:
    from .frames import LocalFrame
    from .mission import Mission


# ------------------------------------------------------------------------------ the vehicle child
def vehicle_params(m: Mission) -> list[str]:
    """Mission sections -> the simulated vehicle's parameters (ArduPilot SITL names).

    ``vehicle.flavour = "arducopter"``: ArduCopter's GUIDED shaping and velocity PID and its
    stock limits (the velocity_gain_per_s / drag_per_s of the mission describe the response the
    ground station models, jerk / accel for ArduCopter, not the child's PID).
    ``vehicle.flavour = "px4"``: the simulator's parameters (SIM_*) and PX4's names for the
    limits it flies by (MPC_XY_VEL_MAX, MPC_TILTMAX_AIR, MPC_Z_V_AUTO_UP at the mission's values;
    the child runs ``--flavour px4``, ``VehicleProcess``).
    ``estimation.gps_stamp = "received"``: GPS_RAW_INT stamped on delivery, as ArduPilot does."""
    v, w, s = m.vehicle, m.wind, m.sensors
    stamp = [f"SIM_GPS1_STAMP={int(m.estimation.gps_stamp == 'received')}"]
    environment = [
        f"SIM_WIND_SPD={w.speed_mps}",
        f"SIM_WIND_DIR={w.from_deg}",
        f"SIM_WIND_TURB={w.turbulence_mps}",
        f"SIM_GPS1_NOISE={s.gps_noise_m}",
        f"SIM_GPS1_HZ={s.gps_rate_hz}",
        f"SIM_GPS1_LAG_MS={round(s.gps_lag_s * 1e3)}",
    ]
    if v.flavour == "px4":
        return [
            *environment,  # the frame's drag is PX4's own (SIH_KDV), as on the SITL
            *link_params(m),
            *(stamp if m.estimation.gps_stamp == "received" else []),
            f"MPC_XY_VEL_MAX={v.command_limit_mps:g}",
            "MPC_TILTMAX_AIR=45",  # PX4's default
            f"MPC_Z_V_AUTO_UP={max(v.climb_mps, 3.0):g}",  # PX4's default 3 m/s, or the climb
        ]
    common = [*environment, f"WPNAV_ACCEL={v.accel_max_mps2 * 100:g}", *link_params(m)]
    if v.flavour == "arducopter":
        return [
            *common,
            *stamp,
            "SIM_GUID_SHAPE=1",
            f"PSC_JERK_XY={m.control.jerk_mps3:g}",
            "PSC_VELXY_P=2",  # ArduCopter's PID (copter.parm defaults)
            "PSC_VELXY_I=1",
            "ANGLE_MAX=3000",
            # ArduPilot SITL's frame drag (SIM_Frame.cpp's default model fitted as linear +
            # quadratic per body axis; docs/vehicle.md "ArduCopter flavour in the wind") and its
            # square-law wind profile below 60 m
            "SIM_DRAG_COEF=0.264",
            "SIM_DRAG_QUAD=0.0276",
            "SIM_WIND_T=0",
            "SIM_PSC_AC=1",  # ArduCopter's limit_accel_xy and AC_PID_2D anti-windup
            "WP_YAW_BEHAVIOR=2",  # faces the direction of travel (ArduCopter's default)
            "SIM_VEL_MAX=50",  # ArduCopter clamps no GUIDED velocity: its frame limits it
            f"WPNAV_SPEED_UP={v.climb_mps * 100:g}",
            "WPNAV_SPEED_DN=150",
        ]
    return [
        *common,
        f"SIM_DRAG_COEF={v.drag_per_s}",
        f"SIM_VEL_MAX={v.command_limit_mps}",
        f"PSC_VELXY_P={v.velocity_gain_per_s}",
        *(stamp if m.estimation.gps_stamp == "received" else []),
    ]


def link_params(m: Mission) -> list[str]:
    """``[link]`` and the GPS outage -> sim-vehicle's SIM_LINK_* / SIM_GPS1_OUT_* (only those
    set: a clean mission passes none)."""
    ln, s = m.link, m.sensors
    pairs = (
        ("SIM_LINK_LOSS", ln.loss_pct),
        ("SIM_LINK_LAT_MS", ln.latency_ms),
        ("SIM_LINK_JIT_MS", ln.jitter_ms),
        ("SIM_LINK_DUP", ln.dup_pct),
        ("SIM_LINK_REORD", ln.reorder_pct),
        ("SIM_LINK_OUT_T", ln.outage_start_s),
        ("SIM_LINK_OUT_S", ln.outage_s),
        ("SIM_LINK_SEED", ln.seed),
        ("SIM_GPS1_OUT_T", s.gps_outage_start_s),
        ("SIM_GPS1_OUT_S", s.gps_outage_s),
    )
    return [f"{name}={value:g}" for name, value in pairs if value]


LOCKSTEP_TIMEOUT_LONG_S = 30.0
"""The child vehicle's wall-time lockstep timeout when the ground station may legitimately wait
longer than the vehicle's default 2 s between SIM_STEPs: a replan at its splice tick, or command
retries over a lossy ``[link]``."""


LOCKSTEP_TIMEOUT_PLAN_S = 300.0
"""The child vehicle's lockstep timeout while the ground station plans the whole mission in the
wind it learnt before the mission (``planner.wind = "learned"``)."""

VEHICLE_PROGRAM = (sys.executable, "-m", "sim_vehicle")
"""The start of the child's command line; its flags follow."""

VEHICLE_MODULES = (
    "sim_vehicle.cli",
    "sim_vehicle.config",
    "sim_vehicle.mavlink_server",
    "sim_vehicle.simulation",
)
"""What ``sim_vehicle.cli.main`` imports once its flags are parsed: the modules a process
preloads to fork vehicles warm (the sweep's forkserver)."""


class Child(Protocol):
    """The part of ``subprocess.Popen``'s object that :class:`VehicleProcess` uses."""

    pid: int
    returncode: int | None

    def poll(self) -> int | None: ...
    def wait(self, timeout: float | None = None) -> int: ...
    def send_signal(self, sig: int) -> None: ...
    def kill(self) -> None: ...


class VehicleStarter(Protocol):
    def __call__(self, cmd: list[str], log: IO) -> Child: ...


def start_subprocess(cmd: list[str], log: IO) -> subprocess.Popen:
    """``cmd`` as a new interpreter, in its own session (a Ctrl-C in the terminal reaches the
    ground station, which lands it), stdin from /dev/null, stdout and stderr to ``log``."""
    return subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


class ForkedVehicle:
    """``cmd`` (``VEHICLE_PROGRAM`` + flags) as ``sim_vehicle.cli.main(flags)`` in a child that
    ``multiprocessing``'s fork context forks from this process: what :func:`start_subprocess`
    gives the child (its own session, stdin from /dev/null, stdout and stderr to ``log``, SIGINT
    and SIGTERM as a fresh interpreter has them), without a new interpreter's start and imports
    when this process has imported ``VEHICLE_MODULES``. Its ``--parent-pid`` is this process,
    its parent, as with ``Popen``."""

    def __init__(self, cmd: list[str], log: IO):
        if tuple(cmd[: len(VEHICLE_PROGRAM)]) != VEHICLE_PROGRAM:
            raise ValueError(f"not the vehicle program: {cmd[:3]}")
        self.args = list(cmd)
        flags = self.args[len(VEHICLE_PROGRAM) :]
        context = multiprocessing.get_context("fork")
        ready, child_ready = context.Pipe(duplex=False)
        self.process = context.Process(
            target=_run_forked_vehicle, args=(flags, log.fileno(), child_ready), name="sim-vehicle"
        )
        self.process.start()
        child_ready.close()
        with contextlib.suppress(EOFError), ready:  # as Popen: back once it has its session
            ready.recv()
        self.pid = self.process.pid

    @property
    def returncode(self) -> int | None:
        return self.process.exitcode

    def poll(self) -> int | None:
        return self.process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self.process.join(timeout)
        if self.process.exitcode is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self.process.exitcode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def as_new_process(log_fd: int) -> None:
    """Set up a forked child as ``start_subprocess`` starts one: its own session, SIGINT and
    SIGTERM as a fresh interpreter has them (the parent may hold SIGINT deferred, or ignore it),
    stdout and stderr (line-buffered) to ``log_fd``; stdin is /dev/null (``multiprocessing``)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.setsid()
    os.dup2(log_fd, 1)
    os.dup2(log_fd, 2)
    sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115 - the process's own
    sys.stderr = open(2, "w", buffering=1, closefd=False, errors="backslashreplace")  # noqa: SIM115


def _run_forked_vehicle(flags: list[str], log_fd: int, ready) -> None:
    """The forked child: set up as a new interpreter would be, then the vehicle program."""
    as_new_process(log_fd)
    with contextlib.suppress(OSError):  # ps and top show it as the vehicle (Linux)
        Path("/proc/self/comm").write_text("sim-vehicle")
    ready.send(True)
    ready.close()
    from sim_vehicle.cli import main

    sys.exit(main(flags))


VEHICLE_STARTERS: dict[str, VehicleStarter] = {
    "subprocess": start_subprocess,
    "fork": ForkedVehicle,
}
"""``fly --vehicle-start``'s choices."""


class VehicleProcess:
    """``sim-vehicle`` as a child process for one flight: started on entry (by ``starter``),
    reaped on exit (SIGINT, then SIGKILL after 5 s); ``exit_code`` afterwards."""

    def __init__(
        self,
        m: Mission,
        frame: LocalFrame,
        *,
        port: int,
        pacing,
        speedup: float,
        log_path: Path,
        signing_key_file: Path | None = None,
        starter: VehicleStarter = start_subprocess,
        sih_port: int | None = None,
    ):
        clock = getattr(pacing, "value", pacing)  # a flight.Pacing or its name
        home = frame.to_geodetic(m.scene.start_m[0], m.scene.start_m[1], 0.0)
        self.cmd = [
            *VEHICLE_PROGRAM,
            "--out",
            f"127.0.0.1:{port}",
            "--home",
            f"{home[0]:.9f},{home[1]:.9f},{home[2]:.3f},0",
            "--clock",
            clock,
            "--seed",
            str(m.wind.seed),
            "--exit-with-parent",
            "--parent-pid",
            str(os.getpid()),
        ]
        if clock == "speedup":
            self.cmd += ["--speedup", f"{speedup:g}"]
        if m.vehicle.flavour == "arducopter":  # what a ground station notices (docs/vehicle.md)
            self.cmd += ["--streams", "requested", "--boot", "arducopter"]
        elif m.vehicle.flavour == "px4":  # PX4's heartbeat, modes, streams (docs/vehicle.md)
            self.cmd += ["--flavour", "px4"]
            if sih_port is not None:
                self.cmd += ["--sih-out", f"127.0.0.1:{sih_port}"]
        elif clock == "lockstep":
            # only the streams the pre-flight asks for: not ATTITUDE, LOCAL_POSITION_NED and
            # POSITION_TARGET_LOCAL_NED, which the loop never reads (40 % of the messages; the
            # flight is the same, docs/performance.md)
            self.cmd += ["--streams", "requested"]
        if clock == "lockstep" and m.planner.wind == "learned":
            # the loop waits for the plan in the learned wind (flight/wind_step.py): a full
            # plan, up to ~90 s of wall time on a loaded 2-core machine
            self.cmd += ["--lockstep-timeout", f"{LOCKSTEP_TIMEOUT_PLAN_S:g}"]
        elif clock == "lockstep" and (m.planner.replan or m.link.loss_pct > 0):
            # the loop may wait for a replan at its splice tick (flight.replanning): longer than
            # the vehicle's default 2 s without SIM_STEP before it falls back to real time;
            # over a lossy [link] the pre-flight's command retries wait as long (docs/links.md)
            self.cmd += ["--lockstep-timeout", f"{LOCKSTEP_TIMEOUT_LONG_S:g}"]
        for p in vehicle_params(m):
            self.cmd += ["--param", p]
        if signing_key_file is not None:  # the file, never the key, on the child's command line
            self.cmd += ["--signing-key-file", str(signing_key_file)]
        self.log_path = log_path
        self.starter = starter
        self.proc: Child | None = None
        self.exit_code: int | None = None

    def __enter__(self) -> VehicleProcess:
        return self.start()

    def start(self) -> VehicleProcess:
        """Start the child (once: a child started early is only reaped on exit).

        A Ctrl-C (SIGINT) that arrives while the child is being started is held until
        ``self.proc`` is set, then the child is reaped and the interrupt raised: interrupted
        inside ``Popen``, the child would run on with nothing left to reap it (in its own
        session, nothing else signals it). So once this returns the caller owns a running
        child, and if it raises there is none."""
        if self.proc is not None:
            return self
        try:
            with deferred_interrupt(), open(self.log_path, "w") as out:  # the child has a copy
                self.proc = self.starter(self.cmd, out)
        except KeyboardInterrupt:
            self.exit_code = self.reap()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.exit_code = self.reap()

    def reap(self) -> int | None:
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode


def new_run_dir(log_dir: Path, name: str) -> Path:
    """``log_dir/<name>-<UTC timestamp>``, created exclusively: an existing run is never touched."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    log_dir.mkdir(parents=True, exist_ok=True)
    for i in range(1000):
        d = log_dir / (f"{name}-{stamp}" if i == 0 else f"{name}-{stamp}-{i}")
        try:
            d.mkdir()
            return d
        except FileExistsError:
            continue
    raise FileExistsError(f"{log_dir}: cannot create a fresh run directory for {name}")


def mission_frame(m: Mission) -> LocalFrame:
    """The mission's local NED frame (its origin)."""
    from .frames import LocalFrame

    o = m.origin
    return LocalFrame(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)


@dataclass
class ChildVehicle:
    """The child vehicle and what it was started with: the run directory (removed unless the
    flight starts: ``flying``), the UDP socket the link adopts (so none of its messages is lost)."""

    run_dir: Path
    sock: object = None  # socket.socket
    vehicle: VehicleProcess | None = None
    flying: bool = False
    truth_port: int | None = None  # the PX4 flavour's SIH display link (``--sih-out``)


def start_child(
    boot: contextlib.ExitStack,
    m: Mission,
    *,
    log_dir: Path,
    pacing: str,
    speedup: float,
    key_file: tuple[Path | None, Callable[[], None]],
    vehicle_start: str = "subprocess",
) -> ChildVehicle:
    """The child vehicle, started before the plan is computed (it boots meanwhile and waits at
    t = 0 for its first SIM_STEP; in real time it idles on the ground). ``boot`` undoes all of
    it, the run directory included, unless the flight starts; ``key_file``: the signing key
    file the child reads and what removes it once the child has exited; ``vehicle_start``: a
    key of ``VEHICLE_STARTERS`` (a new interpreter, or a fork of this process)."""
    from .link.udp import reserve_udp_port

    child = ChildVehicle(new_run_dir(log_dir, m.name))
    boot.callback(lambda: child.flying or shutil.rmtree(child.run_dir, ignore_errors=True))
    child.sock = reserve_udp_port()
    boot.callback(child.sock.close)
    path, remove_key_file = key_file
    boot.callback(remove_key_file)  # once the child has exited (unwound after it)
    run_dir = child.run_dir
    if m.vehicle.flavour == "px4":  # its truth on a link of its own, as PX4 SITL's SIH
        probe = reserve_udp_port()
        child.truth_port = probe.getsockname()[1]
        probe.close()  # the ground station's truth listener binds it (flight/autopilots/px4.py)
    child.vehicle = VehicleProcess(
        m,
        mission_frame(m),
        port=child.sock.getsockname()[1],
        pacing=pacing,
        speedup=speedup,
        log_path=run_dir / "vehicle.log",
        signing_key_file=path,
        starter=VEHICLE_STARTERS[vehicle_start],
        sih_port=child.truth_port,
    )
    boot.push(child.vehicle)  # reaped on exit: registered before it starts, never unreaped
    child.vehicle.start()
    return child
