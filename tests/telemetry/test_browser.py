"""A real browser renders the recording: headless Chromium on Rerun's bundled web viewer.

Runs scripts/viewer_screenshot.py's pieces (the server of ``replay --web``, Chromium over the
DevTools pipe) when Debian's ``chromium`` is installed; skipped with the reason otherwise. The
judgement (``rendered``) is checked both ways: the flight's screenshot passes, the viewer's
own welcome screen (the same page without a recording) fails.
"""

from __future__ import annotations

import importlib.util
import sys

import pytest

from .conftest import ROOT

spec = importlib.util.spec_from_file_location(
    "viewer_screenshot", ROOT / "scripts" / "viewer_screenshot.py"
)
shot = importlib.util.module_from_spec(spec)
sys.modules["viewer_screenshot"] = shot
spec.loader.exec_module(shot)

pytestmark = pytest.mark.skipif(
    shot.find_chromium() is None,
    reason="chromium is not installed (apt-get install -y chromium): no browser to render in",
)
WAIT_S = 180.0  # at most: drawn in ~25 s on a quiet 2-core machine, over 35 s beside 3 flights


def test_the_flight_is_rendered(flight, tmp_path):
    """The script (the server of ``replay --web``, Chromium) on the session's paper flight."""
    import json
    import subprocess

    out = tmp_path / "flight.png"
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "viewer_screenshot.py"),
            str(flight[0] / "recording.rrd"),
            str(out),
            "--wait-s",
            str(WAIT_S),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    stats = json.loads(r.stdout)
    assert stats["rendered"] is True, stats
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # trails, nodes and plot lines: measured 1.0-1.35 % (map) and 1.0-2.5 % (plots) coloured (1.0 %
    # each with the time cursor at the recording's end, the whole flight drawn), the threshold
    # 0.5 %, the welcome screen 0.23 % and 0 %
    assert stats["map"]["saturated"] > 1.5 * shot.SATURATED_MIN, stats
    assert stats["plots"]["saturated"] > 1.5 * shot.SATURATED_MIN, stats


def test_the_welcome_screen_is_not_judged_rendered(flight, tmp_path):
    """The negative control: the same viewer page without the recording's URL."""
    from groundstation.telemetry.viewer import serve_web

    server = serve_web(flight[0] / "recording.rrd", optimize=False)
    try:
        png = shot.screenshot(server.url.split("?", 1)[0], tmp_path / "welcome.png", wait_s=25.0)
    finally:
        server.stop()
    stats = shot.pixel_stats(png)
    ok, why = shot.rendered(stats)
    assert not ok, ("the welcome screen was judged rendered", why, stats)
