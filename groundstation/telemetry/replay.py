"""Read a flight recording (.rrd) back, and recompute every figure of ``summary.json`` from it.

A :class:`Recording` maps entity paths (without the leading ``/``) to :class:`Series`: the
``sim_time`` stamps (s, the vehicle clock) and the values of the entity's main component
(scalars -> (K,), points -> (K, 3), texts -> list of str), sorted by time (stable: rows logged at
the same instant keep their logging order). Static entities have ``t_s`` of length 0; their
components are in :attr:`Recording.static`. :attr:`Recording.archetypes` names the archetypes
logged on each entity (``AnyValues`` for untyped components).

Reading streams the file chunk by chunk and tolerates a truncated tail, so the recording of a
flight that was killed reads up to its last flushed chunk.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import metrics
from . import APPLICATION_ID

_MAIN_COMPONENTS = (
    "Scalars:scalars",
    "Points3D:positions",
    "LineStrips3D:strips",
    "TextLog:text",
    "TextDocument:text",
)


class RecordingError(ValueError):
    """The file is missing, not a Rerun recording, or not one of ours."""


@dataclass
class Series:
    t_s: np.ndarray
    values: list = field(default_factory=list)
    component: str = ""
    wall_s: np.ndarray | None = None  # wall_time stamps (s since the Unix epoch), NaN if none

    def array(self) -> np.ndarray:
        return np.asarray(self.values, dtype=float)


@dataclass
class Recording:
    path: Path
    application_id: str
    series: dict[str, Series]
    static: dict[str, dict] = field(default_factory=dict)
    archetypes: dict[str, set[str]] = field(default_factory=dict)
    complete: bool = True  # False when the tail could not be decoded (a killed flight)

    def __getitem__(self, entity: str) -> Series:
        try:
            return self.series[entity]
        except KeyError:
            raise KeyError(f"{self.path}: no entity {entity!r} in the recording") from None

    def __contains__(self, entity: str) -> bool:
        return entity in self.series or entity in self.static

    def last_sim_time_s(self) -> float:
        ends = [s.t_s[-1] for s in self.series.values() if len(s.t_s)]
        return float(max(ends)) if ends else math.nan


def load(path: str | Path, *, application_id: str | None = APPLICATION_ID) -> Recording:
    """Read every chunk of the first recording in ``path``; tolerant of a truncated tail.

    Raises :class:`RecordingError` (one line naming the file) for a missing, corrupt or foreign
    file; ``application_id=None`` accepts any application's recording.
    """
    import rerun.chunk as rrc  # the only rerun import of this module, kept local

    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"recording {str(p)!r}: not found")
    try:
        with warnings.catch_warnings():  # a killed flight's file has no footer: that is expected
            warnings.simplefilter("ignore")
            reader = rrc.RrdReader(str(p))
        entries = reader.recordings()
    except Exception as e:  # noqa: BLE001 - rerun raises its own types for corrupt files
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise RecordingError(
            f"recording {str(p)!r}: not a readable Rerun .rrd file ({msg})"
        ) from None
    if not entries:
        raise RecordingError(f"recording {str(p)!r}: holds no recording")
    app = entries[0].application_id
    if application_id is not None and app != application_id:
        raise RecordingError(
            f"recording {str(p)!r}: a recording of application {app!r}, not of this ground "
            f"station ({application_id!r})"
        )
    raw: dict[str, list[tuple[np.ndarray, list, str, np.ndarray]]] = {}
    static: dict[str, dict] = {}
    archetypes: dict[str, set[str]] = {}
    complete = True
    try:
        for chunk in reader.stream(store=entries[0]):
            rb = chunk.to_record_batch()
            names = rb.schema.names
            entity = chunk.entity_path.lstrip("/")
            data = [n for n in names if n not in ("sim_time", "wall_time", "log_time", "tick")]
            data = [n for n in data if not n.startswith("rerun.controls")]
            kinds = archetypes.setdefault(entity, set())
            for n in data:
                kinds.add(n.split(":", 1)[0] if ":" in n else "AnyValues")
            if chunk.is_static:
                if rb.num_rows:
                    row = {n: rb.column(n)[rb.num_rows - 1].as_py() for n in data}
                    static.setdefault(entity, {}).update(row)
                if not any(c in names for c in _MAIN_COMPONENTS):
                    continue
            comp = next((c for c in _MAIN_COMPONENTS if c in names), None)
            if comp is None:
                continue
            if "sim_time" in names:
                t = rb.column("sim_time").cast("int64").to_numpy(zero_copy_only=False) * 1e-9
            else:
                t = np.zeros(0) if chunk.is_static else np.full(rb.num_rows, np.nan)
            if "wall_time" in names:
                w = rb.column("wall_time").cast("int64").to_numpy(zero_copy_only=False) * 1e-9
            else:
                w = np.full(rb.num_rows, np.nan)
            vals = rb.column(comp).to_pylist()
            raw.setdefault(entity, []).append((t, vals, comp, w))
    except Exception as e:  # noqa: BLE001 - a truncated tail: keep what was read
        complete = False
        if not raw and not static:
            raise RecordingError(f"recording {str(p)!r}: cannot be decoded ({e})") from None
    series = {}
    for entity, parts in raw.items():
        t = np.concatenate([x[0] for x in parts])
        w = np.concatenate([x[3] for x in parts])
        vals: list = []
        for _, v, comp, _w in parts:
            vals.extend(_unwrap(x, comp) for x in v)
        if len(t) == len(vals) and len(t):
            order = np.argsort(t, kind="stable")
            t, w = t[order], w[order]
            vals = [vals[i] for i in order]
        series[entity] = Series(t_s=t, values=vals, component=parts[0][2], wall_s=w)
    return Recording(
        path=p,
        application_id=app,
        series=series,
        static=static,
        archetypes=archetypes,
        complete=complete,
    )


def _unwrap(x, comp: str):
    """Rows hold lists (one instance per row for our entities): take the single instance."""
    if comp in ("Scalars:scalars", "Points3D:positions", "TextLog:text", "TextDocument:text"):
        return x[0] if isinstance(x, list) and len(x) == 1 else x
    return x


# ------------------------------------------------------------------------------------------ metrics
def _one(v):
    return v[0] if isinstance(v, list) and len(v) == 1 else v


def mission_of(rec: Recording):
    """The flown :class:`~groundstation.mission.Mission`, rebuilt from ``mission/config``."""
    from ..mission import MissionError, mission_from_dict

    try:
        text = _one(rec.static["mission/config"]["TextDocument:text"])
        return mission_from_dict(json.loads(text))
    except (KeyError, ValueError, TypeError, MissionError) as e:
        raise RecordingError(
            f"recording {str(rec.path)!r}: no usable mission/config ({e}); "
            "was it written by `groundstation fly`?"
        ) from None


def _arr(rec: Recording, entity: str, width: int | None = None) -> np.ndarray:
    """The entity's values as float64, (K,) or (K, width); empty if it is not recorded."""
    if entity not in rec.series or not rec[entity].values:
        return np.zeros((0,) if width is None else (0, width))
    a = rec[entity].array()
    return a if width is None else a.reshape(-1, width)


