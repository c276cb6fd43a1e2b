"""The sink's flush sends equal-shaped strips as one (rows, points, dims) array (rerun's numpy
path) instead of a list of strips: the same Arrow data, row for row (issue 14)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from groundstation.telemetry.rerun_sink import RerunSink


def _arrow(columns) -> list:
    return [c.as_arrow_array().to_pylist() for c in columns]


def test_equal_shaped_strips_give_the_same_columns_as_a_list():
    rng = np.random.default_rng(0)
    trail = [
        [[float(a), float(b)], [float(c), float(d)]] for a, b, c, d in rng.normal(size=(50, 4))
    ]
    paths = [rng.normal(size=(21, 2)) for _ in range(7)]
    paths3 = [rng.normal(size=(33, 3)) for _ in range(5)]
    for kind, rows, arch in (
        ("strips2", trail, rr.LineStrips2D),
        ("strips2", paths, rr.LineStrips2D),
        ("strips3", paths3, rr.LineStrips3D),
    ):
        fast = RerunSink._COLUMNS[kind](list(rows))
        slow = arch.columns(strips=list(rows))
        assert _arrow(fast) == _arrow(slow)
        assert isinstance(RerunSink._strips(list(rows)), np.ndarray)


def test_ragged_strips_stay_a_list():
    rows = [np.zeros((3, 2)), np.zeros((4, 2))]
    assert RerunSink._strips(rows) is rows
    assert _arrow(RerunSink._COLUMNS["strips2"](rows)) == _arrow(
        rr.LineStrips2D.columns(strips=rows)
    )
