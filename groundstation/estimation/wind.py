"""The steady wind from a hover, pure: what a multirotor's attitude and ground velocity say.

A multirotor holding a (nearly) steady ground velocity ``v`` in a steady wind ``w`` tilts its
thrust against the drag on its AIR-relative velocity ``v_air = v - w``. Its horizontal specific
force (thrust per unit mass) is, from its attitude (roll phi, pitch theta, yaw psi; ZYX Euler,
NED) and vertical balance ``T cos(theta) cos(phi) = g``::

    f_n = -g (cos psi sin theta cos phi + sin psi sin phi) / (cos theta cos phi)
    f_e = -g (sin psi sin theta cos phi - cos psi sin phi) / (cos theta cos phi)

and with the ground acceleration ``a`` (0 at a hover) ``f - a = D(|v_air|) v_air / |v_air|``,
``D`` the frame's drag law (m/s^2 against air speed). So::

    v_air = D^-1(|f - a|) (f - a) / |f - a|,      w = v - v_air.

``drag.DragLaw`` is ``D(s) = linear_per_s s + quadratic_per_m s^2`` (sim_vehicle: linear,
``SIM_DRAG_COEF``; ArduCopter SITL's frame: both terms, ``dynamics.ARDUCOPTER_SITL_DRAG``).
``HoverWind`` averages the per-sample winds of a hover (the turbulence and the attitude noise
average out; ``sigma_ne_mps`` is the mean's standard error). The attitude, not the ground
station's EKF drift: ArduCopter's velocity loop integrates the wind away (no drift at a hover),
its tilt does not.

In flight (``FlightWind``) the same balance holds with the ground acceleration ``a`` no longer 0:
each attitude sample is paired with the acceleration of the estimate's velocity over
``accel_span_s`` centred on it (a central difference: the sample is ``accel_span_s / 2`` late),
and the per-sample winds of the last ``window_s`` are averaged. The window is long enough to
average the attitude noise and the vehicle's manoeuvres, short enough to follow a change of
the steady wind within it.

Directions: ``from_deg`` is where the wind comes FROM (meteorological), the vector is where the
air moves TO (north, east) m/s, as ``planning.problem.wind_ne_mps``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..drag import G_MPS2, DragLaw

__all__ = [
    "FlightWind",
    "HoverWind",
    "WindEstimate",
    "mean_of",
    "air_velocity_ne_mps",
    "specific_force_ne_mps2",
    "speed_from_deg",
    "wind_from_hover_ne_mps",
]


def specific_force_ne_mps2(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """The horizontal thrust per unit mass (north, east) m/s^2 of a vehicle at this attitude
    whose thrust balances gravity vertically (module docstring)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    k = -G_MPS2 / (cp * cr)
    return np.array([k * (cy * sp * cr + sy * sr), k * (sy * sp * cr - cy * sr)])


def air_velocity_ne_mps(force_ne_mps2, drag: DragLaw) -> np.ndarray:
    """The air-relative velocity whose drag the net force ``force_ne_mps2`` (thrust minus the
    ground acceleration) balances: along it, at ``D^-1(|force|)``."""
    f = np.asarray(force_ne_mps2, dtype=float)
    mag = float(np.hypot(*f))
    if mag == 0.0:
        return np.zeros(2)
    return f * (drag.airspeed_mps(mag) / mag)


def wind_from_hover_ne_mps(
    roll_rad: float,
    pitch_rad: float,
    yaw_rad: float,
    v_ne_mps,
    drag: DragLaw,
    a_ne_mps2=(0.0, 0.0),
) -> np.ndarray:
    """The wind (north, east) m/s of one attitude sample at ground velocity ``v_ne_mps`` and
    ground acceleration ``a_ne_mps2``: ``w = v - v_air`` (module docstring)."""
    f = specific_force_ne_mps2(roll_rad, pitch_rad, yaw_rad) - np.asarray(a_ne_mps2, float)
    return np.asarray(v_ne_mps, dtype=float) - air_velocity_ne_mps(f, drag)


def speed_from_deg(wind_ne_mps) -> tuple[float, float]:
    """(speed m/s, the direction it comes FROM in degrees [0, 360)) of a (north, east) wind."""
    n, e = (float(x) for x in wind_ne_mps)
    speed = math.hypot(n, e)
    return speed, (math.degrees(math.atan2(-e, -n)) % 360.0 if speed > 0 else 0.0)


@dataclass(frozen=True)
class WindEstimate:
    """The mean wind of a hover (north, east) m/s, its standard error per axis, the samples."""

    wind_ne_mps: tuple[float, float]
    sigma_ne_mps: tuple[float, float]
    n_samples: int
    source: str  # "attitude"
    gust_mps: float = 0.0
    """The samples' own spread about the mean (m/s, ``hypot`` of the per-axis standard
    deviations): the gusts (and attitude noise) the vehicle met while sampling."""

    @property
    def speed_mps(self) -> float:
        return speed_from_deg(self.wind_ne_mps)[0]

    @property
    def from_deg(self) -> float:
        return speed_from_deg(self.wind_ne_mps)[1]

    def moved_from(self, other: WindEstimate | None, tol_mps: float) -> bool:
        """Whether this estimate differs from ``other`` by more than ``tol_mps`` (vector)."""
        if other is None:
            return True
        d = np.subtract(self.wind_ne_mps, other.wind_ne_mps)
        return float(np.hypot(*d)) > tol_mps

    def as_dict(self) -> dict:
        return {
            "wind_ne_mps": [round(x, 4) for x in self.wind_ne_mps],
            "speed_mps": round(self.speed_mps, 4),
            "from_deg": round(self.from_deg, 2),
            "sigma_ne_mps": [round(x, 4) for x in self.sigma_ne_mps],
            "n_samples": self.n_samples,
            "source": self.source,
            "gust_mps": round(self.gust_mps, 4),
        }


