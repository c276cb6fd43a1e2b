"""groundstation.plan_cache: the key follows the planning problem (and only it), what is stored
comes back to the bit, and nothing it cannot trust is used."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from flying import PAPER

from groundstation import plan_cache
from groundstation.mission import load_mission
from groundstation.planning import problem_from_mission


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(plan_cache.ENV, str(tmp_path / "plans"))
    return tmp_path / "plans"


def _problem(*sets):
    return problem_from_mission(load_mission(PAPER, list(sets)))


def _entry(seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "time_s": (np.arange(120) * 0.5 + 0.25).tolist(),
        "position_m": rng.normal(scale=100.0, size=(120, 2)).tolist(),  # full-precision floats
        "power_w": rng.uniform(0, 10, size=120).tolist(),
        "avg_secrecy_bps_hz": float(rng.uniform()),
        "method": "joint/hover(190,-20)",
        "solve_s": 1.5,
    }


def test_the_key_is_the_planning_problem():
    base = plan_cache.key(_problem())
    assert plan_cache.key(_problem()) == base  # the same mission: the same key
    # what the planner does not see leaves it alone ...
    assert plan_cache.key(_problem("link.loss_pct=20", "wind.seed=7", "control.dt_s=0.05")) == base
    # ... every field it does see moves it, down to the last bit of a float
    p = _problem()
    nudged = dataclasses.replace(p, bs_power_w=np.nextafter(p.bs_power_w, np.inf))
    assert plan_cache.key(nudged) != base
    assert plan_cache.key(_problem("planner.accel_max_mps2=4")) != base
    assert plan_cache.key(_problem("mission.duration_s=50")) != base


def test_a_stored_plan_comes_back_to_the_bit(cache):
    k = plan_cache.key(_problem())
    assert plan_cache.load(k) is None
    entry = _entry()
    path = plan_cache.store(k, entry)
    assert path == cache / f"{k}.json" and path.is_file()
    assert plan_cache.load(k) == entry  # floats written exactly (repr) and read back
    assert [p.name for p in cache.iterdir()] == [path.name]  # no temporary file left


def test_what_the_cache_cannot_trust_is_a_miss(cache):
    k = plan_cache.key(_problem())
    plan_cache.store(k, _entry())
    path = cache / f"{k}.json"
    path.write_text('{"key": "')  # cut short
    assert plan_cache.load(k) is None
    other = plan_cache.key(_problem("mission.duration_s=50"))
    path.write_text(json.dumps({"key": other, "plan": _entry()}))  # another problem's
    assert plan_cache.load(k) is None
    incomplete = {f: v for f, v in _entry().items() if f != "power_w"}
    path.write_text(json.dumps({"key": k, "plan": incomplete}))
    assert plan_cache.load(k) is None
    plan_cache.store(k, _entry(1))  # replaced
    assert plan_cache.load(k) == _entry(1)


def test_the_cache_can_be_turned_off_and_a_read_only_one_is_skipped(tmp_path, monkeypatch):
    k = plan_cache.key(_problem())
    monkeypatch.setenv(plan_cache.ENV, "off")
    assert plan_cache.cache_dir() is None
    assert plan_cache.store(k, _entry()) is None and plan_cache.load(k) is None
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    monkeypatch.setenv(plan_cache.ENV, str(blocked / "plans"))  # cannot be made
    assert plan_cache.store(k, _entry()) is None and plan_cache.load(k) is None
    monkeypatch.setenv(plan_cache.ENV, str(tmp_path / "plans"))
    assert plan_cache.store(k, {**_entry(), "solve_s": object()}) is None  # not JSON: skipped
    assert list((tmp_path / "plans").iterdir()) == []  # and no temporary file left behind
    monkeypatch.delenv(plan_cache.ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert plan_cache.cache_dir() == tmp_path / "xdg" / "groundstation" / "plans"


def test_the_oldest_entries_go_beyond_the_limit(cache):
    import os

    n = plan_cache.MAX_ENTRIES + 2
    keys = [f"{i:064x}" for i in range(n)]
    small = {**_entry(), "position_m": [], "time_s": [], "power_w": []}
    cache.mkdir(parents=True)
    for i, k in enumerate(keys):  # written as store writes them, each a second older than the next
        (cache / f"{k}.json").write_text(json.dumps({"key": k, "plan": small}))
        os.utime(cache / f"{k}.json", ns=(i * 10**9, i * 10**9))
    assert plan_cache.load(keys[0]) == small  # read: now the most recent
    plan_cache.store(keys[-1], small)
    kept = {p.stem for p in cache.glob("*.json")}
    assert len(kept) == plan_cache.MAX_ENTRIES
    assert kept == {keys[0], *keys[3:]}  # the two oldest unread ones went