SCHEMA_VERSION = 2  # of rerun_sink's recordings (mission/info.schema_version)

# The entities with exactly one row per control tick (rerun_sink's tick batch).
TICK_ENTITIES = (
    "tick/k",
    "tick/in_mission",
    "tick/wall_s",
    "tick/truth_ne_m",
    "reference/position_ne_m",
    "reference/velocity_ne_mps",
    "estimate/position_ned_m",
    "estimate/velocity_ne_mps",
    "estimate/covariance_ne_m2",
    "estimate/position_sigma_ne_m",
    "wind/estimated_ne_mps",
    "metrics/tracking_error_m",
    "metrics/estimate_error_m",
    "metrics/nees",
    "control/setpoint/v_north_mps",
    "control/setpoint/v_east_mps",
    "control/setpoint/v_down_mps",
    "control/solve_s",
    "link/counters",
    "link/rate_hz",
)


def _trim_ticks(rec: Recording) -> None:
    """A killed flight's file may end inside a flush (some tick entities written, not all):
    keep the ticks every tick entity holds, so that the figures are those of whole ticks."""
    held = [e for e in TICK_ENTITIES if e in rec.series]
    if not held:
        return
    n = min(len(rec.series[e].t_s) for e in held)
    for e in held:
        x = rec.series[e]
        if len(x.t_s) > n:
            w = None if x.wall_s is None else x.wall_s[:n]
            rec.series[e] = Series(
                t_s=x.t_s[:n], values=x.values[:n], component=x.component, wall_s=w
            )


def flight_metrics(rec: Recording) -> dict:
    """Every figure of ``summary.json``, from the recording alone: the recorded series as
    ``metrics.FlightSeries`` and the same functions the flight's own summary uses
    (``metrics.flight_figures``, ``timing_figures``, ``link_figures``), then the keys the loop
    recorded at close (clock, landing, events, ...)."""
    info = rec.static.get("mission/info", {})
    version = _one(info.get("schema_version"))
    if version != SCHEMA_VERSION:
        raise RecordingError(
            f"recording {str(rec.path)!r}: recording schema {version!r}, expected "
            f"{SCHEMA_VERSION} (written by another version of the ground station)"
        )
    m = mission_of(rec)
    # a killed flight: the tail did not decode, or it decoded (the kill fell between two chunks)
    # but the flight's outcome was never written; either way it may end inside a flush
    if not rec.complete or rec.static.get("recording/outcome") is None:
        _trim_ticks(rec)
    slots = rec.static.get("plan/slots")
    if slots is None:
        raise RecordingError(f"recording {str(rec.path)!r}: no plan/slots")
    outcome = _outcome(rec)
    out = metrics.flight_figures(
        _series(rec, slots), radio=m.radio, scene=m.scene, altitude_m=m.mission.altitude_m
    )
    out.update(_link_metrics(rec, outcome))
    ticks_t = rec["tick/k"].t_s if "tick/k" in rec.series else np.zeros(0)
    out.update(metrics.timing_figures(ticks_t, _arr(rec, "tick/wall_s"), outcome))
    if outcome is None:
        out.update(
            {
                "status": "incomplete",
                "reason": "the recording has no outcome (the flight was killed?)",
                "sim_s": metrics.rounded(rec.last_sim_time_s(), 3),
            }
        )
    out.update(_flight(rec, m, slots))
    return out


