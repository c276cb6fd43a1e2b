"""Wind models: steady, Dryden turbulence (MIL-F-8785C, low altitude), discrete 1-cosine gusts.

Every model has `sample(t_s, p_ned_m, v_ned_mps) -> wind_ned_mps` (NED, m/s, the air's velocity
over ground; vectors are 3-tuples of floats, `dynamics.Vec3`). Stateful models (turbulence,
random gusts) must be sampled at non-decreasing t_s and draw from the numpy Generator given at
construction, so a seed reproduces the wind exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from sim_vehicle.dynamics import ZERO3, Vec3, vec3

FT_PER_M = 1.0 / 0.3048
NORMALS_BLOCK = 200  # turbulence samples whose normals are drawn at once (2 s at 100 Hz)
_SQRT3 = math.sqrt(3.0)


def _finite(obj: object, name: str, lo: float = -math.inf, hi: float = math.inf) -> None:
    v = getattr(obj, name)
    if not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(
            f"{type(obj).__name__}.{name}={v!r}: expected a finite number in [{lo}, {hi}]"
        )


def wind_from_to_ned(speed_mps: float, from_deg: float, speed_down_mps: float = 0.0) -> Vec3:
    """Wind vector (NED m/s) from a speed and the direction it comes FROM (deg, 0 = north)."""
    d = math.radians(from_deg)
    return -speed_mps * math.cos(d), -speed_mps * math.sin(d), float(speed_down_mps)


def ned_to_wind_from(wind_ned_mps: Vec3) -> tuple[float, float, float]:
    """(direction it comes FROM deg in [0, 360), horizontal speed m/s, down speed m/s)."""
    n, e, d = (float(x) for x in wind_ned_mps)
    speed = math.hypot(n, e)
    direction = math.degrees(math.atan2(-e, -n)) % 360.0 if speed > 0 else 0.0
    return direction, speed, d


@dataclass(frozen=True, kw_only=True)
class SteadyWind:
    """Constant wind: speed m/s, from_deg = direction it comes FROM, speed_down_mps vertical."""

    speed_mps: float = 0.0
    from_deg: float = 0.0
    speed_down_mps: float = 0.0

    def __post_init__(self) -> None:
        _finite(self, "speed_mps", 0.0, 100.0)
        _finite(self, "from_deg", -360.0, 360.0)
        _finite(self, "speed_down_mps", -50.0, 50.0)

    @cached_property
    def wind_ned_mps(self) -> Vec3:
        """The wind vector (computed once)."""
        return wind_from_to_ned(self.speed_mps, self.from_deg, self.speed_down_mps)

    def sample(self, t_s: float, p_ned_m: Vec3, v_ned_mps: Vec3 | None = None) -> Vec3:
        return self.wind_ned_mps


class DrydenScales(NamedTuple):
    """MIL-F-8785C low-altitude intensities (m/s) and length scales (m) at one altitude."""

    sigma_u_mps: float
    sigma_v_mps: float
    sigma_w_mps: float
    l_u_m: float
    l_v_m: float
    l_w_m: float


def _low_altitude_h_ft(alt_m: float) -> float:
    """The MIL-F-8785C low-altitude model's altitude in ft, clamped to 10..1000."""
    return min(max(alt_m * FT_PER_M, 10.0), 1000.0)


def _scales_at_h_ft(h_ft: float, sigma_w_mps: float) -> tuple[float, ...]:
    """``DrydenScales`` at a clamped altitude in ft, as a plain tuple (the turbulence's tick)."""
    den = 0.177 + 0.000823 * h_ft
    l_uv_m = h_ft / den**1.2 / FT_PER_M
    sigma_uv = sigma_w_mps / den**0.4
    return sigma_uv, sigma_uv, sigma_w_mps, l_uv_m, l_uv_m, h_ft / FT_PER_M


def dryden_low_altitude(alt_m: float, sigma_w_mps: float) -> DrydenScales:
    """MIL-F-8785C low altitude (h in ft, clamped to 10..1000): L_w = h,
    L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W20 (given here as sigma_w_mps),
    sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4."""
    return DrydenScales(*_scales_at_h_ft(_low_altitude_h_ft(alt_m), sigma_w_mps))


def _first_order(x: float, e: float, n: float) -> float:
    """Normalised first-order filter step: x' = e x + sqrt(1 - e^2) n, e = exp(-dt/T)."""
    return e * x + math.sqrt(max(0.0, 1.0 - e * e)) * n


