import itertools
import math

import numpy as np
import pytest

from groundstation.planning.baselines import hover_value_map
from groundstation.planning.grid_dp import grid_dp_path_m
from tests.planning.conftest import paper_problem


def test_dp_equals_brute_force_on_a_tiny_problem():
    # N = 4 slots, 30 m per move on a 15 m grid: enumerate every grid path exhaustively.
    pr = paper_problem(
        2.0, 5.0, slot_s=0.5, vmax_mps=60.0, start_m=(200.0, 0.0), end_m=(230.0, 30.0)
    )
    h = 15.0
    path, value = grid_dp_path_m(pr, spacing_m=h)
    start = np.asarray(pr.start_m)
    r = 2
    offs = [
        (i, j)
        for i in range(-r, r + 1)
        for j in range(-r, r + 1)
        if math.hypot(i, j) * h <= pr.step_m + 1e-9
    ]
    best = -math.inf
    for o1, o2, o3 in itertools.product(offs, repeat=3):
        pts = [start]
        for o in (o1, o2, o3):
            pts.append(pts[-1] + h * np.asarray(o))
        if np.linalg.norm(pts[-1] - np.asarray(pr.end_m)) > 1e-9:
            continue
        v = hover_value_map(pr, 0.0, np.array(pts))[0]
        best = max(best, float(np.mean(v)))
    assert value == pytest.approx(best, abs=1e-12)
    assert float(np.mean(hover_value_map(pr, 0.0, path)[0])) == pytest.approx(value, abs=1e-12)
    assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) <= pr.step_m + 1e-9)
