"""--viewer: streams to a listening viewer (a gRPC server here), fails soft without one."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest

from groundstation.telemetry import replay, rerun_sink
from groundstation.telemetry.rerun_sink import RerunSink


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
        [sys.executable, "-c",
         f"import rerun as rr, time; rr.init('srv'); rr.serve_grpc(grpc_port={port}); time.sleep(60)"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 20
        while not rerun_sink._viewer_listening(port):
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
