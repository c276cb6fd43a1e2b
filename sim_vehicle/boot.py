"""When the simulated vehicle becomes usable after boot (pure; sim time in s).

``instant`` (the default): GPS, origin, home and the position estimate exist from t = 0, as
sim_vehicle always did. ``arducopter``: the cold-start timeline measured on ArduPilot SITL with
`run-arducopter -w` (tools/arducopter_steps.py, tests/data/arducopter/*.json, docs/vehicle.md):
"ArduPilot Ready" at 2.4 s, when it switches itself to STABILIZE (a GUIDED
accepted before is overridden: measured, GUIDED ACKed at 0.4 s, STABILIZE at 2.36 s), a
3D fix about 12 s after the connection, "EKF3 IMU0 origin set" and home at 20.0 s, "EKF3 IMU0 is
using GPS" at 41.6 s. Before the origin there is no position (no GLOBAL_POSITION_INT,
LOCAL_POSITION_NED or HOME_POSITION; GET_HOME_POSITION -> FAILED); before the EKF uses GPS,
SYS_STATUS shows the pre-arm check unhealthy and arming fails ("PreArm: Need Position Estimate").
``px4``: PX4 SITL's (SIH) at speed-up 1 (its README, measured): GPS 3D fix at 1 s, home at
2.2 s, EKF2 global position from 2.5 s, pre-flight checks passed (system_status STANDBY,
SYS_STATUS PREARM_CHECK healthy, armable) at 4.0 s (3.95 s measured); no STATUSTEXT for these events.
"""

from __future__ import annotations

from dataclasses import dataclass

BOOT_MODES = ("instant", "arducopter", "px4")
READY_TEXT = "ArduPilot Ready"  # the boot-mode change (STABILIZE) happens with it


@dataclass(frozen=True, kw_only=True)
class BootTimeline:
    ready_s: float = 0.0
    gps_fix_s: float = 0.0
    origin_s: float = 0.0
    ekf_gps_s: float = 0.0
    origin_text: str = "EKF3 IMU0 origin set"
    ekf_text: str = "EKF3 IMU0 is using GPS"

    @classmethod
    def named(cls, name: str) -> BootTimeline:
        if name == "instant":
            return cls()
        if name == "arducopter":
            return cls(ready_s=2.4, gps_fix_s=12.0, origin_s=20.0, ekf_gps_s=41.6)
        if name == "px4":
            return cls(gps_fix_s=1.0, origin_s=2.2, ekf_gps_s=4.0, origin_text="", ekf_text="")
        raise ValueError(f"--boot {name!r}: expected one of {', '.join(BOOT_MODES)}")

    def gps_ok(self, t_s: float) -> bool:
        return t_s >= self.gps_fix_s

    def origin_set(self, t_s: float) -> bool:
        return t_s >= self.origin_s

    def ekf_ready(self, t_s: float) -> bool:
        return t_s >= self.ekf_gps_s

    def events(self, t0_s: float, t1_s: float) -> list[str]:
        """STATUSTEXTs of the boot events in (t0, t1] (ArduPilot's wording), in order."""
        out = []
        if self.ready_s > 0.0 and t0_s < self.ready_s <= t1_s:
            out.append(READY_TEXT)
        if self.origin_text and self.origin_s > 0.0 and t0_s < self.origin_s <= t1_s:
            out.append(self.origin_text)
        if self.ekf_text and self.ekf_gps_s > 0.0 and t0_s < self.ekf_gps_s <= t1_s:
            out.append(self.ekf_text)
        return out
