"""Rerun recording of a flight: the only module of the ground station that imports rerun.

The flight loop hands the sink plain numbers (SI, mission NED frame); the sink decides entity paths
and archetypes. Everything time-varying is on the ``sim_time`` timeline (the vehicle's clock, s since
its boot) and on ``wall_time``; control ticks are also on the ``tick`` sequence. The schema is
documented in docs/recording.md (and :data:`SCHEMA`, which the schema test checks).

Logging is batched: rows are buffered per entity and sent with ``send_columns`` every
``flush_every_wall_s`` of wall time (0.2 s) or ``flush_every_s`` of simulated time (5 s), whichever
comes first,
so a flight costs a few columnar sends rather than thousands of ``log`` calls; the file sink streams
to disk as it goes, so a killed flight leaves what was flushed. Every figure of ``summary.json`` is
recomputed from the recording (``replay.flight_metrics``), so its inputs are logged as float64
Scalars (points are float32 and are for display only).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from . import APPLICATION_ID, slots
from .replay import SCHEMA_VERSION

VIEWER_PORT = 9876

# Documented entity paths -> archetype (the schema test checks every one exists with this type).
SCHEMA: dict[str, str] = {
    # static
    "world": "ViewCoordinates",
    "world/scene/bs": "Points3D",
    "world/scene/bob": "Points3D",
    "world/scene/eve": "Points3D",
    "world/scene/start": "Points3D",
    "world/scene/end": "Points3D",
    "world/plan/path": "LineStrips3D",
    "mission/toml": "TextDocument",
    "mission/config": "TextDocument",
    "mission/info": "AnyValues",
    "plan/slots": "AnyValues",
    # mission start and the plan on sim_time
    "mission/t0_s": "Scalars",
    "plan/power_w": "Scalars",
    "secrecy/planned_bps_hz": "Scalars",
    "secrecy/flown_bps_hz": "Scalars",
    # telemetry records
    "world/truth/position": "Points3D",
    "world/telemetry/global_position": "Points3D",
    "world/telemetry/gps_fix": "Points3D",
    "truth/position_ned_m": "Scalars",
    "truth/velocity_ned_mps": "Scalars",
    "wind/true_ned_mps": "Scalars",
    "telemetry/global_position/rel_alt_m": "Scalars",
    "telemetry/gps/fix_type_satellites": "Scalars",
    "link/telemetry_age_s": "Scalars",
    "vehicle/armed": "Scalars",
    "vehicle/custom_mode": "Scalars",
    "vehicle/landed_state": "Scalars",
    "vehicle/events": "TextLog",
    "vehicle/statustext": "TextLog",
    # control ticks (also on the `tick` timeline)
    "tick/k": "Scalars",
    "tick/in_mission": "Scalars",
    "tick/wall_s": "Scalars",
    "tick/truth_ne_m": "Scalars",
    "reference/position_ne_m": "Scalars",
    "reference/velocity_ne_mps": "Scalars",
    "estimate/position_ned_m": "Scalars",
    "estimate/velocity_ne_mps": "Scalars",
    "estimate/covariance_ne_m2": "Scalars",
    "wind/estimated_ne_mps": "Scalars",
    "metrics/tracking_error_m": "Scalars",
    "metrics/estimate_error_m": "Scalars",
    "metrics/nees": "Scalars",
    "control/setpoint/v_north_mps": "Scalars",
    "control/setpoint/v_east_mps": "Scalars",
    "control/setpoint/v_down_mps": "Scalars",
    "control/solve_s": "Scalars",
    "control/status": "TextLog",
    "link/counters": "Scalars",
    "world/reference/position": "Points3D",
    "world/estimate/position": "Points3D",
    "world/estimate/covariance_2sigma": "LineStrips3D",
    "world/control/predicted_path": "LineStrips3D",
    # at close
    "link/final": "AnyValues",
    "recording/outcome": "AnyValues",
}
# Present only when the flight produced them (no covariance, no MPC path, no status text, ...).
OPTIONAL = {
    "world/estimate/covariance_2sigma",
    "world/control/predicted_path",
    "control/status",
    "vehicle/statustext",
    "vehicle/landed_state",
    "link/telemetry_age_s",
}
# Names of the instances of the multi-valued series (shown as the plot's legend).
SERIES_NAMES: dict[str, list[str]] = {
    "truth/position_ned_m": ["north", "east", "down"],
    "truth/velocity_ned_mps": ["north", "east", "down"],
    "wind/true_ned_mps": ["north", "east", "down"],
    "telemetry/gps/fix_type_satellites": ["fix_type", "satellites"],
    "tick/truth_ne_m": ["north", "east"],
    "reference/position_ne_m": ["north", "east"],
    "reference/velocity_ne_mps": ["north", "east"],
    "estimate/position_ned_m": ["north", "east", "down"],
    "estimate/velocity_ne_mps": ["north", "east"],
    "estimate/covariance_ne_m2": ["nn", "ne", "ee"],
    "wind/estimated_ne_mps": ["north", "east"],
    "link/counters": ["received", "sent", "lost"],
}


def _ned3(p) -> list[float]:
    return [float(p[0]), float(p[1]), float(p[2]) if len(p) > 2 else 0.0]


def default_blueprint() -> rrb.Blueprint:
    """Top-down map and 3D view of the scene, time series of tracking, secrecy, estimator, link."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(
                    name="Map (top-down)",
                    origin="/world",
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital,
                        position=[300.0, 200.0, -1500.0],  # above the scene (NED: up is -z)
                        look_target=[300.0, 200.0, 0.0],
                        eye_up=[1.0, 0.0, 0.0],  # north up
                    ),
                ),
                rrb.Spatial3DView(name="3D", origin="/world"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name="Tracking error (m)",
                    origin="/",
                    contents=["/metrics/tracking_error_m", "/metrics/estimate_error_m"],
                ),
                rrb.TimeSeriesView(
                    name="Secrecy rate (bps/Hz): planned vs flown",
                    origin="/secrecy",
                ),
                rrb.TimeSeriesView(
                    name="Estimator health",
                    origin="/",
                    contents=[
                        "/metrics/nees",
                        "/estimate/covariance_ne_m2",
                        "/wind/**",
                    ],
                ),
                rrb.TimeSeriesView(
                    name="Link and vehicle",
                    origin="/",
                    contents=[
                        "/link/counters",
                        "/link/telemetry_age_s",
                        "/vehicle/armed",
                        "/vehicle/custom_mode",
                    ],
                ),
                rrb.TextLogView(name="Events", origin="/vehicle"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )


def _viewer_listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def _viewer_sink(say) -> object | None:
    """A gRPC sink to a running viewer, or to one spawned now; None (and one line) if neither."""
    url = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
    if _viewer_listening(VIEWER_PORT):
        say(f"viewer: streaming to the viewer at 127.0.0.1:{VIEWER_PORT}")
        return rr.GrpcSink(url)
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        say(
            "viewer: no display (DISPLAY/WAYLAND_DISPLAY unset) and no viewer listening on "
            f"127.0.0.1:{VIEWER_PORT}: saving the recording only"
        )
        return None
    if shutil.which("rerun") is None:
        say("viewer: the `rerun` viewer executable is not on PATH: saving the recording only")
        return None
    try:
        rr.spawn(port=VIEWER_PORT, connect=False)
    except Exception as e:  # noqa: BLE001 - whatever the spawn fails with, the flight goes on
        say(f"viewer: could not start the Rerun viewer ({e}): saving the recording only")
        return None
    say(f"viewer: spawned a Rerun viewer on port {VIEWER_PORT}")
    return rr.GrpcSink(url)


def open_viewer(path: Path) -> str:
    """Open the Rerun viewer on a saved recording (a detached process); the line to print."""
    import subprocess

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "viewer: no display (DISPLAY/WAYLAND_DISPLAY unset): cannot open the viewer here"
    exe = shutil.which("rerun")
    if exe is None:
        return "viewer: the `rerun` viewer executable is not on PATH"
    subprocess.Popen(
        [exe, str(path)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    return f"viewer: opened {path}"


class RerunSink:
    """Writes one ``.rrd`` recording while flying; never overwrites an existing file.

    ``mission`` (a :class:`groundstation.mission.Mission`) lets the sink compute the secrecy rate
    along the flight; ``cost_s`` accumulates the wall time spent inside the sink (its own cost).
    """

    def __init__(
        self,
        path: Path,
        *,
        recording_name: str,
        viewer: bool = False,
        flush_every_s: float = 5.0,
        flush_every_wall_s: float = 0.2,
        say=print,
    ):
        path = Path(path)
        if path.exists():
            raise FileExistsError(
                f"recording {str(path)!r} exists: a recording is never overwritten"
            )
        path.touch(exist_ok=False)  # claim the name (exclusive) before rerun opens it
        self.rrd_path = path  # (not .path: that is the line-path logger)
        self._rec = rr.RecordingStream(APPLICATION_ID, make_default=False)
        sinks = [rr.FileSink(str(path))]
        self.viewer = False
        if viewer:
            grpc = _viewer_sink(say)
            if grpc is not None:
                sinks.append(grpc)
                self.viewer = True
        self._rec.set_sinks(*sinks, default_blueprint=default_blueprint())
        self._rec.send_recording_name(recording_name)
        self._rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        for entity, names in SERIES_NAMES.items():
            self._rec.log(entity, rr.SeriesLines(names=names), static=True)
        self._scalars: dict[str, list[tuple]] = defaultdict(list)
        self._points: dict[str, list[tuple]] = defaultdict(list)
        self._paths: dict[str, list[tuple]] = defaultdict(list)
        self._tick_index: list[tuple[float, float, int]] = []
        self._tick_vals: dict[str, list] = defaultdict(list)
        self._flush_every_s = flush_every_s
        self._flush_every_wall_s = flush_every_wall_s
        self._last_flush_t_s = -math.inf
        self._last_flush_wall_s = time.monotonic()
        self._mission = None
        self._plan_t_s = self._plan_power_w = None
        self._t0_s: float | None = None
        self._slot_t_s: np.ndarray | None = None
        self._next_slot = 0
        self._truth_t: list[float] = []
        self._truth_ne: list[tuple[float, float]] = []
        self._last_status: str | None = None
        self.cost_s = 0.0  # wall s spent inside the sink, all of the flight
        self.loop_cost_s = 0.0  # ... of which from the first control tick on
        self._loop_cost_at_last_tick_s = 0.0  # ... up to the last tick (the loop's own cost)
        self.ticks = 0
        self.flush_count = 0
        self.closed = False

    def _charge(self, dt_s: float) -> None:
        self.cost_s += dt_s
        if self.ticks:
            self.loop_cost_s += dt_s

    # ----------------------------------------------------------------- static scene
    def log_scene(
        self,
        *,
        nodes_m: dict[str, tuple[float, float]],
        altitude_m: float,
        plan_time_s,
        plan_position_m,
        plan_power_w,
        mission_toml: str,
        mission=None,
        n_ticks: int | None = None,
        dt_s: float | None = None,
        plan_method: str = "",
        plan_avg_secrecy_bps_hz: float = math.nan,
    ) -> None:
        """Ground nodes, the planned path at altitude and its power, the mission text and config.

        ``plan_*`` are relative to the mission start (s), mission NED metres, watts. The exact
        float64 plan and mission go in ``plan/slots`` and ``mission/config`` (JSON) for replay.
        """
        t_cpu = time.perf_counter()
        colors = {
            "bs": [80, 80, 255],
            "bob": [40, 200, 40],
            "eve": [230, 40, 40],
            "start": [200, 200, 200],
            "end": [120, 120, 120],
        }
        for name, (n, e) in nodes_m.items():
            self._rec.log(
                f"world/scene/{name}",
                rr.Points3D(
                    [[n, e, 0.0]],
                    radii=4.0,
                    colors=[colors.get(name, [255, 255, 255])],
                    labels=[name],
                ),
                static=True,
            )
        pos = np.asarray(plan_position_m, float).reshape(-1, 2)
        path = np.column_stack([pos, np.full(len(pos), -altitude_m)])
        self._rec.log(
            "world/plan/path", rr.LineStrips3D([path], colors=[[255, 200, 0]]), static=True
        )
        self._plan_t_s = np.asarray(plan_time_s, float).reshape(-1)
        self._plan_power_w = np.asarray(plan_power_w, float).reshape(-1)
        self._plan_pos_m = pos
        self._rec.log(
            "plan/slots",
            rr.AnyValues(
                time_s=self._plan_t_s,
                north_m=pos[:, 0].copy(),
                east_m=pos[:, 1].copy(),
                power_w=self._plan_power_w,
                method=plan_method,
                avg_secrecy_bps_hz=np.array([plan_avg_secrecy_bps_hz], float),
            ),
            static=True,
        )
        self._rec.log(
            "mission/toml", rr.TextDocument(mission_toml, media_type="text/plain"), static=True
        )
        self._mission = mission
        self._altitude_m = float(altitude_m)
        config = {} if mission is None else mission.to_dict()
        self._rec.log(
            "mission/config",
            rr.TextDocument(json.dumps(config, allow_nan=True), media_type="text/plain"),
            static=True,
        )
        self._rec.log(
            "mission/info",
            rr.AnyValues(
                schema_version=np.array([SCHEMA_VERSION], np.int64),
                n_ticks=np.array([-1 if n_ticks is None else n_ticks], np.int64),
                dt_s=np.array([math.nan if dt_s is None else dt_s], float),
                altitude_m=np.array([altitude_m], float),
            ),
            static=True,
        )
        self._charge(time.perf_counter() - t_cpu)

    # ----------------------------------------------------------------- the flight loop's seam
    def on_record(self, t_s: float, rec, p_ned_m) -> None:
        """One decoded telemetry record (``link.codec``), with its position in the mission frame."""
        t_cpu = time.perf_counter()
        kind = type(rec).__name__
        if kind == "Heartbeat":
            self.scalar("vehicle/armed", t_s, float(rec.armed))
            self.scalar("vehicle/custom_mode", t_s, float(rec.custom_mode))
        elif kind == "GlobalPosition":
            self.point("world/telemetry/global_position", rec.t_s, p_ned_m)
            self.scalar("telemetry/global_position/rel_alt_m", rec.t_s, rec.rel_alt_m)
            self.scalar("link/telemetry_age_s", t_s, t_s - rec.t_s)
        elif kind == "GpsFix":
            self.point("world/telemetry/gps_fix", rec.t_s, p_ned_m)
            sats = math.nan if rec.satellites is None else rec.satellites
            self.scalar("telemetry/gps/fix_type_satellites", rec.t_s, (rec.fix_type, sats))
        elif kind == "TrueState":
            self.point("world/truth/position", t_s, p_ned_m)
            self.scalar("truth/position_ned_m", t_s, p_ned_m)
            self.scalar("truth/velocity_ned_mps", t_s, rec.v_ned_mps)
            self._truth_t.append(t_s)
            self._truth_ne.append((float(p_ned_m[0]), float(p_ned_m[1])))
        elif kind == "TrueWind":
            self.scalar("wind/true_ned_mps", t_s, rec.wind_ned_mps)
        elif kind == "LandedState":
            self.scalar("vehicle/landed_state", t_s, rec.landed_state)
        elif kind == "StatusText":
            self.text("vehicle/statustext", t_s, rec.text)
        self.maybe_flush(t_s)  # take-off and landing have no ticks: records flush too
        self._charge(time.perf_counter() - t_cpu)

    def on_event(self, t_s: float, text: str) -> None:
        t_cpu = time.perf_counter()
        self.text("vehicle/events", t_s, text)
        self._charge(time.perf_counter() - t_cpu)

    def on_tick(self, tick) -> None:
        """One control tick (``flight.TickRecord``): one row of every ``tick``-aligned series."""
        t_cpu = time.perf_counter()
        t, ref, alt, k = tick.t_s, tick.ref, tick.altitude_m, tick.k
        self.ticks += 1
        if self._t0_s is None:
            self._start_mission(t - tick.t_mission_s)
        self._tick_index.append((t, time.time(), k))
        v = self._tick_vals
        truth = tick.truth_ned_m
        tn, te = (math.nan, math.nan) if truth is None else (float(truth[0]), float(truth[1]))
        est = tick.estimate
        if est is None:
            en = ee = ed = vn = ve = dn = de = math.nan
        else:
            en, ee = float(est.p_ned_m[0]), float(est.p_ned_m[1])
            ed = float(est.down_m)
            vn, ve = float(est.v_ned_mps[0]), float(est.v_ned_mps[1])
            drift = est.drift_ned_mps
            dn, de = (math.nan, math.nan) if drift is None else (float(drift[0]), float(drift[1]))
            self.point("world/estimate/position", t, [en, ee, ed], k)
        cov = None if est is None else est.covariance
        # NaN without a covariance, so every tick series has one row per tick.
        # p_n, p_e lead the EKF state (estimation.models.STATE_NAMES).
        c = np.full((2, 2), np.nan) if cov is None else np.asarray(cov, float)[:2, :2]
        nees = math.nan
        if math.isfinite(en + ee + tn + te) and np.all(np.isfinite(c)):
            if c[0, 0] > 0 and c[0, 0] * c[1, 1] - c[0, 1] * c[1, 0] > 0:
                e = np.array([en - tn, ee - te])
                nees = float(e @ np.linalg.solve(c, e))
        out = tick.control
        vc = tick.v_cmd_ned_mps
        v["tick/k"].append(k)
        v["tick/in_mission"].append(float(tick.in_mission))
        v["tick/wall_s"].append(tick.wall_s)
        v["tick/truth_ne_m"].append((tn, te))
        v["reference/position_ne_m"].append((ref[0], ref[1]))
        v["reference/velocity_ne_mps"].append((ref[2], ref[3]))
        v["estimate/position_ned_m"].append((en, ee, ed))
        v["estimate/velocity_ne_mps"].append((vn, ve))
        v["estimate/covariance_ne_m2"].append((c[0, 0], c[0, 1], c[1, 1]))
        v["wind/estimated_ne_mps"].append((dn, de))
        v["metrics/tracking_error_m"].append(math.hypot(tn - ref[0], te - ref[1]))
        v["metrics/estimate_error_m"].append(math.hypot(en - tn, ee - te))
        v["metrics/nees"].append(nees)
        v["control/setpoint/v_north_mps"].append(vc[0])
        v["control/setpoint/v_east_mps"].append(vc[1])
        v["control/setpoint/v_down_mps"].append(vc[2])
        v["control/solve_s"].append(math.nan if out is None else out.solve_s)
        v["link/counters"].append((tick.link_received, tick.link_sent, tick.link_lost))
        self.point("world/reference/position", t, [ref[0], ref[1], -alt], k)
        if cov is not None and k % 5 == 0:
            ell = slots.covariance_ellipse_ne([en, ee], c)
            if ell is not None:
                self.path(
                    "world/estimate/covariance_2sigma",
                    t,
                    np.column_stack([ell, np.full(len(ell), ed)]),
                    k,
                )
        if out is not None:
            if out.status != self._last_status:
                self.text("control/status", t, str(out.status))
                self._last_status = out.status
            if out.predicted_m is not None and k % 5 == 0:
                pm = np.asarray(out.predicted_m, float).reshape(-1, 2)
                self.path(
                    "world/control/predicted_path",
                    t,
                    np.column_stack([pm, np.full(len(pm), -alt)]),
                    k,
                )
        self.maybe_flush(t)
        self._charge(time.perf_counter() - t_cpu)
        self._loop_cost_at_last_tick_s = self.loop_cost_s

    def _start_mission(self, t0_s: float) -> None:
        """Mission start (end of take-off): the t0, the plan on the sim_time timeline."""
        self._t0_s = float(t0_s)
        self.scalar("mission/t0_s", t0_s, t0_s)
        if self._plan_t_s is None:
            return
        self._slot_t_s = self._t0_s + self._plan_t_s
        for ti, pw in zip(self._slot_t_s, self._plan_power_w, strict=True):
            self.scalar("plan/power_w", ti, pw)
        if self._mission is not None:
            planned = slots.secrecy_per_slot_bps_hz(
                self._plan_pos_m,
                self._plan_power_w,
                radio=self._mission.radio,
                scene=self._mission.scene,
                altitude_m=self._altitude_m,
            )
            for ti, r in zip(self._slot_t_s, planned, strict=True):
                self.scalar("secrecy/planned_bps_hz", ti, r)

    def _flown_slots(self) -> None:
        """Secrecy of the slots the true track now covers (true position, planned power)."""
        if self._mission is None or self._slot_t_s is None or len(self._truth_t) < 2:
            return
        from ..metrics import positions_at

        t_last = self._truth_t[-1]
        i0 = self._next_slot
        i1 = int(np.searchsorted(self._slot_t_s, t_last, side="right"))
        if i1 <= i0:
            return
        # The track from the mission start on, as replay takes it (flown_secrecy's definition).
        # Times as the recording holds them (integer ns on sim_time), so that a record stamped
        # 23.5 s belongs to a mission that started at 23.500000000000064 s, as on replay.
        tt = np.round(np.asarray(self._truth_t) * 1e9).astype(np.int64) * 1e-9
        after = tt >= round(self._t0_s * 1e9) * 1e-9
        q = positions_at(self._slot_t_s[i0:i1], tt[after], np.asarray(self._truth_ne)[after])
        rates = slots.secrecy_per_slot_bps_hz(
            q,
            self._plan_power_w[i0:i1],
            radio=self._mission.radio,
            scene=self._mission.scene,
            altitude_m=self._altitude_m,
        )
        for ti, r in zip(self._slot_t_s[i0:i1], rates, strict=True):
            self.scalar("secrecy/flown_bps_hz", ti, r)
        self._next_slot = i1

    # ----------------------------------------------------------------- buffered time series
    def scalar(self, entity: str, t_s: float, value) -> None:
        """Buffer one float64 sample (a number, or a short vector of the same units) at ``t_s``."""
        self._scalars[entity].append((t_s, time.time(), value))

    def point(self, entity: str, t_s: float, p_ned_m, k: int = -1) -> None:
        """Buffer one 3D point (mission NED, m; float32 in the recording: display only)."""
        self._points[entity].append((t_s, time.time(), _ned3(p_ned_m), k))

    def path(self, entity: str, t_s: float, path_ned_m, k: int = -1) -> None:
        """Buffer a whole path (predicted path, covariance ellipse) at one instant, (n, 3) NED m."""
        self._paths[entity].append((t_s, time.time(), np.asarray(path_ned_m, float), k))

    def text(self, entity: str, t_s: float, text: str) -> None:
        """Events (mode changes, status texts) are rare: logged at once."""
        self._rec.reset_time()
        self._rec.set_time("sim_time", duration=t_s)
        self._rec.set_time("wall_time", timestamp=time.time())
        self._rec.log(entity, rr.TextLog(text))

    def maybe_flush(self, t_s: float) -> None:
        now = time.monotonic()
        if (
            t_s - self._last_flush_t_s >= self._flush_every_s
            or now - self._last_flush_wall_s >= self._flush_every_wall_s
        ):
            self.flush()
            self._last_flush_t_s = t_s
            self._last_flush_wall_s = now

    @staticmethod
    def _indexes(rows) -> list:
        n = len(rows)
        idx = [
            rr.TimeColumn("sim_time", duration=np.fromiter((r[0] for r in rows), float, n)),
            rr.TimeColumn("wall_time", timestamp=np.fromiter((r[1] for r in rows), float, n)),
        ]
        if len(rows[0]) > 3 and rows[0][3] >= 0:
            idx.append(rr.TimeColumn("tick", sequence=np.fromiter((r[3] for r in rows), int, n)))
        return idx

    def flush(self) -> None:
        """Send every buffered row (columnar, one send per entity), then let the file sink write."""
        self.flush_count += 1
        self._flown_slots()
        if self._tick_index:
            n = len(self._tick_index)
            idx = [
                rr.TimeColumn("sim_time", duration=np.array([r[0] for r in self._tick_index])),
                rr.TimeColumn("wall_time", timestamp=np.array([r[1] for r in self._tick_index])),
                rr.TimeColumn("tick", sequence=np.array([r[2] for r in self._tick_index])),
            ]
            for entity, vals in self._tick_vals.items():
                if len(vals) != n:  # a programming error: every tick series has one row per tick
                    raise RuntimeError(f"{entity}: {len(vals)} rows for {n} ticks")
                self._rec.send_columns(
                    entity,
                    indexes=idx,
                    columns=rr.Scalars.columns(scalars=np.asarray(vals, float)),
                )
                vals.clear()
            self._tick_index.clear()
        for entity, rows in self._scalars.items():
            if rows:
                v = np.asarray([r[2] for r in rows], float)
                self._rec.send_columns(
                    entity, indexes=self._indexes(rows), columns=rr.Scalars.columns(scalars=v)
                )
                rows.clear()
        for entity, rows in self._points.items():
            if rows:
                xyz = np.array([r[2] for r in rows])
                self._rec.send_columns(
                    entity,
                    indexes=self._indexes(rows),
                    columns=rr.Points3D.columns(positions=xyz),
                )
                rows.clear()
        for entity, rows in self._paths.items():
            if rows:
                self._rec.send_columns(
                    entity,
                    indexes=self._indexes(rows),
                    columns=rr.LineStrips3D.columns(strips=[r[2] for r in rows]),
                )
                rows.clear()

    def close(
        self,
        *,
        link_stats=None,
        status: str = "",
        reason: str = "",
        wall_s: float = math.nan,
        sim_s: float = math.nan,
    ) -> None:
        """Flush, log the link's final counters and the flight's outcome, close the file."""
        if self.closed:
            return
        t_cpu = time.perf_counter()
        self.flush()
        if link_stats is not None:
            self._rec.log(
                "link/final",
                rr.AnyValues(
                    received_total=np.array([link_stats.received_total], np.int64),
                    sent_total=np.array([sum(link_stats.sent.values())], np.int64),
                    lost=np.array([link_stats.lost], np.int64),
                    bad_frames=np.array([getattr(link_stats, "bad_frames", 0)], np.int64),
                    received_by_type=json.dumps(dict(sorted(link_stats.received.items()))),
                    sent_by_type=json.dumps(dict(sorted(link_stats.sent.items()))),
                ),
                static=True,
            )
        self._charge(time.perf_counter() - t_cpu)
        self._rec.log(
            "recording/outcome",
            rr.AnyValues(
                status=status,
                reason=reason,
                wall_s=np.array([wall_s], float),
                sim_s=np.array([sim_s], float),
                sink_cost_s=np.array([self.cost_s], float),
                sink_loop_cost_s=np.array([self._loop_cost_at_last_tick_s], float),
                ticks=np.array([self.ticks], np.int64),
            ),
            static=True,
        )
        self._rec.flush(timeout_sec=10.0)
        self._rec.disconnect()
        self.closed = True