def mean_of(samples, source: str) -> WindEstimate | None:
    """The mean of per-sample winds (n, 2), its standard error and spread; None below 2."""
    if len(samples) < 2:
        return None
    a = np.vstack(samples)
    mean = a.mean(axis=0)
    std = a.std(axis=0, ddof=1)
    sigma = std / math.sqrt(len(a))
    return WindEstimate(
        wind_ne_mps=(float(mean[0]), float(mean[1])),
        sigma_ne_mps=(float(sigma[0]), float(sigma[1])),
        n_samples=len(a),
        source=source,
        gust_mps=float(np.hypot(*std)),
    )


@dataclass
class HoverWind:
    """Per-sample winds of a hover, averaged (``estimate``). Samples while the vehicle is not
    steady (ground speed above ``max_speed_mps``) are skipped: the model assumes a balance."""

    drag: DragLaw
    max_speed_mps: float = 1.0
    _samples: dict[str, list[np.ndarray]] = field(default_factory=lambda: {"attitude": []})

    def add_attitude(self, roll_rad: float, pitch_rad: float, yaw_rad: float, v_ne_mps) -> bool:
        """One attitude sample at ground velocity ``v_ne_mps``; False if skipped."""
        v = np.asarray(v_ne_mps, dtype=float)
        vals = (roll_rad, pitch_rad, yaw_rad, *v)
        if not all(math.isfinite(x) for x in vals) or float(np.hypot(*v)) > self.max_speed_mps:
            return False
        self._samples["attitude"].append(
            wind_from_hover_ne_mps(roll_rad, pitch_rad, yaw_rad, v, self.drag)
        )
        return True

    def count(self, source: str) -> int:
        return len(self._samples[source])

    def samples(self, source: str = "attitude") -> list[np.ndarray]:
        """``source``'s per-sample winds, in order (copies)."""
        return [w.copy() for w in self._samples[source]]

    def estimate(self, source: str = "attitude") -> WindEstimate | None:
        """The mean of ``source``'s samples and its standard error; None without 2 samples."""
        return mean_of(self._samples[source], source)


@dataclass
class FlightWind:
    """Per-sample winds in flight (module docstring), averaged over the last ``window_s``
    (``estimate``). ``add`` takes one attitude sample with the estimate's ground velocity at the
    same time; the acceleration is the velocity's central difference over ``accel_span_s``, so
    a sample's wind is known ``accel_span_s / 2`` after it. Non-finite samples are skipped."""

    drag: DragLaw
    window_s: float = 15.0
    accel_span_s: float = 1.0
    _pending: deque = field(default_factory=deque)  # (t, roll, pitch, yaw, v) not yet centred
    _winds: deque = field(default_factory=deque)  # (t, wind)
    _sum: np.ndarray = field(default_factory=lambda: np.zeros(2))  # every sample's, for the
    _n: int = 0  # long mean (``long_mean_ne_mps``)

    def __post_init__(self) -> None:
        for name in ("window_s", "accel_span_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"FlightWind.{name}={v!r}: expected a finite number > 0")

    def add(self, t_s: float, roll_rad: float, pitch_rad: float, yaw_rad: float, v_ne_mps) -> None:
        v = np.asarray(v_ne_mps, dtype=float)
        if not all(math.isfinite(x) for x in (t_s, roll_rad, pitch_rad, yaw_rad, *v)):
            return
        q = self._pending
        q.append((float(t_s), roll_rad, pitch_rad, yaw_rad, v))
        half = 0.5 * self.accel_span_s
        while len(q) >= 3 and q[-1][0] - q[0][0] >= self.accel_span_s - 1e-9:
            t_mid = q[0][0] + half
            i = min(range(1, len(q) - 1), key=lambda j: abs(q[j][0] - t_mid))
            t, roll, pitch, yaw, v_mid = q[i]
            a = (q[-1][4] - q[0][4]) / (q[-1][0] - q[0][0])
            w = wind_from_hover_ne_mps(roll, pitch, yaw, v_mid, self.drag, a_ne_mps2=a)
            self._winds.append((t, w))
            self._sum, self._n = self._sum + w, self._n + 1
            q.popleft()
        while self._winds and self._winds[-1][0] - self._winds[0][0] > self.window_s + 1e-9:
            self._winds.popleft()

    def seed(self, winds) -> None:
        """Earlier per-sample winds (e.g. the hover's) into the long mean only."""
        for w in winds:
            w = np.asarray(w, dtype=float)
            if np.all(np.isfinite(w)):
                self._sum, self._n = self._sum + w, self._n + 1

    def long_mean_ne_mps(self) -> np.ndarray | None:
        """The mean of every sample so far (the seed's included), or None without one."""
        return None if self._n == 0 else self._sum / self._n

    def span_s(self) -> float:
        """The time the window's samples cover (s)."""
        w = self._winds
        return 0.0 if len(w) < 2 else w[-1][0] - w[0][0]

    def estimate(self) -> WindEstimate | None:
        """The window's mean wind and its standard error; None without 2 samples."""
        return mean_of([w for _, w in self._winds], "attitude in flight")
