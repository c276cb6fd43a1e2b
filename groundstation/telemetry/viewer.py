"""Opening a recording in Rerun's viewer: the native viewer (``--view``) or the web one (``--web``).

Both use the ``rerun`` executable that rerun-sdk installs with the package (the ``rerun_cli``
package, the same binary as the ``rerun`` script beside ``sys.executable``), so running
``.venv/bin/groundstation`` by path without the venv on PATH finds it. Nothing is downloaded:
the web viewer is the WebAssembly build bundled in rerun-sdk, served on 127.0.0.1.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

# A native viewer that has not exited this long after its start is taken as opened: one without
# a usable display exits within about a second (measured: 0.3-0.6 s with DISPLAY=:99 and no X).
VIEW_SETTLE_S = 3.0
SERVE_TIMEOUT_S = 30.0  # the web server listens within ~0.1 s; generous for a loaded machine


def find_rerun() -> str | None:
    """The ``rerun`` viewer executable installed with rerun-sdk, else one on PATH; None if none."""
    try:
        import rerun_cli  # rerun-sdk's package holding the compiled viewer binary

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file() and os.access(exe, os.X_OK):
            return str(exe)
    except ImportError:
        pass
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("rerun")


def has_display(environ=os.environ) -> bool:
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


@dataclass
class ViewResult:
    opened: bool
    message: str
    pid: int | None = None


def open_native(path: Path, *, settle_s: float = VIEW_SETTLE_S, environ=None) -> ViewResult:
    """Start the native viewer on ``path`` (detached) and tell an opened one from a dead one.

    No display: not started, and the message suggests ``--web``. Started: waits ``settle_s``;
    a viewer that exited by then is reported with its exit code and last line of stderr.
    """
    env = dict(os.environ if environ is None else environ)
    web = f"groundstation replay {path} --web"
    if not has_display(env):
        return ViewResult(
            False,
            "viewer: no display (DISPLAY and WAYLAND_DISPLAY unset): cannot open the native "
            f"viewer here; serve it to a browser instead: {web}",
        )
    exe = find_rerun()
    if exe is None:
        return ViewResult(
            False, "viewer: the rerun viewer is not installed (pip install rerun-sdk)"
        )
    err = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [exe, str(path)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=err,
        start_new_session=True,
        env=env,
    )
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    if proc.poll() is None:
        err.close()  # it runs on (a new session: it outlives us); its stderr goes nowhere now
        return ViewResult(True, f"viewer: opened {path} (pid {proc.pid})", proc.pid)
    err.seek(0)
    lines = [x for x in err.read().decode(errors="replace").splitlines() if x.strip()]
    err.close()
    last = _plain(lines[-1]) if lines else "no output"
    return ViewResult(
        False,
        f"viewer: the rerun viewer exited at once (exit code {proc.returncode}: {last}); "
        f"is the display {env.get('DISPLAY') or env.get('WAYLAND_DISPLAY')!r} usable? "
        f"Or serve it to a browser: {web}",
    )


def _plain(line: str) -> str:
    """A log line without its ANSI colours, shortened."""
    import re

    line = re.sub(r"\x1b\[[0-9;]*m", "", line).strip()
    return line if len(line) <= 200 else line[:197] + "..."


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port: int) -> bool:
    """Whether something accepts TCP connections on the loopback ``port``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def web_url(web_port: int, grpc_port: int) -> str:
    """The page that opens the recording served on ``grpc_port`` in the viewer on ``web_port``."""
    source = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    return f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(source, safe='')}"


def optimized_copy(path: Path, exe: str) -> Path | None:
    """A compacted copy of the recording (``rerun rrd optimize``) in a temporary file, or None.

    A flight's file holds one small chunk per entity and flush (~1500 for the paper mission); the
    web viewer, rendering on the CPU, needs ~60 s to ingest those and ~25 s for the ~280 chunks
    of the compacted copy (measured with headless Chromium on this 2-core machine). The copy is
    equivalent (same rows) and the recording itself is left as written. The caller deletes it.
    """
    fd, tmp = tempfile.mkstemp(prefix="replay-web-", suffix=".rrd")
    with os.fdopen(fd, "wb") as out:
        r = subprocess.run(
            [exe, "rrd", "optimize", str(path)],
            stdout=out,
            stderr=subprocess.DEVNULL,
            timeout=120,
            check=False,
        )
    if r.returncode != 0 or os.path.getsize(tmp) == 0:
        os.unlink(tmp)
        return None
    return Path(tmp)


@dataclass
class WebServer:
    """A running ``rerun --serve-web``: its process, the URL to open; :meth:`stop` ends both."""

    proc: subprocess.Popen
    url: str
    copy: Path | None = None  # the compacted copy it serves, deleted at stop

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.copy is not None:
            self.copy.unlink(missing_ok=True)


def serve_web(
    path: Path,
    *,
    web_port: int = 0,
    grpc_port: int = 0,
    timeout_s: float = SERVE_TIMEOUT_S,
    optimize: bool = True,
) -> WebServer:
    """Serve ``path`` in the bundled web viewer on 127.0.0.1; the caller stops it (``.stop()``).

    ``rerun --serve-web`` loads the file into its gRPC proxy and hosts the viewer's page; the
    page connects back to the proxy. Ports 0 pick free ones. ``optimize`` serves a compacted
    copy (:func:`optimized_copy`). Raises RuntimeError (one line) when the server does not
    come up.
    """
    if not Path(path).is_file():
        raise RuntimeError(f"recording {str(path)!r}: not found")
    exe = find_rerun()
    if exe is None:
        raise RuntimeError("the rerun viewer is not installed (pip install rerun-sdk)")
    copy = optimized_copy(path, exe) if optimize else None
    web_port = web_port or _free_port()
    grpc_port = grpc_port or _free_port()
    err = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [
            exe,
            "--serve-web",
            "--bind",
            "127.0.0.1",
            "--web-viewer-port",
            str(web_port),
            "--port",
            str(grpc_port),
            str(copy or path),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=err,
    )
    server = WebServer(proc, web_url(web_port, grpc_port), copy)
    deadline = time.monotonic() + timeout_s
    while not (listening(web_port) and listening(grpc_port)):
        if proc.poll() is not None or time.monotonic() > deadline:
            server.stop()
            err.seek(0)
            lines = [x for x in err.read().decode(errors="replace").splitlines() if x.strip()]
            why = _plain(lines[-1]) if lines else f"exit code {proc.returncode}"
            raise RuntimeError(f"the web viewer did not start on 127.0.0.1:{web_port} ({why})")
        time.sleep(0.05)
    err.close()
    return server