def _second_order(
    x: tuple[float, float], r: float, e: float, n1: float, n2: float
) -> tuple[float, float]:
    """Normalised critically damped filter step, r = dt/T, e = exp(-r):
    Phi = e [[1+r, r], [-r, 1-r]], Q = I - Phi Phi^T, noise = chol(Q) n (2x2 Cholesky written out)."""
    a, b, c, d = e * (1.0 + r), e * r, -e * r, e * (1.0 - r)
    q11 = 1.0 - (a * a + b * b)
    q12 = -(a * c + b * d)
    q22 = 1.0 - (c * c + d * d)
    l11 = math.sqrt(max(q11, 0.0))
    l21 = q12 / l11 if l11 > 1e-12 else 0.0
    l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
    x1, x2 = x
    return a * x1 + b * x2 + l11 * n1, c * x1 + d * x2 + l21 * n1 + l22 * n2


class DrydenTurbulence:
    """Dryden turbulence, MIL-F-8785C low altitude, as exactly discretised shaping filters.

    u (along the mean wind): first order, autocorrelation sigma_u^2 exp(-tau/T_u);
    v (cross) and w (vertical): the Dryden second-order form (1 + sqrt(3) T s)/(1 + T s)^2, with
    autocorrelation sigma^2 exp(-tau/T)(1 - tau/(2T)); T = L / V with V the airspeed through the
    turbulence field (>= v_min_mps). Each filter's state is kept normalised to unit variance, so
    the output standard deviation is sigma even when T changes with altitude or speed.
    mean_from_deg orients u along the mean wind (the direction it comes FROM).
    """

    def __init__(
        self,
        *,
        sigma_w_mps: float,
        rng: np.random.Generator,
        mean_from_deg: float = 0.0,
        v_min_mps: float = 1.0,
        mean_wind_ned_mps: Vec3 = ZERO3,
    ) -> None:
        if not (math.isfinite(sigma_w_mps) and 0.0 <= sigma_w_mps <= 100.0):
            raise ValueError(
                f"DrydenTurbulence.sigma_w_mps={sigma_w_mps!r}: expected 0..100 m/s (= 0.1 W20)"
            )
        if not (math.isfinite(v_min_mps) and v_min_mps > 0.0):
            raise ValueError(f"DrydenTurbulence.v_min_mps={v_min_mps!r}: expected > 0 m/s")
        self.sigma_w_mps = float(sigma_w_mps)
        self.mean_from_deg = float(mean_from_deg)
        self.v_min_mps = float(v_min_mps)
        self.mean_wind_ned_mps = vec3(mean_wind_ned_mps, "mean_wind_ned_mps")
        self._rng = rng
        # Normalised states: u scalar, v and w two-vectors; started in the stationary law.
        self._xu = float(rng.standard_normal())
        self._xv = tuple(float(z) for z in rng.standard_normal(2))
        self._xw = tuple(float(z) for z in rng.standard_normal(2))
        self._t_s: float | None = None
        self._normals_block: list[float] = []  # drawn ahead (_normals)
        self._normals_i = 0
        self._scales_h_ft = self._scales_sigma_w = math.nan  # what _scales is for
        self._scales = _scales_at_h_ft(10.0, 0.0)  # DrydenScales' fields, a plain tuple
        self._to_key = math.nan  # mean_from_deg that _to_cs is for
        self._to_cs = (1.0, 0.0)

    def _normals(self) -> list[float]:
        """The next 5 standard normals of the generator: drawn in blocks of NORMALS_BLOCK, which
        gives the same numbers in the same order as ``standard_normal(5)`` per sample (a
        Generator's normals are one sequence however they are requested; the generator is this
        filter's alone, tests/sim_vehicle/test_vehicle_wind.py checks it)."""
        i = self._normals_i
        if i + 5 > len(self._normals_block):
            self._normals_block = self._rng.standard_normal(NORMALS_BLOCK * 5).tolist()
            i = 0
        self._normals_i = i + 5
        return self._normals_block[i : i + 5]

    def sample(self, t_s: float, p_ned_m: Vec3, v_ned_mps: Vec3 | None = None) -> Vec3:
        """Turbulence velocity (NED m/s) at t_s for a vehicle at p_ned_m moving at v_ned_mps.

        Called on every physics tick: plain float arithmetic, the scales recomputed only when
        the altitude (between 10 and 1000 ft) or the intensity changed."""
        sigma_w = self.sigma_w_mps
        if sigma_w <= 0.0:
            self._t_s = t_s
            return ZERO3
        h_ft = _low_altitude_h_ft(max(-p_ned_m[2], 0.0))
        if h_ft != self._scales_h_ft or sigma_w != self._scales_sigma_w:
            self._scales_h_ft, self._scales_sigma_w = h_ft, sigma_w
            self._scales = _scales_at_h_ft(h_ft, sigma_w)
        s_u, s_v, s_w, l_uv, _, l_w = self._scales
        v0, v1, v2 = ZERO3 if v_ned_mps is None else v_ned_mps
        m0, m1, m2 = self.mean_wind_ned_mps
        # The airspeed |v - mean| as the square root of the squares summed in order (what
        # numpy's dot product of the 3-vector gives here). Its rounding matters: at 100 Hz the
        # v and w filters' noise covariance Q = I - Phi Phi^T cancels to O(r^3), so a norm
        # rounded otherwise (hypot) moves the wind by ~1e-6 m/s within seconds (the golden
        # traces hold these digits).
        r0, r1, r2 = v0 - m0, v1 - m1, v2 - m2
        airspeed = max(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), self.v_min_mps)
        if self._t_s is not None:
            dt = t_s - self._t_s
            if dt < 0:
                raise ValueError(f"DrydenTurbulence.sample t_s={t_s!r}: went back from {self._t_s}")
            if dt > 0:
                n0, n1, n2, n3, n4 = self._normals()
                r_uv = dt * airspeed / l_uv  # u and v share the length scale: exp(-r) once
                e_uv = math.exp(-r_uv)
                self._xu = _first_order(self._xu, e_uv, n0)
                self._xv = _second_order(self._xv, r_uv, e_uv, n1, n2)
                r_w = dt * airspeed / l_w
                self._xw = _second_order(self._xw, r_w, math.exp(-r_w), n3, n4)
        self._t_s = t_s
        xv0, xv1 = self._xv
        xw0, xw1 = self._xw
        u = s_u * self._xu
        vv = s_v * 0.5 * (xv0 + _SQRT3 * xv1)
        w = s_w * 0.5 * (xw0 + _SQRT3 * xw1)
        # u along the direction the wind blows TO, v to its right, w down.
        if self._to_key != self.mean_from_deg:
            to = math.radians(self.mean_from_deg + 180.0)
            self._to_key, self._to_cs = self.mean_from_deg, (math.cos(to), math.sin(to))
        c, s = self._to_cs
        return c * u - s * vv, s * u + c * vv, w


