"""Read a flight recording (.rrd) back into numpy arrays: the basis of ``replay`` and ``compare``.

A :class:`Recording` maps entity paths (without the leading ``/``) to :class:`Series`: the
``sim_time`` stamps (s) and the values of the entity's main component (scalars -> (K,), points ->
(K, 3), texts -> list of str), sorted by time. Static entities have ``t_s`` of length 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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

    def array(self) -> np.ndarray:
        return np.asarray(self.values, dtype=float)


@dataclass
class Recording:
    path: Path
    application_id: str
    series: dict[str, Series]

    def __getitem__(self, entity: str) -> Series:
        try:
            return self.series[entity]
        except KeyError:
            raise KeyError(f"{self.path}: no entity {entity!r} in the recording") from None

    def __contains__(self, entity: str) -> bool:
        return entity in self.series


def load(path: str | Path, *, application_id: str | None = None) -> Recording:
    """Read every chunk of the first recording in ``path``; tolerant of a truncated tail."""
    import rerun.chunk as rrc  # the only rerun import of this module, kept local

    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"recording {str(p)!r}: not found")
    try:
        reader = rrc.RrdReader(str(p))
        entries = reader.recordings()
    except Exception as e:  # noqa: BLE001 - rerun raises its own types for corrupt files
        raise RecordingError(
            f"recording {str(p)!r}: not a readable Rerun .rrd file ({e})"
        ) from None
    if not entries:
        raise RecordingError(f"recording {str(p)!r}: holds no recording")
    app = entries[0].application_id
    if application_id is not None and app != application_id:
        raise RecordingError(
            f"recording {str(p)!r}: application {app!r}, expected {application_id!r}"
        )
    raw: dict[str, list[tuple[np.ndarray, list, str]]] = {}
    try:
        for chunk in reader.store().stream():
            rb = chunk.to_record_batch()
            names = rb.schema.names
            comp = next((c for c in _MAIN_COMPONENTS if c in names), None)
            if comp is None:
                continue
            entity = chunk.entity_path.lstrip("/")
            if "sim_time" in names:
                t = rb.column("sim_time").cast("int64").to_numpy(zero_copy_only=False) * 1e-9
            else:
                t = np.zeros(0) if chunk.is_static else np.full(rb.num_rows, np.nan)
            vals = rb.column(comp).to_pylist()
            raw.setdefault(entity, []).append((t, vals, comp))
    except Exception as e:  # noqa: BLE001
        if not raw:
            raise RecordingError(f"recording {str(p)!r}: cannot be decoded ({e})") from None
    series = {}
    for entity, parts in raw.items():
        t = np.concatenate([x[0] for x in parts])
        vals: list = []
        for _, v, comp in parts:
            vals.extend(_unwrap(x, comp) for x in v)
        if len(t) == len(vals) and len(t):
            order = np.argsort(t, kind="stable")
            t = t[order]
            vals = [vals[i] for i in order]
        series[entity] = Series(t_s=t, values=vals, component=parts[0][2])
    return Recording(path=p, application_id=app, series=series)


def _unwrap(x, comp: str):
    """Rows hold lists (one instance per row for our entities): take the single instance."""
    if comp in ("Scalars:scalars", "Points3D:positions", "TextLog:text", "TextDocument:text"):
        return x[0] if isinstance(x, list) and len(x) == 1 else x
    return x
