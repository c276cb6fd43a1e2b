"""Rerun recording of a flight: the only module of the ground station that imports rerun.

The flight loop hands the sink plain numbers (SI, mission NED frame); the sink decides entity paths
and archetypes. Everything time-varying is on the ``sim_time`` timeline (the vehicle's clock, s since
its boot) and on ``wall_time``. The schema is documented in docs/recording.md.

Logging is batched: rows are buffered per entity and sent with ``send_columns`` every
``flush_every_s`` of simulated time, so a flight costs a few columnar sends rather than thousands of
``log`` calls; the file sink streams to disk as it goes, so a killed flight leaves what was flushed.
"""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import rerun as rr

APPLICATION_ID = "secure_relay_sitl"


def _ned3(p) -> list[float]:
    return [float(p[0]), float(p[1]), float(p[2]) if len(p) > 2 else 0.0]


class RerunSink:
    """Writes one ``.rrd`` recording while flying; never overwrites an existing file."""

    def __init__(
        self, path: Path, *, recording_name: str, viewer: bool = False, flush_every_s: float = 1.0
    ):
        path = Path(path)
        if path.exists():
            raise FileExistsError(
                f"recording {str(path)!r} exists: a recording is never overwritten"
            )
        self.path = path
        self._rec = rr.RecordingStream(APPLICATION_ID, make_default=False)
        self._rec.send_recording_name(recording_name)
        self._rec.save(str(path))
        if viewer:
            self._rec.spawn(connect=True)  # also stream live to a (spawned) viewer
        self._rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        self._scalars: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
        self._points: dict[str, list[tuple[float, float, list[float]]]] = defaultdict(list)
        self._flush_every_s = flush_every_s
        self._last_flush_t_s = -np.inf
        self._wall0 = time.time()
        self.closed = False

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
    ) -> None:
        """Ground nodes, the planned path at altitude, the planned power, the mission text."""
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
        path = np.column_stack(
            [np.asarray(plan_position_m), np.full(len(plan_position_m), -altitude_m)]
        )
        self._rec.log(
            "world/plan/path", rr.LineStrips3D([path], colors=[[255, 200, 0]]), static=True
        )
        self._rec.send_columns(
            "plan/power_w",
            indexes=[rr.TimeColumn("sim_time", duration=np.asarray(plan_time_s, float))],
            columns=rr.Scalars.columns(scalars=np.asarray(plan_power_w, float)),
        )
        self._rec.log(
            "mission/toml", rr.TextDocument(mission_toml, media_type="text/plain"), static=True
        )

    # ----------------------------------------------------------------- the flight loop's seam
    def on_record(self, t_s: float, rec, p_ned_m) -> None:
        """One decoded telemetry record (``link.codec``), with its position in the mission frame."""
        kind = type(rec).__name__
        if kind == "Heartbeat":
            self.scalar("vehicle/armed", t_s, float(rec.armed))
            self.scalar("vehicle/custom_mode", t_s, float(rec.custom_mode))
        elif kind == "GlobalPosition":
            self.point("world/telemetry/global_position", rec.t_s, p_ned_m)
        elif kind == "GpsFix":
            self.point("world/telemetry/gps_fix", rec.t_s, p_ned_m)
        elif kind == "TrueState":
            self.point("world/truth/position", t_s, p_ned_m)
            self.scalar("truth/v_north_mps", t_s, rec.v_ned_mps[0])
            self.scalar("truth/v_east_mps", t_s, rec.v_ned_mps[1])
        elif kind == "TrueWind":
            self.scalar("wind/true/north_mps", t_s, rec.wind_ned_mps[0])
            self.scalar("wind/true/east_mps", t_s, rec.wind_ned_mps[1])
        elif kind == "StatusText":
            self.text("vehicle/statustext", t_s, rec.text)

    def on_event(self, t_s: float, text: str) -> None:
        self.text("vehicle/events", t_s, text)

    def on_tick(self, tick) -> None:
        """One control tick (``flight.TickRecord``)."""
        t, ref, alt = tick.t_s, tick.ref, tick.altitude_m
        self.point("world/reference/position", t, [ref[0], ref[1], -alt])
        est = tick.estimate
        if est is not None:
            self.point("world/estimate/position", t, [est.p_ned_m[0], est.p_ned_m[1], est.down_m])
        for axis, value in zip(("north", "east", "down"), tick.v_cmd_ned_mps, strict=True):
            self.scalar(f"control/setpoint/v_{axis}_mps", t, value)
        if tick.truth_ned_m is not None:
            err = float(np.hypot(tick.truth_ned_m[0] - ref[0], tick.truth_ned_m[1] - ref[1]))
            self.scalar("metrics/tracking_error_m", t, err)
        out = tick.control
        if out is not None and out.predicted_m is not None and tick.k % 5 == 0:
            pred = np.column_stack([out.predicted_m, np.full(len(out.predicted_m), -alt)])
            self.path("world/control/predicted_path", t, pred)
        self.maybe_flush(t)

    # ----------------------------------------------------------------- buffered time series
    def scalar(self, entity: str, t_s: float, value: float) -> None:
        self._scalars[entity].append((t_s, time.time(), float(value)))

    def point(self, entity: str, t_s: float, p_ned_m) -> None:
        self._points[entity].append((t_s, time.time(), _ned3(p_ned_m)))

    def text(self, entity: str, t_s: float, text: str) -> None:
        """Events (mode changes, status texts) are rare: logged at once."""
        self._rec.set_time("sim_time", duration=t_s)
        self._rec.log(entity, rr.TextLog(text))

    def path(self, entity: str, t_s: float, path_ned_m) -> None:
        """A whole predicted path at one instant (rare enough to log at once)."""
        self._rec.set_time("sim_time", duration=t_s)
        self._rec.log(entity, rr.LineStrips3D([np.asarray(path_ned_m, float)]))

    def maybe_flush(self, t_s: float) -> None:
        if t_s - self._last_flush_t_s >= self._flush_every_s:
            self.flush()
            self._last_flush_t_s = t_s

    def flush(self) -> None:
        for entity, rows in self._scalars.items():
            if rows:
                t, w, v = (np.asarray(c) for c in zip(*rows, strict=True))
                self._rec.send_columns(
                    entity,
                    indexes=[
                        rr.TimeColumn("sim_time", duration=t),
                        rr.TimeColumn("wall_time", timestamp=w),
                    ],
                    columns=rr.Scalars.columns(scalars=v),
                )
                rows.clear()
        for entity, rows in self._points.items():
            if rows:
                t = np.array([r[0] for r in rows])
                w = np.array([r[1] for r in rows])
                xyz = np.array([r[2] for r in rows])
                self._rec.send_columns(
                    entity,
                    indexes=[
                        rr.TimeColumn("sim_time", duration=t),
                        rr.TimeColumn("wall_time", timestamp=w),
                    ],
                    columns=rr.Points3D.columns(positions=xyz),
                )
                rows.clear()

    def close(self) -> None:
        if self.closed:
            return
        self.flush()
        self._rec.flush()
        self._rec.disconnect()
        self.closed = True
