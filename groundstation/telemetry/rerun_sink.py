"""Rerun recording of a flight: the module of the ground station that writes recordings.

The flight loop hands the sink plain numbers (SI, mission NED frame); the sink decides entity paths
and archetypes. Everything time-varying is on the ``sim_time`` timeline (the vehicle's clock, s since
its boot) and on ``wall_time``; control ticks are also on the ``tick`` sequence. The schema is
documented in docs/recording.md (and :data:`SCHEMA`, which the schema test checks); what the
viewer shows first is :mod:`.blueprint`.

Times are kept as the recording stores them, integer nanoseconds of ``sim_time``, from the moment
they enter the sink: the live secrecy and NEES series are computed by the same functions
(:mod:`groundstation.metrics`) on the same numbers as replay, so they agree exactly.

Logging is batched: rows are buffered per entity and sent with ``send_columns`` every
``flush_every_wall_s`` of wall time (1 s for a file; 0.2 s with a live viewer, which shows what
was sent) or ``flush_every_s`` of simulated time (60 s), whichever comes first, so a flight costs
a few columnar sends rather than thousands of ``log`` calls (each send has a fixed cost, about
0.25 ms per entity: fewer, larger flushes are cheaper); the file sink streams to disk as it
goes, so a killed flight leaves what was flushed. Every figure of
``summary.json`` is recomputed from the recording (``replay.flight_metrics``), so its inputs are
logged as float64 Scalars (points are float32 and are for display only).
"""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict, deque
from pathlib import Path

import numpy as np
import rerun as rr

from .. import metrics
from ..link import codec
from . import APPLICATION_ID, blueprint, slots
from .replay import SCHEMA_VERSION
from .viewer import find_rerun, has_display, listening

VIEWER_PORT = 9876
FLUSH_EVERY_WALL_S = 1.0  # wall s between flushes when only a file is written
VIEWER_FLUSH_EVERY_WALL_S = 0.2  # ... with a live viewer, which shows what was sent
FLUSH_EVERY_S = 60.0  # simulated s between flushes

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
    "map/scene/bs": "Points2D",
    "map/scene/bob": "Points2D",
    "map/scene/eve": "Points2D",
    "map/scene/start": "Points2D",
    "map/scene/end": "Points2D",
    "map/scene/eve_discs": "LineStrips2D",  # each eavesdropper's disc of possible positions
    "world/scene/eve_discs": "LineStrips3D",
    "map/plan/path": "LineStrips2D",
    "map/legend": "LineStrips2D",
    "mission/toml": "TextDocument",
    "mission/config": "TextDocument",
    "mission/info": "AnyValues",
    "plan/slots": "AnyValues",
    # mission start and the plan on sim_time (each slot logged when the flight reaches it)
    "mission/t0_s": "Scalars",
    "plan/power_w": "Scalars",
    "secrecy/planned_bps_hz": "Scalars",
    "secrecy/flown_bps_hz": "Scalars",
    # telemetry records
    "world/truth/position": "Points3D",
    "world/telemetry/global_position": "Points3D",
    "world/telemetry/gps_fix": "Points3D",
    "map/gps/fixes": "Points2D",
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
    "estimate/position_sigma_ne_m": "Scalars",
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
    "link/rate_hz": "Scalars",
    "world/reference/position": "Points3D",
    "world/estimate/position": "Points3D",
    "world/estimate/covariance_2sigma": "LineStrips3D",
    "world/control/predicted_path": "LineStrips3D",
    "map/truth/trail": "LineStrips2D",
    "map/truth/position": "Points2D",
    "map/truth/path": "LineStrips2D",
    "map/estimate/trail": "LineStrips2D",
    "map/estimate/position": "Points2D",
    "map/estimate/covariance_2sigma": "LineStrips2D",
    "map/reference/position": "Points2D",
    "map/control/predicted_path": "LineStrips2D",
    "map/plan/replan": "LineStrips2D",
    "world/plan/replan": "LineStrips3D",
    # at close
    "link/final": "AnyValues",
    "recording/outcome": "AnyValues",
}
# Present only when the flight produced them (no covariance, no MPC path, no status text, ...).
OPTIONAL = {
    "world/estimate/covariance_2sigma",
    "world/control/predicted_path",
    "map/estimate/covariance_2sigma",
    "map/control/predicted_path",
    "map/plan/replan",  # only when a replan was applied
    "world/plan/replan",
    "map/truth/path",
    "control/status",
    "vehicle/statustext",
    "vehicle/landed_state",
    "link/telemetry_age_s",
}
RATE_WINDOW_S = 1.0  # link/rate_hz: counter differences over the last second of ticks
SETTLE_MARGIN_S = 5.0  # the plots' window: the mission, plus this much on either side


