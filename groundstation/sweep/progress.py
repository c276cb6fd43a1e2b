"""The sweep's progress: runs done, failed and the ETA; a tqdm bar on a terminal, else a plain
line at most every ``every_s`` seconds (and at the end)."""

from __future__ import annotations

import shutil
import sys
import time


def _eta(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    seconds = max(0, round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    def __init__(
        self,
        total: int,
        skipped: int = 0,
        *,
        stream=None,
        every_s: float = 5.0,
        bar: bool | None = None,
        clock=time.monotonic,
    ):
        self.total, self.skipped = total, skipped
        self.done = skipped  # finished runs (skipped ones included)
        self.failed = 0
        self.stream = stream or sys.stderr
        self.every_s, self.clock = every_s, clock
        self.t0 = clock()
        self._last = -1e9
        self._new = 0  # finished in this session: the ETA's rate
        use_bar = self.stream.isatty() if bar is None else bar
        self._bar = None
        if use_bar:
            from tqdm import tqdm

            # a terminal that reports 0 x 0 (a pty without a size) hides tqdm's bar: fall back
            size = shutil.get_terminal_size((100, 20))
            self._bar = tqdm(
                total=total,
                initial=skipped,
                file=self.stream,
                unit="run",
                ncols=min(size.columns, 120),
                nrows=size.lines,
                smoothing=0.1,
            )
            self._bar.set_postfix_str(self._postfix())

    def eta_s(self) -> float | None:
        if self._new == 0:
            return None
        rate = self._new / max(self.clock() - self.t0, 1e-9)
        return (self.total - self.done) / rate

    def _postfix(self) -> str:
        return f"failed {self.failed}" + (f", skipped {self.skipped}" if self.skipped else "")

    def line(self) -> str:
        return (
            f"sweep: {self.done}/{self.total} runs done, {self.failed} failed"
            + (f", {self.skipped} skipped (already done)" if self.skipped else "")
            + f", ETA {_eta(self.eta_s())}"
        )

    def update(self, failed: bool) -> None:
        self.done += 1
        self._new += 1
        self.failed += bool(failed)
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix_str(self._postfix())
            return
        now = self.clock()
        if now - self._last >= self.every_s or self.done == self.total:
            self._last = now
            print(self.line(), file=self.stream, flush=True)

    def say(self, msg: str) -> None:
        if self._bar is not None:
            self._bar.write(msg, file=self.stream)
        else:
            print(msg, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
