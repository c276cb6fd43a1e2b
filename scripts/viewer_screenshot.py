#!/usr/bin/env python3
"""Serve a flight recording in Rerun's web viewer and screenshot it with headless Chromium.

    python scripts/viewer_screenshot.py RECORDING.rrd OUT.png [--when SIM_S] [--zoom N]
                                        [--wait-s 180] [--size 1600x1000] [--json]

What it does, with nothing but what is installed (no download at run time):

1. serves the recording with the web viewer that rerun-sdk ships (``groundstation replay
   --web``'s own server: ``rerun --serve-web`` bound to 127.0.0.1 on free ports);
2. starts Debian's ``chromium`` headless with software rendering (``--headless=new
   --use-angle=swiftshader --enable-unsafe-swiftshader``) and drives it over the DevTools
   protocol on a pipe (``--remote-debugging-pipe``: JSON messages on file descriptors 3 and 4,
   so no websocket client is needed);
3. opens the viewer URL and waits until the recording is drawn and the drawing has settled
   (a screenshot every few seconds, judged by :func:`rendered`, until three in a row agree), at
   most ``--wait-s`` seconds of real time (the viewer is WebAssembly rendered on the CPU: 20-40 s
   on a quiet 2-core machine, over a minute under load), optionally clicks the time bar at ``--when`` (moves the time
   cursor; the viewer opens at the end of the data) and scrolls the mouse wheel ``--zoom``
   notches over the map, and saves a PNG of the page;
4. prints (``--json``) the pixel statistics that :func:`rendered` judges the screenshot by.

Exit status 0 when the screenshot shows a rendered recording (see :func:`rendered`), 1 when it
does not (the splash screen, a blank page), 2 on bad arguments or a missing chromium.
"""

from __future__ import annotations

import argparse
import base64
import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

CHROMIUM_FLAGS = (
    "--headless=new",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",  # root in a container has no user namespace for the sandbox
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-gpu-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--mute-audio",
    "--hide-scrollbars",
    "--remote-debugging-pipe",
)


