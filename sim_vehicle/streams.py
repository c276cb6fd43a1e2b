"""Per-link telemetry stream schedule in simulated time (integer microseconds). Pure.

Messages are due on the grid of their interval; at most one per message per tick (no bursts
after a pause). Emission order within one tick follows the order of the default intervals. The
message ids and their defaults are the caller's (``mavlink_server``, from pymavlink's constants);
one of them (``per_fix_id``, GPS_RAW_INT) goes out with each new GPS fix instead of on a grid.
"""

from __future__ import annotations

from collections.abc import Mapping

MAX_INTERVAL_US = 60_000_000
MIN_INTERVAL_US = 10_000  # the physics tick


class StreamSchedule:
    """Intervals (us; -1 = stopped) and next due times for one link."""

    def __init__(
        self, default_intervals_us: Mapping[int, int], per_fix_id: int, *, repeat_fix: bool = True
    ) -> None:
        self._defaults_us = dict(default_intervals_us)
        self._order = tuple(self._defaults_us)
        self._per_fix_id = per_fix_id
        self._repeat_fix = repeat_fix  # asked faster than the GPS: the latest fix again (gps_due)
        self.intervals_us: dict[int, int] = dict(self._defaults_us)
        self._next_due_us: dict[int, int] = {m: 0 for m in self._order}
        self.last_sent_us: dict[int, int] = {}
        self._explicit: set[int] = set()  # ids whose interval a client has set
        self._earliest_due_us = 0  # no periodic stream is due before this (due()'s early out)

    def set_interval(self, msg_id: int, interval_us: int, now_us: int) -> None:
        """interval_us: > 0 interval, 0 default, -1 stop. Raises ValueError for unknown ids."""
        if msg_id not in self._defaults_us:
            raise ValueError(f"message id {msg_id}: not a stream this vehicle sends")
        if interval_us == 0:
            iv = self._defaults_us[msg_id]
            self._explicit.discard(msg_id)
        elif interval_us < 0:
            iv = -1
        else:
            iv = min(max(int(interval_us), MIN_INTERVAL_US), MAX_INTERVAL_US)
        if interval_us != 0:
            self._explicit.add(msg_id)
        self.intervals_us[msg_id] = iv
        if iv > 0:  # on the grid of multiples of the interval, strictly after now
            self._next_due_us[msg_id] = (now_us // iv + 1) * iv
        self._earliest_due_us = self._earliest()

    def interval_us(self, msg_id: int) -> int:
        """Current interval (us), -1 if stopped, 0 if not a stream we send."""
        return self.intervals_us.get(msg_id, 0)

    def due(self, now_us: int) -> list[int]:
        """Periodic messages due at now_us (``per_fix_id`` excluded: it goes with fixes)."""
        if now_us < self._earliest_due_us:  # nothing due (9 ticks in 10): skip the scan
            return []
        out = []
        for m in self._order:
            iv = self.intervals_us[m]
            if iv <= 0 or m == self._per_fix_id:
                continue
            if now_us >= self._next_due_us[m]:
                out.append(m)
                self._next_due_us[m] = (now_us // iv + 1) * iv
                self.last_sent_us[m] = now_us
        self._earliest_due_us = self._earliest()
        return out

    def _earliest(self) -> int:
        """The first time any periodic stream is due (a lower bound after a change)."""
        due = [
            self._next_due_us[m]
            for m in self._order
            if m != self._per_fix_id and self.intervals_us[m] > 0
        ]
        return min(due, default=1 << 62)

    def gps_due(self, now_us: int, tick_us: int, *, new_fix: bool, fix_interval_us: int) -> bool:
        """True if ``per_fix_id`` should go out now (built from the latest fix): every new fix by
        default; once a client has set an interval, at most one per interval, and with
        ``repeat_fix`` where that interval is shorter than the fix period also the latest fix
        again once it has passed. ArduCopter streams GPS_RAW_INT at the asked rate (its SITL asked
        for 10 Hz with a 5 Hz GPS sends each fix twice, the same time_usec: measured); PX4 sends
        only new fixes (asked for 20 Hz, its SITL sends its ~10 Hz fixes once each: measured;
        src/modules/mavlink/streams/GPS_RAW_INT.hpp). A ground station over a lossy link asks
        for its fixes in copies so."""
        m = self._per_fix_id
        iv = self.intervals_us[m]
        if iv <= 0:
            return False
        last = self.last_sent_us.get(m)
        if m not in self._explicit:
            send = new_fix
        else:
            due = last is None or now_us - last >= iv - tick_us // 2
            faster = self._repeat_fix and iv < fix_interval_us
            send = (due or faster) if new_fix else (faster and due and last is not None)
        if send:
            self.last_sent_us[m] = now_us
        return send
