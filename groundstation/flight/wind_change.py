"""A step of the simulated vehicle's steady wind mid-mission (``wind.change_at_s``): at that
mission time the ground station sets the child vehicle's SIM_WIND_SPD and SIM_WIND_DIR by
PARAM_SET (the vehicle's own parameters, as an operator or a test would on ArduPilot SITL). It is
the simulated truth, like ``[wind]``: the planner is not told. Sent once and not read back (a
tick hook must not wait): over a lossy ``[link]`` the step can be lost, and the event says only
that it was sent."""

from __future__ import annotations

__all__ = ["WindChange"]


class WindChange:
    """``on_tick(k, estimate, control)`` once per mission tick (the loop's hook)."""

    def __init__(self, session, *, at_s: float, speed_mps: float, from_deg: float, dt_s: float):
        self.session, self.at_s, self.dt_s = session, float(at_s), float(dt_s)
        self.speed_mps, self.from_deg = float(speed_mps), float(from_deg)
        self.done = False

    def on_tick(self, k: int, estimate, control) -> None:
        if self.done or k * self.dt_s < self.at_s - 1e-9:
            return
        self.done = True
        link = self.session.link
        link.param_set("SIM_WIND_DIR", self.from_deg)
        link.param_set("SIM_WIND_SPD", self.speed_mps)
        self.session.event(
            f"wind change sent (simulated truth): SIM_WIND_SPD {self.speed_mps:g} m/s, "
            f"SIM_WIND_DIR {self.from_deg:g} deg"
        )
        self.session.log.events.append(
            f"t={k * self.dt_s:.1f} s: wind set to {self.speed_mps:g} m/s from {self.from_deg:g} deg"
        )
