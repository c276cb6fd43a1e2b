"""Every UDP datagram of one lockstep flight, for checking that a change leaves the wire
byte-identical: fly ``missions/paper.toml`` from a source tree with every process's
``socket.socket`` recording what it sends and receives, then compare two captures.

    .venv/bin/python tools/wire_capture.py fly --tree /tmp/main-src --out /tmp/cap-main
    .venv/bin/python tools/wire_capture.py fly --tree . --out /tmp/cap-branch
    .venv/bin/python tools/wire_capture.py compare /tmp/cap-main /tmp/cap-branch

``--tree`` is a checkout (e.g. ``git archive COMMIT | tar -x -C DIR``) put first on PYTHONPATH, so
this venv runs that tree's code; a ``sitecustomize`` module in a temporary directory (also on
PYTHONPATH, inherited by the vehicle child) swaps ``socket.socket`` for a subclass that appends
each datagram to ``OUT/<pid>.bin``. A lockstep flight is deterministic: two flights of the same
code give the same bytes in both directions (checked, docs/performance.md), so any difference
is the change's. ``compare`` prints the datagram counts, sizes and hashes of each side and the
first differing datagrams; exit 1 when they differ.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

_SITE = """
import os, socket, struct
_dir = os.environ["WIRE_CAPTURE_DIR"]
_files = {}
class _Recording(socket.socket):
    __slots__ = ()
    def _log(self, tag, data):
        f = _files.get(os.getpid())
        if f is None:
            f = _files[os.getpid()] = open(os.path.join(_dir, f"{os.getpid()}.bin"), "ab")
        f.write(tag + struct.pack("<I", len(data)) + bytes(data))
    def sendto(self, data, *a):
        if self.type == socket.SOCK_DGRAM:
            self._log(b"S", data)
        return super().sendto(data, *a)
    def recvfrom(self, *a):
        r = super().recvfrom(*a)
        if self.type == socket.SOCK_DGRAM:
            self._log(b"R", r[0])
        return r
socket.socket = _Recording
import atexit
atexit.register(lambda: [f.close() for f in _files.values()])
"""


def fly(tree: Path, out: Path, plan: Path | None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.bin"):
        old.unlink()
    with tempfile.TemporaryDirectory() as site:
        (Path(site) / "sitecustomize.py").write_text(_SITE)
        env = dict(os.environ, WIRE_CAPTURE_DIR=str(out), PYTHONPATH=f"{site}:{tree}")
        gs = [sys.executable, "-m", "groundstation"]
        if plan is None:
            plan = Path(site) / "plan.json"
            subprocess.run(
                [*gs, "plan", "missions/paper.toml", "--out", str(plan)],
                cwd=tree,
                check=True,
                capture_output=True,
            )
        for f in out.glob("*.bin"):  # the planner's sockets, if any
            f.unlink()
        subprocess.run(
            [
                *gs,
                "fly",
                "missions/paper.toml",
                "--plan",
                str(plan),
                "--quiet",
                "--log-dir",
                str(out / "logs"),
            ],
            cwd=tree,
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )


def _load(d: Path) -> dict[str, list[bytes]]:
    """{'vehicle sent': [...], 'ground station sent': [...]} (who by the first frame's source)."""
    out = {}
    for p in sorted(d.glob("*.bin")):
        b, i, sent = p.read_bytes(), 0, []
        while i < len(b):
            n = struct.unpack_from("<I", b, i + 1)[0]
            if b[i : i + 1] == b"S":
                sent.append(b[i + 5 : i + 5 + n])
            i += 5 + n
        if sent:
            vehicle = len(sent[0]) > 6 and sent[0][5] == 1 and sent[0][6] == 1
            out["vehicle sent" if vehicle else "ground station sent"] = sent
    return out


def compare(a_dir: Path, b_dir: Path) -> int:
    a, b = _load(a_dir), _load(b_dir)
    same = True
    for side in sorted(set(a) | set(b)):
        xa, xb = a.get(side, []), b.get(side, [])
        for name, x in ((a_dir, xa), (b_dir, xb)):
            digest = hashlib.sha1(b"".join(x)).hexdigest()[:12]
            print(f"{side}: {name}: {len(x)} datagrams, {sum(map(len, x))} bytes, sha1 {digest}")
        diff = [i for i, (p, q) in enumerate(zip(xa, xb, strict=False)) if p != q]
        if xa == xb:
            print(f"{side}: identical")
        else:
            same = False
            print(f"{side}: DIFFER (lengths {len(xa)} / {len(xb)}, first differing {diff[:5]})")
    return 0 if same else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fly", help="fly the paper mission from --tree, capturing to --out")
    f.add_argument("--tree", type=Path, default=Path(__file__).resolve().parent.parent)
    f.add_argument("--out", type=Path, required=True)
    f.add_argument("--plan", type=Path, help="a plan file (default: plan first, not captured)")
    c = sub.add_parser("compare", help="compare two captures")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = ap.parse_args()
    if args.cmd == "fly":
        fly(args.tree.resolve(), args.out.resolve(), args.plan)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
