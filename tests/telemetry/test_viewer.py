"""Viewers: --viewer streams to a listening viewer (a gRPC server here) and fails soft without
one; ``replay --view`` tells no display / a dead viewer / an opened one apart; ``--web`` serves."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from groundstation.telemetry import replay, rerun_sink, viewer
from groundstation.telemetry.rerun_sink import RerunSink

from .conftest import ROOT


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tick_free_sink(path, **kw) -> list[str]:
    said: list[str] = []
    sink = RerunSink(path, recording_name="viewer test", say=said.append, **kw)
    sink.on_event(1.0, "mode GUIDED, armed")
    sink.close(status="completed")
    return said, sink


def test_no_viewer_and_no_display_fails_soft(tmp_path, monkeypatch):
    port = _free_port()  # nothing listens there
    monkeypatch.setattr(rerun_sink, "VIEWER_PORT", port)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    said, sink = _tick_free_sink(tmp_path / "r.rrd", viewer=True)
    assert sink.viewer is False
    assert len(said) == 1 and said[0].startswith("viewer: no display"), said
    rec = replay.load(tmp_path / "r.rrd")  # the recording is saved all the same
    assert rec["vehicle/events"].values == ["mode GUIDED, armed"]


def test_streams_to_a_listening_viewer(tmp_path, monkeypatch):
    port = _free_port()
    server = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import rerun as rr, time; rr.init('srv'); rr.serve_grpc(grpc_port={port}); time.sleep(60)",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 20
        while not viewer.listening(port):
            if time.monotonic() > deadline or server.poll() is not None:
                pytest.skip("could not start a local Rerun gRPC server")
            time.sleep(0.2)
        monkeypatch.setattr(rerun_sink, "VIEWER_PORT", port)
        said, sink = _tick_free_sink(tmp_path / "r.rrd", viewer=True)
        assert sink.viewer is True
        assert said == [f"viewer: streaming to the viewer at 127.0.0.1:{port}"]
        assert "vehicle/events" in replay.load(tmp_path / "r.rrd")  # and still saved
    finally:
        server.kill()
        server.wait()


# ------------------------------------------------------------------ replay --view and --web
GROUNDSTATION = Path(sys.executable).with_name("groundstation")  # the console script, by path


def _replay(*args, env, timeout=60):
    """``groundstation replay`` run by path, with exactly ``env`` (no venv on PATH)."""
    return subprocess.run(
        [str(GROUNDSTATION), "replay", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        cwd=ROOT,
    )


def _bare_env(**extra) -> dict:
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp"), **extra}
    return env


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory):
    """A recording replay reads (scene, plan, outcome) without a flight."""
    import numpy as np

    from groundstation.mission import load_mission

    from .conftest import PAPER

    m = load_mission(PAPER)
    path = tmp_path_factory.mktemp("view") / "r.rrd"
    sink = RerunSink(path, recording_name="view test", say=lambda _m: None)
    sink.log_scene(
        nodes_m={"bs": m.scene.bs_m, "bob": m.scene.bob_m, "eve": m.scene.eve_m},
        altitude_m=100.0,
        plan_time_s=np.arange(3) * 0.5,
        plan_position_m=np.array([[200.0, 0.0]] * 3),
        plan_power_w=np.ones(3),
        mission_toml="",
        mission=m,
        n_ticks=600,
        dt_s=0.1,
    )
    sink.close(status="completed", wall_s=1.0, sim_s=0.0)
    return path


def test_the_viewer_is_found_beside_the_package_without_path(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    exe = viewer.find_rerun()
    assert exe is not None and os.access(exe, os.X_OK), exe
    assert shutil.which("rerun") is None  # so it was not found on PATH


def test_view_without_a_display_suggests_web(small_recording):
    r = _replay(str(small_recording), "--view", env=_bare_env())
    assert r.returncode == 1, r.stdout + r.stderr
    assert "no display" in r.stderr and f"replay {small_recording} --web" in r.stderr, r.stderr


def test_view_tells_a_dead_viewer(small_recording):
    """A DISPLAY with no X server behind it: the viewer starts, dies at once, and we say so."""
    display = f":{200 + os.getpid() % 50}"
    assert not Path(f"/tmp/.X11-unix/X{display[1:]}").exists()
    r = _replay(str(small_recording), "--view", env=_bare_env(DISPLAY=display))
    assert r.returncode == 1, r.stdout + r.stderr
    assert "exited at once" in r.stderr and "--web" in r.stderr, r.stderr
    assert "opened" not in r.stdout + r.stderr and "not on PATH" not in r.stderr


@pytest.mark.skipif(
    shutil.which("Xvfb") is None, reason="Xvfb is not installed (apt-get install -y xvfb)"
)
def test_view_opens_the_viewer_on_a_display(small_recording, tmp_path):
    """A real X server (Xvfb, software rendering): the viewer stays up and we say opened."""
    n = 150 + os.getpid() % 50
    xvfb = subprocess.Popen(
        ["Xvfb", f":{n}", "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    pid = None
    try:
        deadline = time.monotonic() + 10
        while not Path(f"/tmp/.X11-unix/X{n}").exists():
            assert time.monotonic() < deadline and xvfb.poll() is None, "Xvfb did not start"
            time.sleep(0.1)
        r = _replay(str(small_recording), "--view", env=_bare_env(DISPLAY=f":{n}"))
        assert r.returncode == 0, r.stdout + r.stderr
        assert "viewer: opened" in r.stdout, r.stdout
        pid = int(r.stdout.rsplit("(pid ", 1)[1].split(")")[0])
        assert Path(f"/proc/{pid}").exists()  # still running after the settle time
    finally:
        if pid is not None:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        xvfb.kill()
        xvfb.wait()


def test_web_serves_the_viewer_and_prints_the_url(small_recording):
    proc = subprocess.Popen(
        [str(GROUNDSTATION), "replay", str(small_recording), "--web"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_bare_env(),
        cwd=ROOT,
    )
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read()
            if line.startswith("web viewer: "):
                url = line.split(": ", 1)[1].strip()
        assert url and url.startswith("http://127.0.0.1:"), url
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        assert "Rerun" in page and "wasm" in page.lower()  # the bundled viewer's page
        grpc_port = int(url.rsplit("%3A", 1)[1].split("%2F", 1)[0])
        assert viewer.listening(grpc_port)  # the proxy holding the recording
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
        assert not viewer.listening(grpc_port)  # and the server is gone
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