def _ns(t_s: float) -> int:
    """A time on ``sim_time`` as the recording stores it (integer nanoseconds)."""
    return round(float(t_s) * 1e9)


def _ned3(p) -> list[float]:
    return [float(p[0]), float(p[1]), float(p[2]) if len(p) > 2 else 0.0]


def _viewer_sink(say) -> object | None:
    """A gRPC sink to a running viewer, or to one spawned now; None (and one line) if neither."""
    url = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
    if listening(VIEWER_PORT):
        say(f"viewer: streaming to the viewer at 127.0.0.1:{VIEWER_PORT}")
        return rr.GrpcSink(url)
    if not has_display():
        say(
            "viewer: no display (DISPLAY/WAYLAND_DISPLAY unset) and no viewer listening on "
            f"127.0.0.1:{VIEWER_PORT}: saving the recording only (replay it with "
            "`groundstation replay RECORDING --web`)"
        )
        return None
    exe = find_rerun()
    if exe is None:
        say("viewer: the rerun viewer is not installed: saving the recording only")
        return None
    try:
        rr.spawn(port=VIEWER_PORT, connect=False, executable_path=exe)
    except Exception as e:  # noqa: BLE001 - whatever the spawn fails with, the flight goes on
        say(f"viewer: could not start the Rerun viewer ({e}): saving the recording only")
        return None
    say(f"viewer: spawned a Rerun viewer on port {VIEWER_PORT}")
    return rr.GrpcSink(url)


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
        flush_every_s: float = FLUSH_EVERY_S,
        flush_every_wall_s: float | None = None,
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
        self._rec.set_sinks(*sinks)
        self._rec.send_recording_name(recording_name)
        self._rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        for entity, style in blueprint.series_styles():
            self._rec.log(entity, style, static=True)
        for entity, style in blueprint.entity_styles():
            self._rec.log(entity, style, static=True)
        # entity -> rows (t_ns, wall_s, k, value); kind decides the archetype at flush
        self._rows: dict[tuple[str, str], list[tuple]] = defaultdict(list)
        self._tick_index: list[tuple[int, float, int]] = []
        self._nees_inputs: list[tuple[float, float]] = []  # estimate - truth, per buffered tick
        self._tick_vals: dict[str, list] = defaultdict(list)
        self._flush_every_s = flush_every_s
        if flush_every_wall_s is None:
            flush_every_wall_s = VIEWER_FLUSH_EVERY_WALL_S if self.viewer else FLUSH_EVERY_WALL_S
        self._flush_every_wall_s = flush_every_wall_s
        self._last_flush_t_s = -math.inf
        self._last_flush_wall_s = time.monotonic()
        self._mission = None
        self._plan_t_s = self._plan_power_w = self._plan_pos_m = None
        self._planned_bps_hz: np.ndarray | None = None
        self.replans = 0  # applied in-flight replans (on_plan)
        self._altitude_m = math.nan
        self._duration_s = math.nan
        self._bounds_en_m = None
        self._eye = None
        self._t0_ns: int | None = None
        self._slot_t_s: np.ndarray | None = None
        self._next_flown_slot = 0
        self._next_planned_slot = 0
        self._truth_t: list[float] = []  # s, from integer ns (as replay reads them)
        self._truth_ne: list[tuple[float, float]] = []
        self._last_tick_t_s = -math.inf
        self._last_status: str | None = None
        self._prev_map: dict[str, list[float]] = {}  # trail entity -> last map point
        self._counters: deque = deque()  # (t_s, received, sent, lost) of the last second
        self.cost_s = 0.0  # wall s spent inside the sink, all of the flight
        self.loop_cost_s = 0.0  # ... of which from the first control tick on
        self._loop_cost_at_last_tick_s = 0.0  # ... up to the last tick (the loop's own cost)
        self.ticks = 0
        self.flush_count = 0
        self.closed = False

    @property
    def loop_cost_to_last_tick_s(self) -> float:
        """Wall s spent inside the sink from the first control tick to the last."""
        return self._loop_cost_at_last_tick_s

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
        for name, (n, e) in nodes_m.items():
            label, colour = blueprint.NODE_STYLE.get(name, (name, blueprint.DARK))
            self._rec.log(
                f"world/scene/{name}",
                rr.Points3D([[n, e, 0.0]], radii=4.0, colors=[colour], labels=[label]),
                static=True,
            )
            self._rec.log(
                f"map/scene/{name}",
                rr.Points2D(
                    [blueprint.en_of(n, e)],
                    radii=blueprint.ui(5.0 if name in ("bs", "bob", "eve") else 3.5),
                    colors=[colour],
                    labels=[label],
                    show_labels=True,
                    draw_order=30.0,
                ),
                static=True,
            )
        if mission is not None:
            self._log_eve_discs(mission.scene)
        pos = np.asarray(plan_position_m, float).reshape(-1, 2)
        path = np.column_stack([pos, np.full(len(pos), -altitude_m)])
        self._rec.log(
            "world/plan/path",
            rr.LineStrips3D([path], colors=[blueprint.ORANGE], radii=blueprint.ui(2.0)),
            static=True,
        )
        self._rec.log(
            "map/plan/path",
            rr.LineStrips2D(
                [[blueprint.en_of(n, e) for n, e in pos]],
                colors=[blueprint.ORANGE],
                radii=blueprint.ui(1.8),
                draw_order=23.0,  # over the flown trail (22), under the estimate (24)
            ),
            static=True,
        )
        self._plan_t_s = np.asarray(plan_time_s, float).reshape(-1)
        self._plan_power_w = np.asarray(plan_power_w, float).reshape(-1)
        self._plan_pos_m = pos
        self._plan_label = (plan_method, float(plan_avg_secrecy_bps_hz))
        self._log_plan_slots()
        self._rec.log(
            "mission/toml", rr.TextDocument(mission_toml, media_type="text/plain"), static=True
        )
        self._mission = mission
        self._altitude_m = float(altitude_m)
        if n_ticks is not None and dt_s is not None:
            self._duration_s = n_ticks * dt_s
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
        self._update_planned_secrecy()
        self._fit_views(nodes_m, pos, altitude_m)
        self._show_live()
        self._charge(time.perf_counter() - t_cpu)

    def _log_plan_slots(self) -> None:
        """The exact float64 plan flown (static ``plan/slots``, what replay computes with); logged
        again when a replan is spliced in, so the recording holds the plan actually flown."""
        pos = self._plan_pos_m
        method, avg = self._plan_label
        self._rec.log(
            "plan/slots",
            rr.AnyValues(
                time_s=self._plan_t_s,
                north_m=pos[:, 0].copy(),
                east_m=pos[:, 1].copy(),
                power_w=self._plan_power_w,
                method=method,
                avg_secrecy_bps_hz=np.array([avg], float),
                replans=np.array([self.replans], np.int64),
            ),
            static=True,
        )

    def _update_planned_secrecy(self) -> None:
        if self._mission is not None:
            self._planned_bps_hz = metrics.slot_secrecy_bps_hz(
                self._plan_pos_m, self._plan_power_w, radio=self._mission.radio,
                scene=self._mission.scene, altitude_m=self._altitude_m,
            )  # fmt: skip

    def on_plan(self, t_s: float, from_slot: int, position_m, power_w) -> None:
        """A replan spliced in (``flight.replanning``): from slot ``from_slot`` on the plan flown
        is ``position_m`` (M, 2) mission NED m with ``power_w`` (M,) W. ``plan/slots`` is logged
        again with the spliced plan (so replay's flown secrecy uses the power actually flown), the
        per-slot planned secrecy follows it from there, and the new remainder is drawn at ``t_s``
        (``map/plan/replan``, ``world/plan/replan``). ``plan_avg_secrecy_bps_hz`` stays the
        original plan's promise."""
        if self._plan_pos_m is None:
            return
        t_cpu = time.perf_counter()
        j = int(from_slot)
        pos, w = self._plan_pos_m.copy(), self._plan_power_w.copy()
        pos[j:] = np.asarray(position_m, float).reshape(-1, 2)
        w[j:] = np.asarray(power_w, float).reshape(-1)
        self._plan_pos_m, self._plan_power_w = pos, w
        self.replans += 1
        self._log_plan_slots()
        self._update_planned_secrecy()
        rem = pos[j:]
        self.path2("map/plan/replan", t_s, rem)
        self.path(
            "world/plan/replan", t_s, np.column_stack([rem, np.full(len(rem), -self._altitude_m)])
        )
        self._charge(time.perf_counter() - t_cpu)

    def _log_eve_discs(self, scene) -> None:
        """Each eavesdropper's disc of possible positions on the ground (``scene.eve``), a circle
        on the map and in 3D, labelled; a radius-0 suspect (a known point) is a point; the
        first one's centre is also ``*/scene/eve``."""
        strips, labels, strips3 = [], [], []
        for i, disc in enumerate(scene.eve):
            n0, e0 = disc.position_m
            phi = np.linspace(0.0, 2.0 * np.pi, 65)
            ring = np.column_stack(
                [n0 + disc.radius_m * np.cos(phi), e0 + disc.radius_m * np.sin(phi)]
            )
            strips.append([blueprint.en_of(n, e) for n, e in ring])
            strips3.append(np.column_stack([ring, np.zeros(len(ring))]))
            labels.append(f"Eve {i + 1} (within {disc.radius_m:g} m)")
        red = blueprint.NODE_STYLE["eve"][1]
        self._rec.log(
            "map/scene/eve_discs",
            rr.LineStrips2D(
                strips,
                colors=[red] * len(strips),
                radii=blueprint.ui(1.5),
                labels=labels,
                show_labels=True,
                draw_order=29.0,
            ),
            static=True,
        )
        self._rec.log(
            "world/scene/eve_discs",
            rr.LineStrips3D(strips3, colors=[red] * len(strips3), radii=blueprint.ui(1.5)),
            static=True,
        )

    def _fit_views(self, nodes_m, plan_m, altitude_m: float) -> None:
        """The map's bounds (every node and the plan, 12 % margin, a legend strip) and 3D eye."""
        pts = np.vstack([np.asarray(list(nodes_m.values()), float).reshape(-1, 2), plan_m])
        n0, e0 = pts.min(axis=0)
        n1, e1 = pts.max(axis=0)
        span = max(n1 - n0, e1 - e0, 50.0)
        m = 0.12 * span
        n0, n1, e0, e1 = n0 - m, n1 + m, e0 - m, e1 + m
        # The legend: short strips in a column left of the scene, from the top (north); a label
        # is centred on its strip, so the strips sit a label's half-width inside the column.
        legend_w = 0.44 * span
        x0 = e0 - legend_w
        step = 0.055 * span
        strips, colours, labels, radii = [], [], [], []
        for i, (label, colour, width) in enumerate(blueprint.LEGEND):
            y = -(n1 - (i + 0.6) * step)
            strips.append([[x0 + 0.17 * span, y], [x0 + 0.27 * span, y]])
            colours.append(colour)
            labels.append(label)
            radii.append(width)
        self._rec.log(
            "map/legend",
            rr.LineStrips2D(
                strips, colors=colours, labels=labels, radii=rr.Radius.ui_points(radii),
                show_labels=True,
            ),
            static=True,
        )  # fmt: skip
        self._bounds_en_m = ((x0, e1), (n0, n1))
        c = [(n0 + n1) / 2, (e0 + e1) / 2, -altitude_m / 2]
        # from the south-west, above: every node and the flight level in frame
        self._eye = ([c[0] - 1.1 * span, c[1] - 0.9 * span, -0.9 * span - altitude_m], c)

    def _show_live(self) -> None:
        """Send the layout known now to a live viewer (the map once the scene is known, the plots'
        window once the mission starts).

        Only with a live viewer: the blueprints go to the file too, and a viewer loading a file
        re-activates all of its blueprints when the stream ends, in no fixed order (rerun-io/rerun
        issue 5584; seen here as a web viewer showing the first layout, its plots following the
        cursor past the flight's data). A file-only recording holds one blueprint, sent at close.
        """
        if self.viewer:
            self._rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)

    def blueprint(self):
        """The blueprint for what is known now (scene bounds; the mission window once started)."""
        window = None
        if self._t0_ns is not None:
            t0 = self._t0_ns * 1e-9
            end = t0 + (self._duration_s if math.isfinite(self._duration_s) else 60.0)
            if self._last_tick_t_s > end:
                end = self._last_tick_t_s  # the settling on the end point is part of the story
            window = (t0 - SETTLE_MARGIN_S, end + SETTLE_MARGIN_S)
        return blueprint.default_blueprint(
            bounds_en_m=self._bounds_en_m, window_s=window, eye=self._eye
        )

    # ----------------------------------------------------------------- the flight loop's seam
    def on_record(self, t_s: float, rec, p_ned_m) -> None:
        """One decoded telemetry record (``link.codec``), with its position in the mission frame."""
        t_cpu = time.perf_counter()
        handler = self._RECORDS.get(type(rec))
        if handler is not None:
            handler(self, t_s, rec, p_ned_m)
        self.maybe_flush(t_s)  # take-off and landing have no ticks: records flush too
        self._charge(time.perf_counter() - t_cpu)

    def _heartbeat(self, t_s, rec: codec.Heartbeat, _p) -> None:
        self.scalar("vehicle/armed", t_s, float(rec.armed))
        self.scalar("vehicle/custom_mode", t_s, float(rec.custom_mode))

    def _global_position(self, t_s, rec: codec.GlobalPosition, p_ned_m) -> None:
        self.point("world/telemetry/global_position", rec.t_s, p_ned_m)
        self.scalar("telemetry/global_position/rel_alt_m", rec.t_s, rec.rel_alt_m)
        self.scalar("link/telemetry_age_s", t_s, t_s - rec.t_s)

    def _gps_fix(self, t_s, rec: codec.GpsFix, p_ned_m) -> None:
        self.point("world/telemetry/gps_fix", rec.t_s, p_ned_m)
        if p_ned_m is not None:
            self.point2("map/gps/fixes", rec.t_s, p_ned_m)
        sats = math.nan if rec.satellites is None else rec.satellites
        self.scalar("telemetry/gps/fix_type_satellites", rec.t_s, (rec.fix_type, sats))

    def _true_state(self, t_s, rec: codec.TrueState, p_ned_m) -> None:
        self.point("world/truth/position", t_s, p_ned_m)
        self.scalar("truth/position_ned_m", t_s, p_ned_m)
        self.scalar("truth/velocity_ned_mps", t_s, rec.v_ned_mps)
        self._truth_t.append(_ns(t_s) * 1e-9)
        self._truth_ne.append((float(p_ned_m[0]), float(p_ned_m[1])))

    def _true_wind(self, t_s, rec: codec.TrueWind, _p) -> None:
        self.scalar("wind/true_ned_mps", t_s, rec.wind_ned_mps)

    def _landed_state(self, t_s, rec: codec.LandedState, _p) -> None:
        self.scalar("vehicle/landed_state", t_s, rec.landed_state)

    def _status_text(self, t_s, rec: codec.StatusText, _p) -> None:
        self.text("vehicle/statustext", t_s, rec.text)

    _RECORDS = {
        codec.Heartbeat: _heartbeat,
        codec.GlobalPosition: _global_position,
        codec.GpsFix: _gps_fix,
        codec.TrueState: _true_state,
        codec.TrueWind: _true_wind,
        codec.LandedState: _landed_state,
        codec.StatusText: _status_text,
    }

    def on_event(self, t_s: float, text: str) -> None:
        """A flight event (mode change, hold, abort, parameter change): the Events view."""
        t_cpu = time.perf_counter()
        self.text("vehicle/events", t_s, text)
        self._charge(time.perf_counter() - t_cpu)

    def on_tick(self, tick) -> None:
        """One control tick (``flight.TickRecord``): one row of every ``tick``-aligned series."""
        t_cpu = time.perf_counter()
        t, ref, alt, k = tick.t_s, tick.ref, tick.altitude_m, tick.k
        self.ticks += 1
        if self._t0_ns is None:
            self._start_mission(t - tick.t_mission_s)
        self._last_tick_t_s = t
        self._tick_index.append((_ns(t), time.time(), k))
        v = self._tick_vals
        truth = tick.truth_ned_m
        tn, te = (math.nan, math.nan) if truth is None else (float(truth[0]), float(truth[1]))
        est = tick.estimate
        if est is None:
            en = ee = ed = vn = ve = dn = de = math.nan
        else:
            en, ee = float(est.p_ne_m[0]), float(est.p_ne_m[1])
            ed = float(est.down_m)
            vn, ve = float(est.v_ne_mps[0]), float(est.v_ne_mps[1])
            drift = est.drift_ne_mps
            dn, de = (math.nan, math.nan) if drift is None else (float(drift[0]), float(drift[1]))
            self.point("world/estimate/position", t, [en, ee, ed], k)
        cov = None if est is None else est.covariance
        # NaN without a covariance, so every tick series has one row per tick.
        # p_n, p_e lead the EKF state (estimation.models.STATE_NAMES).
        c = np.full((2, 2), np.nan) if cov is None else np.asarray(cov, float)[:2, :2]
        c3 = (c[0, 0], c[0, 1], c[1, 1])
        self._nees_inputs.append((en - tn, ee - te))  # metrics/nees: computed per flush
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
        v["estimate/covariance_ne_m2"].append(c3)
        v["estimate/position_sigma_ne_m"].append(
            tuple(math.sqrt(x) if x >= 0 else math.nan for x in (c3[0], c3[2]))
        )
        v["wind/estimated_ne_mps"].append((dn, de))
        v["metrics/tracking_error_m"].append(math.hypot(tn - ref[0], te - ref[1]))
        v["metrics/estimate_error_m"].append(math.hypot(en - tn, ee - te))
        v["control/setpoint/v_north_mps"].append(vc[0])
        v["control/setpoint/v_east_mps"].append(vc[1])
        v["control/setpoint/v_down_mps"].append(vc[2])
        v["control/solve_s"].append(math.nan if out is None else out.solve_s)
        v["link/counters"].append((tick.link_received, tick.link_sent, tick.link_lost))
        v["link/rate_hz"].append(self._rates(t, tick))
        self.point("world/reference/position", t, [ref[0], ref[1], -alt], k)
        self.point2("map/reference/position", t, ref[:2], k)
        if truth is not None:
            self.trail("map/truth/trail", "map/truth/position", t, truth, k)
        if est is not None:
            self.trail("map/estimate/trail", "map/estimate/position", t, [en, ee], k)
        if cov is not None and k % 5 == 0:
            ell = slots.covariance_ellipse_ne([en, ee], c)
            if ell is not None:
                self.path(
                    "world/estimate/covariance_2sigma",
                    t,
                    np.column_stack([ell, np.full(len(ell), ed)]),
                    k,
                )
                self.path2("map/estimate/covariance_2sigma", t, ell, k)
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
                self.path2("map/control/predicted_path", t, pm, k)
        self.maybe_flush(t)
        self._charge(time.perf_counter() - t_cpu)
        self._loop_cost_at_last_tick_s = self.loop_cost_s

    def _rates(self, t_s: float, tick) -> tuple[float, float, float]:
        """Messages per second of vehicle time over the last :data:`RATE_WINDOW_S` of ticks."""
        now = (t_s, tick.link_received, tick.link_sent, tick.link_lost)
        self._counters.append(now)
        while len(self._counters) > 2 and t_s - self._counters[1][0] >= RATE_WINDOW_S:
            self._counters.popleft()
        first = self._counters[0]
        dt = t_s - first[0]
        if dt <= 0:
            return (math.nan, math.nan, math.nan)
        return tuple((now[i] - first[i]) / dt for i in (1, 2, 3))

    def _start_mission(self, t0_s: float) -> None:
        """Mission start (end of take-off): t0, the slot times, the mission window's blueprint."""
        self._t0_ns = _ns(t0_s)
        t0 = self._t0_ns * 1e-9
        self.scalar("mission/t0_s", t0, t0)
        if self._plan_t_s is not None:
            self._slot_t_s = t0 + self._plan_t_s
        self._show_live()

    def _reached_slots(self, t_end_s: float, *, final: bool = False) -> None:
        """Log the planned and flown secrecy of the slots the flight has now reached.

        Planned: the slots up to the last tick (nothing is logged in the future of the data).
        Flown: the slots the true track now covers (:func:`metrics.flown_secrecy_per_slot_bps_hz`
        on the track from the mission start on, as replay computes it). ``final``: every slot's
        plan, at close.
        """
        if self._slot_t_s is None:
            return
        st = self._slot_t_s
        i0 = self._next_planned_slot
        i1 = len(st) if final else int(np.searchsorted(st, t_end_s, side="right"))
        for i in range(i0, i1):
            self.scalar("plan/power_w", st[i], self._plan_power_w[i])
            if self._planned_bps_hz is not None:
                self.scalar("secrecy/planned_bps_hz", st[i], self._planned_bps_hz[i])
        self._next_planned_slot = max(i0, i1)
        if self._mission is None or len(self._truth_t) < 2:
            return
        j0 = self._next_flown_slot
        j1 = int(np.searchsorted(st, self._truth_t[-1], side="right"))
        if j1 <= j0:
            return
        tt = np.asarray(self._truth_t)
        after = tt >= self._t0_ns * 1e-9
        rates = metrics.flown_secrecy_per_slot_bps_hz(
            truth_t_s=tt[after],
            truth_ne_m=np.asarray(self._truth_ne)[after],
            slot_t_s=st[j0:j1],
            power_w=self._plan_power_w[j0:j1],
            radio=self._mission.radio,
            scene=self._mission.scene,
            altitude_m=self._altitude_m,
        )
        for ti, r in zip(st[j0:j1], rates, strict=True):
            self.scalar("secrecy/flown_bps_hz", ti, r)
        self._next_flown_slot = j1

    # ----------------------------------------------------------------- buffered time series
    def scalar(self, entity: str, t_s: float, value) -> None:
        """Buffer one float64 sample (a number, or a short vector of the same units) at ``t_s``."""
        self._rows[(entity, "scalar")].append((_ns(t_s), time.time(), -1, value))

    def point(self, entity: str, t_s: float, p_ned_m, k: int = -1) -> None:
        """Buffer one 3D point (mission NED, m; float32 in the recording: display only)."""
        self._rows[(entity, "points3")].append((_ns(t_s), time.time(), k, _ned3(p_ned_m)))

    def point2(self, entity: str, t_s: float, p_ned_m, k: int = -1) -> None:
        """Buffer one map point (from NED m: x east, y -north)."""
        self._rows[(entity, "points2")].append(
            (_ns(t_s), time.time(), k, blueprint.en_of(p_ned_m[0], p_ned_m[1]))
        )

    def trail(self, trail_entity: str, point_entity: str, t_s: float, p_ned_m, k: int) -> None:
        """The map's current position, and one segment of its trail (from the previous tick)."""
        xy = blueprint.en_of(p_ned_m[0], p_ned_m[1])
        prev = self._prev_map.get(trail_entity, xy)
        self._prev_map[trail_entity] = xy
        self._rows[(point_entity, "points2")].append((_ns(t_s), time.time(), k, xy))
        self._rows[(trail_entity, "strips2")].append((_ns(t_s), time.time(), k, [prev, xy]))

    def path(self, entity: str, t_s: float, path_ned_m, k: int = -1) -> None:
        """Buffer a whole path (predicted path, covariance ellipse) at one instant, (n, 3) NED m."""
        self._rows[(entity, "strips3")].append(
            (_ns(t_s), time.time(), k, np.asarray(path_ned_m, float))
        )

    def path2(self, entity: str, t_s: float, path_ne_m, k: int = -1) -> None:
        """Buffer a map path at one instant, from (n, 2) NED m."""
        p = np.asarray(path_ne_m, float).reshape(-1, 2)
        self._rows[(entity, "strips2")].append(
            (_ns(t_s), time.time(), k, np.column_stack([p[:, 1], -p[:, 0]]))
        )

    def text(self, entity: str, t_s: float, text: str) -> None:
        """Events (mode changes, status texts) are rare: logged at once."""
        self._rec.reset_time()
        self._rec.set_time("sim_time", duration=np.timedelta64(_ns(t_s), "ns"))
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
    def _indexes(t_ns, wall_s, ks) -> list:
        idx = [
            rr.TimeColumn("sim_time", duration=np.array(t_ns, np.int64).view("m8[ns]")),
            rr.TimeColumn("wall_time", timestamp=np.array(wall_s, float)),
        ]
        if ks[0] >= 0:
            idx.append(rr.TimeColumn("tick", sequence=np.array(ks, int)))
        return idx

    @staticmethod
    def _strips(v):
        """Rows of strips as one (rows, points, dims) array when they all have the same shape
        (a trail's 2-point segments, fixed-length paths): rerun's numpy path, ~10x cheaper than
        its per-strip conversion of a list, with the same float32 points and the same rows."""
        try:
            a = np.asarray(v, float)
        except ValueError:  # ragged: rows of different lengths
            return v
        return a if a.ndim == 3 else v

    _COLUMNS = {
        "scalar": lambda v: rr.Scalars.columns(scalars=np.asarray(v, float)),
        "points3": lambda v: rr.Points3D.columns(positions=np.asarray(v, float)),
        "points2": lambda v: rr.Points2D.columns(positions=np.asarray(v, float)),
        "strips3": lambda v: rr.LineStrips3D.columns(strips=RerunSink._strips(v)),
        "strips2": lambda v: rr.LineStrips2D.columns(strips=RerunSink._strips(v)),
    }

    def flush(self) -> None:
        """Send every buffered row (columnar, one send per entity), then let the file sink write."""
        self.flush_count += 1
        self._reached_slots(self._last_tick_t_s)
        if self._tick_index:
            n = len(self._tick_index)
            # one vectorised call for the batch: the function replay uses for ekf_nees_mean
            self._tick_vals["metrics/nees"] = list(
                metrics.position_nees(
                    self._nees_inputs, self._tick_vals["estimate/covariance_ne_m2"]
                )
            )
            self._nees_inputs.clear()
            idx = [
                rr.TimeColumn(
                    "sim_time",
                    duration=np.array([r[0] for r in self._tick_index], np.int64).view("m8[ns]"),
                ),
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
        for (entity, kind), rows in self._rows.items():
            if rows:
                t_ns, wall_s, ks, values = zip(*rows, strict=True)
                self._rec.send_columns(
                    entity,
                    indexes=self._indexes(t_ns, wall_s, ks),
                    columns=self._COLUMNS[kind](list(values)),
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
        flight: dict | None = None,
    ) -> None:
        """Flush, log the link's final counters and the flight's outcome, close the file.

        ``flight``: what summary.json reports beyond the recorded series, as the loop knows it
        (the clock, the landing, its own event list, the vehicle process's exit code, ...): kept
        as JSON in the outcome, so that replay reproduces every key of summary.json.
        """
        if self.closed:
            return
        t_cpu = time.perf_counter()
        self._reached_slots(self._last_tick_t_s, final=True)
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
                flight=json.dumps(flight or {}, allow_nan=True),
            ),
            static=True,
        )
        if len(self._truth_ne) > 1:  # the whole flown path, thin: visible at any time cursor
            self._rec.log(
                "map/truth/path",
                rr.LineStrips2D([[blueprint.en_of(n, e) for n, e in self._truth_ne]]),
                static=True,
            )
        # the final layout (the mission window, settling included): a file's only blueprint
        self._rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)
        self._rec.flush(timeout_sec=10.0)
        self._rec.disconnect()
        self.closed = True