@dataclass(frozen=True, kw_only=True)
class GustEvent:
    """A full 1-cosine gust: wind(t) = amp/2 (1 - cos(2 pi (t - start)/duration)) on [start, +dur]."""

    start_s: float
    duration_s: float
    peak_ned_mps: Vec3

    def __post_init__(self) -> None:
        _finite(self, "start_s", 0.0)
        _finite(self, "duration_s", 1e-3, 1e4)
        if len(self.peak_ned_mps) != 3 or not all(math.isfinite(x) for x in self.peak_ned_mps):
            raise ValueError(f"GustEvent.peak_ned_mps={self.peak_ned_mps!r}: expected 3 floats")

    def value(self, t_s: float) -> Vec3:
        x = (t_s - self.start_s) / self.duration_s
        if not 0.0 <= x <= 1.0:
            return ZERO3
        k = 0.5 * (1.0 - math.cos(2.0 * math.pi * x))
        p0, p1, p2 = self.peak_ned_mps
        return k * p0, k * p1, k * p2


class Gusts:
    """Discrete 1-cosine gusts: a fixed list of GustEvent plus optional random ones.

    Random gusts arrive as a Poisson process (rate_hz), horizontal, uniform direction, peak
    amp_mps, duration_s; generated lazily from rng as time advances.
    """

    def __init__(
        self,
        *,
        events: tuple[GustEvent, ...] = (),
        rate_hz: float = 0.0,
        amp_mps: float = 0.0,
        duration_s: float = 2.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and 0.0 <= rate_hz <= 10.0):
            raise ValueError(f"Gusts.rate_hz={rate_hz!r}: expected 0..10 1/s")
        if rate_hz > 0.0 and rng is None:
            raise ValueError("Gusts.rng=None: expected a numpy Generator when rate_hz > 0")
        self.events = list(events)
        self.rate_hz = float(rate_hz)
        self.amp_mps = float(amp_mps)
        self.duration_s = float(duration_s)
        self._rng = rng
        self._next_arrival_s: float | None = None

    def _generate_until(self, t_s: float) -> None:
        if self.rate_hz <= 0.0 or self._rng is None:
            return
        if self._next_arrival_s is None:
            self._next_arrival_s = float(self._rng.exponential(1.0 / self.rate_hz))
        while self._next_arrival_s <= t_s:
            heading = float(self._rng.uniform(0.0, 2.0 * math.pi))
            peak = (self.amp_mps * math.cos(heading), self.amp_mps * math.sin(heading), 0.0)
            self.events.append(
                GustEvent(
                    start_s=self._next_arrival_s, duration_s=self.duration_s, peak_ned_mps=peak
                )
            )
            self._next_arrival_s += float(self._rng.exponential(1.0 / self.rate_hz))
        horizon = t_s - 10.0 * max(self.duration_s, 1.0)
        self.events = [e for e in self.events if e.start_s + e.duration_s >= horizon]

    def sample(
        self, t_s: float, p_ned_m: Vec3 | None = None, v_ned_mps: Vec3 | None = None
    ) -> Vec3:
        """The sum of the events' ``GustEvent.value`` at t_s, in event order."""
        self._generate_until(t_s)
        g0 = g1 = g2 = 0.0
        for e in self.events:
            if e.start_s <= t_s <= e.start_s + e.duration_s:  # else it adds nothing
                x0, x1, x2 = e.value(t_s)
                g0, g1, g2 = g0 + x0, g1 + x1, g2 + x2
        return g0, g1, g2


