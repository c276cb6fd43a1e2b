"""Per-link telemetry stream schedule in simulated time (integer microseconds). Pure.

Messages are due on the grid of their interval; at most one per message per tick (no bursts
after a pause). Emission order within one tick follows STREAM_ORDER.
"""

from __future__ import annotations

# Message ids (common / ardupilotmega).
HEARTBEAT = 0
SYS_STATUS = 1
GPS_RAW_INT = 24
ATTITUDE = 30
LOCAL_POSITION_NED = 32
GLOBAL_POSITION_INT = 33
POSITION_TARGET_LOCAL_NED = 85
SIM_STATE = 108
WIND = 168
HOME_POSITION = 242
EXTENDED_SYS_STATE = 245

DEFAULT_INTERVALS_US: dict[int, int] = {
    HEARTBEAT: 1_000_000,
    SYS_STATUS: 500_000,
    GPS_RAW_INT: 200_000,  # by default one per fix whatever the GPS rate
    GLOBAL_POSITION_INT: 100_000,
    LOCAL_POSITION_NED: 100_000,
    ATTITUDE: 100_000,
    EXTENDED_SYS_STATE: 1_000_000,
    HOME_POSITION: 1_000_000,
    SIM_STATE: 100_000,
    POSITION_TARGET_LOCAL_NED: 100_000,
    WIND: 1_000_000,
}
STREAM_ORDER: tuple[int, ...] = tuple(DEFAULT_INTERVALS_US)

# REQUEST_DATA_STREAM groups (ArduCopter's assignment, restricted to what we send).
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    2: (SYS_STATUS, GPS_RAW_INT, POSITION_TARGET_LOCAL_NED),  # EXTENDED_STATUS
    6: (GLOBAL_POSITION_INT, LOCAL_POSITION_NED),  # POSITION
    10: (ATTITUDE, SIM_STATE),  # EXTRA1
    12: (WIND, EXTENDED_SYS_STATE),  # EXTRA3
}
DATA_STREAM_GROUPS[0] = tuple(m for g in DATA_STREAM_GROUPS.values() for m in g)  # ALL

MAX_INTERVAL_US = 60_000_000
MIN_INTERVAL_US = 10_000  # the physics tick


class StreamSchedule:
    """Intervals (us; -1 = stopped) and next due times for one link."""

    def __init__(self) -> None:
        self.intervals_us: dict[int, int] = dict(DEFAULT_INTERVALS_US)
        self._next_due_us: dict[int, int] = {m: 0 for m in STREAM_ORDER}
        self.last_sent_us: dict[int, int] = {}
        self._explicit: set[int] = set()  # ids whose interval a client has set
        self._earliest_due_us = 0  # no periodic stream is due before this (due()'s early out)

    def set_interval(self, msg_id: int, interval_us: int, now_us: int) -> None:
        """interval_us: > 0 interval, 0 default, -1 stop. Raises ValueError for unknown ids."""
        if msg_id not in DEFAULT_INTERVALS_US:
            raise ValueError(f"message id {msg_id}: not a stream this vehicle sends")
        if interval_us == 0:
            iv = DEFAULT_INTERVALS_US[msg_id]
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
        """Periodic messages due at now_us (GPS_RAW_INT excluded: it goes with fixes)."""
        if now_us < self._earliest_due_us:  # nothing due (9 ticks in 10): skip the scan
            return []
        out = []
        for m in STREAM_ORDER:
            iv = self.intervals_us[m]
            if iv <= 0 or m == GPS_RAW_INT:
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
            for m in STREAM_ORDER
            if m != GPS_RAW_INT and self.intervals_us[m] > 0
        ]
        return min(due, default=1 << 62)

    def gps_due(self, now_us: int, tick_us: int) -> bool:
        """True if a newly delivered fix should go out as GPS_RAW_INT now: every fix by
        default; at most one per interval once a client has set one."""
        iv = self.intervals_us[GPS_RAW_INT]
        if iv <= 0:
            return False
        if GPS_RAW_INT not in self._explicit:
            self.last_sent_us[GPS_RAW_INT] = now_us
            return True
        last = self.last_sent_us.get(GPS_RAW_INT)
        if last is not None and now_us - last < iv - tick_us // 2:
            return False
        self.last_sent_us[GPS_RAW_INT] = now_us
        return True