def find_chromium() -> str | None:
    """Debian's ``chromium`` (or another Chromium on PATH); None when there is none."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


class Cdp:
    """A minimal DevTools protocol client over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out)."""

    def __init__(self, exe: str, size: tuple[int, int], user_dir: str):
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        # The child's ends above fd 9, so that putting them on 3 and 4 overwrites neither.
        ends = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_browser_r, from_browser_w)]
        os.close(to_browser_r)
        os.close(from_browser_w)
        to_browser_r, from_browser_w = ends
        # Chromium reads commands on fd 3 and writes answers on fd 4: a shell puts the pipe
        # ends there (bash: dash takes no fd above 9; exec: the shell is replaced by chromium, the pid stays ours).
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--window-size={size[0]},{size[1]}",
            f"--user-data-dir={user_dir}",
            "about:blank",
        ]
        self.proc = subprocess.Popen(
            ["/bin/bash", "-c", f'exec "$@" 3<&{to_browser_r} 4>&{from_browser_w}', "bash", *cmd],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            pass_fds=(to_browser_r, from_browser_w),
            start_new_session=True,
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buf = b""
        self._id = 0
        self.session: str | None = None

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            if time.monotonic() > deadline:
                raise TimeoutError("no answer from chromium over the DevTools pipe")
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise ConnectionError("chromium closed the DevTools pipe (did it crash?)")
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def call(
        self,
        method: str,
        params: dict | None = None,
        *,
        timeout_s: float = 60.0,
        browser: bool = False,
    ) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if self.session and not browser:
            msg["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while True:
            answer = self._read_message(deadline)
            if answer.get("id") == self._id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer.get("result", {})

    def attach_page(self) -> None:
        targets = self.call("Target.getTargets", browser=True)["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        self.session = self.call(
            "Target.attachToTarget", {"targetId": page["targetId"], "flatten": True}, browser=True
        )["sessionId"]

    def close(self) -> None:
        try:
            self.call("Browser.close", browser=True, timeout_s=5)
        except Exception:  # noqa: BLE001 - closing anyway
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        try:  # chromium's helper processes: its own process group (start_new_session)
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        for fd in (self._to_browser, self._from_browser):
            try:
                os.close(fd)
            except OSError:
                pass


# The collapsed time panel's bar on a 1600-px-wide page (measured on the screenshots): it spans
# the recording's whole sim_time range, from x0 to x1, at height y; it scales with the width.
TIME_BAR_1600 = (294.0, 1392.0, 986.0)


POLL_S = 3.0  # between the screenshots that judge whether the page is drawn
SETTLED_SHOTS = 3  # this many rendered screenshots in a row (6 s) whose coloured shares...
SETTLED_REL = 0.05  # ... differ by less than this: the drawing has settled (no longer grows)


def _capture(cdp: Cdp) -> bytes:
    return base64.b64decode(
        cdp.call("Page.captureScreenshot", {"format": "png"}, timeout_s=120)["data"]
    )


def _settled(shots: list[dict]) -> bool:
    """Whether the last ``SETTLED_SHOTS`` screenshots' statistics agree (a viewer that loads a
    recording in pieces pauses between them: two agreeing shots are not enough under load)."""
    if len(shots) < SETTLED_SHOTS:
        return False
    for region in ("map", "plots"):
        xs = [st[region]["saturated"] for st in shots[-SETTLED_SHOTS:]]
        if max(xs) - min(xs) > SETTLED_REL * max(max(xs), 1e-9):
            return False
    return True


def wait_until_drawn(cdp: Cdp, wait_s: float) -> tuple[bytes, dict]:
    """Screenshots every ``POLL_S`` until ``SETTLED_SHOTS`` in a row are :func:`rendered` and
    agree. Returns the last screenshot and its statistics: drawn and settled, or whatever the
    page shows after ``wait_s`` seconds (the caller judges it)."""
    deadline = time.monotonic() + wait_s
    shots: list[dict] = []  # the rendered ones in a row
    while True:
        time.sleep(min(POLL_S, max(0.0, deadline - time.monotonic())))
        png = _capture(cdp)
        stats = pixel_stats(png)
        shots = [*shots, stats] if rendered(stats)[0] else []
        if _settled(shots) or time.monotonic() >= deadline:
            return png, stats


def screenshot(
    url: str,
    out: Path,
    *,
    wait_s: float = 180.0,
    size=(1600, 1000),
    zoom: int = 0,
    zoom_at: tuple[float, float] | None = None,
    when_fraction: float | None = None,
    clicks: list[tuple[float, float]] = (),
) -> Path:
    """Open ``url`` in headless Chromium, wait until it is drawn, save a PNG to ``out``.

    Waits with :func:`wait_until_drawn`, at most ``wait_s`` real seconds, then: ``clicks``:
    page pixels to click (a view's tab: the 3D view's is at 423,50); ``when_fraction``: click
    the time bar at this fraction of the recording's time range (moves the time cursor there);
    ``zoom``: mouse-wheel notches in (> 0) or out at ``zoom_at``.
    """
    exe = find_chromium()
    if exe is None:
        raise FileNotFoundError("chromium is not installed (apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(
        prefix="viewer-chromium-", ignore_cleanup_errors=True
    ) as user_dir:
        cdp = Cdp(exe, size, user_dir)
        try:
            cdp.attach_page()
            cdp.call("Page.enable")
            cdp.call(
                "Emulation.setDeviceMetricsOverride",
                {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": False},
            )
            cdp.call("Page.navigate", {"url": url})
            png, _ = wait_until_drawn(cdp, wait_s)
            acted = bool(clicks) or when_fraction is not None or bool(zoom)
            for cx, cy in clicks:  # e.g. a view's tab
                for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
                    cdp.call(
                        "Input.dispatchMouseEvent",
                        {"type": kind, "x": cx, "y": cy, "button": "left", "clickCount": 1},
                    )
                time.sleep(4.0)
            if when_fraction is not None:
                x0, x1, y = (v * size[0] / 1600 for v in TIME_BAR_1600)
                y = size[1] - (1000 - TIME_BAR_1600[2]) * size[0] / 1600
                x = x0 + min(max(when_fraction, 0.0), 1.0) * (x1 - x0)
                for _ in range(2):  # twice: a page still busy loading may miss the first click
                    for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
                        cdp.call(
                            "Input.dispatchMouseEvent",
                            {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1},
                        )
                    time.sleep(4.0)
            if zoom:
                x, y = zoom_at or (size[0] * 0.3, size[1] * 0.4)
                cdp.call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y})
                for _ in range(abs(zoom)):
                    cdp.call(
                        "Input.dispatchMouseEvent",
                        {
                            "type": "mouseWheel",
                            "x": x,
                            "y": y,
                            "deltaX": 0,
                            "modifiers": 2,
                            "deltaY": -50 if zoom > 0 else 50,
                        },
                    )  # Ctrl: zoom, not pan
                    time.sleep(0.3)
                # the pointer off the map: no hover tooltip in the picture
                cdp.call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": 5, "y": 5})
                time.sleep(5.0)
            if acted:
                png = _capture(cdp)
        finally:
            cdp.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    return out


# ------------------------------------------------------------------------------- the judgement
def pixel_stats(png: Path | bytes) -> dict:
    """Per-region statistics of a screenshot: distinct colours and the share of non-background.

    Regions are fractions of the page: the map (left 60 %, below the top bar and above the time
    panel) and the plots column (right 40 %).
    """
    import io

    import numpy as np
    from PIL import Image

    src = io.BytesIO(png) if isinstance(png, bytes) else png
    img = np.asarray(Image.open(src).convert("RGB"), dtype=np.int16)
    h, w, _ = img.shape
    bg = np.median(img.reshape(-1, 3), axis=0)  # the viewer's dark panel colour dominates

    def region(x0, x1, y0, y1) -> dict:
        r = img[int(y0 * h) : int(y1 * h), int(x0 * w) : int(x1 * w)].reshape(-1, 3)
        far = np.abs(r - bg).sum(axis=1) > 60
        colours = {tuple(int(c) // 16 for c in px) for px in r[:: max(1, len(r) // 20000)]}
        saturated = (r.max(axis=1) - r.min(axis=1)) > 80  # coloured, not grey UI
        return {
            "non_background": round(float(far.mean()), 4),
            "saturated": round(float(saturated.mean()), 4),
            "colours": len(colours),
        }

    return {
        "size": [w, h],
        "background_rgb": [int(x) for x in bg],
        "page": region(0, 1, 0, 1),
        "map": region(0.02, 0.58, 0.08, 0.55),
        "plots": region(0.62, 0.99, 0.08, 0.80),
    }


SATURATED_MIN = 0.005  # share of coloured pixels in the map and in the plots region
PLOT_COLOURS_MIN = 25  # distinct colours (16 levels per channel) in the plots region


def rendered(stats: dict) -> tuple[bool, str]:
    """Whether a screenshot shows the recording rendered, and why.

    Measured (1600x1000, light theme; ``pixel_stats``): the paper flight's default, mid-mission
    and zoomed views have 0.9-1.4 % saturated pixels in the map region and 2.5 % in the plots
    region, with 160 colours there; the viewer's welcome screen (the same page without the
    recording) 0.23 % in the map region (its blue "Welcome" item), 0 % and 19 colours in the plots
    region; a blank page 0 % and 1 colour. Thresholds between: 0.5 % in each region and 25
    colours in the plots.
    """
    m, p = stats["map"], stats["plots"]
    if m["saturated"] < SATURATED_MIN:
        return (
            False,
            f"map: {m['saturated']:.4f} of pixels coloured (< {SATURATED_MIN}: no trails drawn)",
        )
    if p["saturated"] < SATURATED_MIN:
        return (
            False,
            f"plots: {p['saturated']:.4f} of pixels coloured (< {SATURATED_MIN}: no series drawn)",
        )
    if p["colours"] < PLOT_COLOURS_MIN:
        return False, f"plots: {p['colours']} colours (< {PLOT_COLOURS_MIN}: no series drawn)"
    return True, "map and plots drawn"


# ------------------------------------------------------------------------------------ the server
def serve(recording: Path):
    """The web viewer on 127.0.0.1 for ``recording`` (``replay --web``'s); the caller stops it."""
    from groundstation.telemetry.viewer import serve_web

    return serve_web(recording)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recording", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--when", type=float, default=None, help="time cursor, s of sim_time")
    p.add_argument("--zoom", type=int, default=0, help="mouse-wheel notches over the map")
    p.add_argument("--zoom-at", type=str, default=None, help="X,Y page pixel to zoom at")
    p.add_argument(
        "--click",
        type=str,
        action="append",
        default=[],
        metavar="X,Y",
        help="click this page pixel after loading (repeatable; 3D tab: 423,50)",
    )
    p.add_argument(
        "--wait-s", type=float, default=180.0, help="at most this long for the page to be drawn"
    )
    p.add_argument("--size", type=str, default="1600x1000")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if find_chromium() is None:
        print("error: chromium is not installed (apt-get install -y chromium)", file=sys.stderr)
        return 2
    try:
        size = tuple(int(x) for x in args.size.split("x"))
        zoom_at = tuple(float(x) for x in args.zoom_at.split(",")) if args.zoom_at else None
        clicks = [tuple(float(x) for x in c.split(",")) for c in args.click]
    except ValueError:
        print(f"error: --size {args.size!r} / --zoom-at: expected WxH / X,Y", file=sys.stderr)
        return 2
    fraction = None
    if args.when is not None:
        from groundstation.telemetry.replay import load

        fraction = args.when / load(args.recording).last_sim_time_s()
    server = serve(args.recording)
    url = server.url
    try:
        screenshot(
            url,
            args.out,
            wait_s=args.wait_s,
            size=size,
            zoom=args.zoom,
            zoom_at=zoom_at,
            when_fraction=fraction,
            clicks=clicks,
        )
    finally:
        server.stop()
    stats = pixel_stats(args.out)
    ok, why = rendered(stats)
    if args.json:
        print(json.dumps({"png": str(args.out), "url": url, "rendered": ok, "why": why, **stats}))
    else:
        print(f"{args.out}: {'rendered' if ok else 'NOT rendered'} ({why})")
    return 0 if ok else 1


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


if __name__ == "__main__":
    sys.exit(main())