def profile_scale(alt_m: float, full_alt_m: float) -> float:
    """ArduPilot SITL's square-law wind profile (SIM_WIND_T = 0): below full_alt_m
    (SIM_WIND_T_ALT) the steady wind is scaled by sqrt(alt / full_alt_m), 0 at or below the
    ground (SITL_State update_wind, libraries/SITL)."""
    if alt_m >= full_alt_m:
        return 1.0
    return math.sqrt(max(alt_m / full_alt_m, 0.0))


class CombinedWind:
    """Sum of models; the steady part can change with a first-order lag of time constant tc_s.

    profile_alt_m: None (default) for a steady wind at every altitude; a number for ArduPilot
    SITL's square-law profile below that altitude above home (`profile_scale`), applied to the
    steady part only as SITL does."""

    def __init__(
        self,
        *,
        steady: SteadyWind,
        turbulence: DrydenTurbulence | None = None,
        gusts: Gusts | None = None,
        tc_s: float = 0.0,
        profile_alt_m: float | None = None,
    ) -> None:
        self.steady = steady
        self.turbulence = turbulence
        self.gusts = gusts
        self.tc_s = float(tc_s)
        self.profile_alt_m = profile_alt_m
        self._mean_ned_mps = steady.wind_ned_mps
        self._t_s: float | None = None

    def set_steady(self, steady: SteadyWind) -> None:
        """New steady target; reached with time constant tc_s (instantly if tc_s == 0)."""
        self.steady = steady
        if self.tc_s <= 0.0:
            self._mean_ned_mps = steady.wind_ned_mps

    def sample(self, t_s: float, p_ned_m: Vec3, v_ned_mps: Vec3 | None = None) -> Vec3:
        target = self.steady.wind_ned_mps
        if self._t_s is not None and self.tc_s > 0.0:
            a = math.exp(-max(t_s - self._t_s, 0.0) / self.tc_s)
            b = 1.0 - a
            (m0, m1, m2), (t0, t1, t2) = self._mean_ned_mps, target
            self._mean_ned_mps = (a * m0 + b * t0, a * m1 + b * t1, a * m2 + b * t2)
        elif self.tc_s <= 0.0:
            self._mean_ned_mps = target
        self._t_s = t_s
        o0, o1, o2 = self._mean_ned_mps
        if self.profile_alt_m is not None:
            k = profile_scale(-p_ned_m[2], self.profile_alt_m)
            o0, o1, o2 = o0 * k, o1 * k, o2 * k
        turb = self.turbulence
        if turb is not None:
            turb.mean_wind_ned_mps = self._mean_ned_mps
            turb.mean_from_deg = self.steady.from_deg
            t0, t1, t2 = turb.sample(t_s, p_ned_m, v_ned_mps)
            o0, o1, o2 = o0 + t0, o1 + t1, o2 + t2
        if self.gusts is not None:
            g0, g1, g2 = self.gusts.sample(t_s)
            o0, o1, o2 = o0 + g0, o1 + g1, o2 + g2
        return o0, o1, o2