def _series(rec: Recording, slots: dict) -> metrics.FlightSeries:
    in_mission = _arr(rec, "tick/in_mission") > 0.5
    n_ticks = len(in_mission)
    for e in ("tick/truth_ne_m", "reference/position_ne_m", "estimate/position_ned_m"):
        if len(_arr(rec, e)) and len(rec[e].t_s) != n_ticks:
            raise RecordingError(
                f"recording {str(rec.path)!r}: {e} has {len(rec[e].t_s)} rows for {n_ticks} "
                "ticks: expected one per tick"
            )
    cov3 = _arr(rec, "estimate/covariance_ne_m2", 3)
    t0 = math.nan
    if "mission/t0_s" in rec.series and len(rec["mission/t0_s"].t_s):
        t0 = float(rec["mission/t0_s"].t_s[0])  # as the sink took it (integer ns of sim_time)
    has_track = "truth/position_ned_m" in rec.series
    return metrics.FlightSeries(
        tick_t_s=rec["tick/k"].t_s if "tick/k" in rec.series else np.zeros(0),
        tick_wall_s=_arr(rec, "tick/wall_s"),
        in_mission=in_mission,
        truth_ne_m=_arr(rec, "tick/truth_ne_m", 2),
        reference_ne_m=_arr(rec, "reference/position_ne_m", 2),
        estimate_ne_m=_arr(rec, "estimate/position_ned_m", 3)[:, :2],
        covariance_ne_m2=cov3 if len(cov3) == n_ticks else None,
        t0_s=t0,
        track_t_s=rec["truth/position_ned_m"].t_s if has_track else np.zeros(0),
        track_ne_m=_arr(rec, "truth/position_ned_m", 3)[:, :2],
        plan_t_s=np.asarray(slots["time_s"], float),
        plan_ne_m=np.column_stack(
            [np.asarray(slots["north_m"], float), np.asarray(slots["east_m"], float)]
        ),
        plan_power_w=np.asarray(slots["power_w"], float),
        telemetry_age_s=_arr(rec, "link/telemetry_age_s"),
    )


def _outcome(rec: Recording) -> metrics.FlightOutcome | None:
    o = rec.static.get("recording/outcome")
    if o is None:
        return None
    return metrics.FlightOutcome(
        status=_one(o.get("status", "")) or "",
        reason=_one(o.get("reason", "")) or "",
        wall_s=float(_one(o["wall_s"])),
        sim_s=float(_one(o["sim_s"])),
        sink_cost_s=float(_one(o["sink_cost_s"])),
        sink_loop_cost_s=float(_one(o.get("sink_loop_cost_s", math.nan))),
    )


def _flight(rec: Recording, m, slots: dict) -> dict:
    """The keys of summary.json that are not series: the mission, the plan, the loop's facts."""
    o = rec.static.get("recording/outcome") or {}
    avg = _one(slots.get("avg_secrecy_bps_hz"))
    out = {
        "mission": m.name,
        "duration_s": m.mission.duration_s,
        "plan_method": _one(slots.get("method")),
        "plan_avg_secrecy_bps_hz": None if avg is None else float(avg),
        "recording": rec.path.name,
        "config": m.to_dict(),
    }
    facts = _one(o.get("flight")) if "flight" in o else None
    if isinstance(facts, str):  # what the loop knew (clock, landing, events, exit code, ...)
        out.update(json.loads(facts))
    return out


def _link_metrics(rec: Recording, outcome: metrics.FlightOutcome | None) -> dict:
    """The link's final counters (a killed flight: the last tick's), rates over the flight's
    vehicle time (a killed flight: the recording's span)."""
    final = rec.static.get("link/final")
    if final is not None:
        received = int(_one(final["received_total"]))
        sent = int(_one(final["sent_total"]))
        lost = int(_one(final["lost"]))
        by_type = json.loads(_one(final["received_by_type"]))
    else:  # a killed flight: the last tick's counters
        counters = _arr(rec, "link/counters", 3)
        received, sent, lost = (int(x) for x in counters[-1]) if len(counters) else (0, 0, 0)
        by_type = {}
    if outcome is not None:
        span = outcome.sim_s
    else:
        span = rec.last_sim_time_s()
        first = [s.t_s[0] for s in rec.series.values() if len(s.t_s) and np.isfinite(s.t_s[0])]
        span = span - min(first) if first and math.isfinite(span) else math.nan
    return metrics.link_figures(
        received=received, sent=sent, lost=lost, by_type=by_type, span_s=span
    )
