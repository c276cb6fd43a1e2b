"""EKF configuration: the physical quantities the process and measurement noise derive from.

Every field is SI with its unit in the name. Defaults match the simulated ArduCopter-like vehicle
(onboard velocity loop without integrator, linear drag, steady wind + Dryden turbulence) and a
GPS-grade receiver (1 m horizontal, 0.1 m/s velocity, 5 Hz).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from scipy.stats import chi2


@functools.lru_cache(maxsize=64)
def _gate_thresholds(probability: float) -> tuple[float, ...]:
    """Chi-square quantiles at ``probability`` for 1..6 dof (cached: chi2.ppf costs ~1 ms and
    the filter derives a config per airspeed bucket)."""
    return tuple(float(chi2.ppf(probability, dof)) for dof in range(1, 7))


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise ValueError(f"EkfConfig.{name} = {value!r}: expected a finite number > 0")


def _check_nonnegative(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
        raise ValueError(f"EkfConfig.{name} = {value!r}: expected a finite number >= 0")


def _check_count(name: str, value: int) -> None:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
        raise ValueError(f"EkfConfig.{name} = {value!r}: expected an integer >= 1")


@dataclass(frozen=True, kw_only=True)
class EkfConfig:
    """Physical model of the vehicle, the wind and the GPS, plus the filter's housekeeping.

    Vehicle (horizontal, per axis, NED): ``a_cmd = Kp (v_cmd - v)`` clipped to ``|a_cmd| <= a_max``
    (Euclidean norm over north/east), ``dv/dt = a_cmd - k_drag (v - w) + a_noise``.
    Wind ``w = w_steady + w_turb``: the steady part is a slow random walk, the turbulence a
    first-order Gauss-Markov process (Dryden longitudinal form) of standard deviation
    ``turbulence_sigma_mps`` and correlation time ``turbulence_time_constant_s`` (= L / V).
    Vertical: nearly-constant velocity driven by white acceleration noise.
    """

    velocity_gain_per_s: float = 2.0  # Kp, PSC_VELXY_P [1/s]
    # k_drag [1/s]. 0: a vehicle whose velocity loop integrates the offset away (ArduCopter,
    # PSC_VELXY_I > 0): no drift state (g = 0), v -> v_cmd with the command held; wind and
    # turbulence then do not enter the model (their states stay at the prior, unobserved).
    drag_per_s: float = 0.3
    accel_max_mps2: float = 9.80665  # |a_cmd| limit = g tan(ANGLE_MAX = 45 deg) [m/s^2]
    accel_noise_density_mps2_rthz: float = 0.0  # white unmodelled horizontal acceleration
    turbulence_sigma_mps: float = 0.5  # Dryden intensity per horizontal axis [m/s]
    turbulence_time_constant_s: float = 30.0  # Dryden L_u / V: 150 m at 30 m AGL, 5 m/s [s]
    # If set, the correlation time is scheduled as L / V from the estimated airspeed
    # V = |v - w_steady| (>= turbulence_min_airspeed_mps), as in the Dryden model; the fixed
    # turbulence_time_constant_s is then unused.
    turbulence_length_scale_m: float | None = 150.0  # Dryden L_u at 30 m AGL (MIL-F-8785C)
    turbulence_min_airspeed_mps: float = 1.0
    # The first-order model's driving PSD 2 sigma^2 / tau is scaled to the mean of the Dryden
    # along-wind (first order, factor 1) and cross-wind (second order, factor 3/2) spectra at
    # frequencies above 1/tau, where the filter works (horizontal axes see both).
    turbulence_psd_factor: float = 1.25
    steady_wind_walk_mps_rts: float = 0.01  # random walk of the mean wind [m/s/sqrt(s)]
    wind_prior_sigma_mps: float = 5.0  # prior std of the steady wind per axis [m/s]
    vertical_accel_noise_density_mps2_rthz: float = 0.3  # [m/s^2/sqrt(Hz)]
    # Vertical loop (used when the ground station sends vertical commands):
    # a_z = clip(Kp_z (v_cmd_d - v_d), +-vertical_accel_max_mps2) - k_drag v_d
    vertical_velocity_gain_per_s: float = 5.0  # Kp_z, PSC_VELZ_P [1/s]
    vertical_accel_max_mps2: float = 5.0  # SIM_ACCZ_MAX [m/s^2]
    vertical_velocity_prior_sigma_mps: float = 1.0  # used when a fix carries no vertical velocity
    horizontal_velocity_prior_sigma_mps: float = 5.0  # used when a fix carries no velocity
    gps_horizontal_sigma_m: float = 1.0  # per axis
    gps_vertical_sigma_m: float = 1.5
    gps_velocity_sigma_mps: float = 0.1  # per axis
    # Time from a fix's sample to the time stamp it carries [s]: 0 when GPS_RAW_INT.time_usec is
    # the sample time (sim_vehicle's wire contract); the GPS lag when it is the time the
    # autopilot received the fix (ArduPilot: AP_GPS::send_mavlink_gps_raw sends
    # last_fix_time_ms). The filter fuses each fix at t_s - gps_stamp_lag_s.
    gps_stamp_lag_s: float = 0.0
    # Time from a command's stamp (when the ground station sent it, vehicle clock) to when the
    # vehicle's velocity starts following it [s]: 0 for sim_vehicle (it acts on the next 10 ms
    # tick); ArduCopter's identified delay + lag (control/arducopter.py) for ArduCopter.
    command_delay_s: float = 0.0
    # A fix with the same values as one of the last 32 is a repeat (sim_vehicle's noisy GPS never
    # gives the same fix twice). False for a noise-free GPS (ArduPilot SITL, SIM_GPS1_NOISE 0):
    # a hovering vehicle reports the same position in every fix; only the time stamp tells.
    duplicate_by_value: bool = True
    use_reported_eph: bool = False  # GPS_RAW_INT.eph is HDOP*100, not metres: off by default
    gate_probability: float = 0.999  # chi-square innovation gate
    degraded_timeout_s: float = 1.0  # no accepted fix for this long -> DEGRADED
    init_min_fixes: int = 3  # accepted fixes before the status leaves INITIALISING
    reinit_after_gated: int = 5  # consecutive gated fixes -> re-initialise from the latest fix
    history_s: float = 2.0  # out-of-sequence window (late measurements and commands are replayed)
    clock_reset_s: float = 10.0  # a fix this much older than the window: vehicle rebooted, restart
    process_noise_scale: float = 1.0  # multiplies every process-noise density (tests use it)
    _gate_thresholds: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in (
            "velocity_gain_per_s",
            "accel_max_mps2",
            "turbulence_sigma_mps",
            "turbulence_time_constant_s",
            "wind_prior_sigma_mps",
            "vertical_velocity_prior_sigma_mps",
            "horizontal_velocity_prior_sigma_mps",
            "gps_horizontal_sigma_m",
            "gps_vertical_sigma_m",
            "gps_velocity_sigma_mps",
            "degraded_timeout_s",
            "history_s",
            "clock_reset_s",
            "process_noise_scale",
            "turbulence_min_airspeed_mps",
            "turbulence_psd_factor",
            "vertical_velocity_gain_per_s",
            "vertical_accel_max_mps2",
        ):
            _check_positive(name, getattr(self, name))
        for name in (
            "drag_per_s",
            "gps_stamp_lag_s",
            "command_delay_s",
            "accel_noise_density_mps2_rthz",
            "steady_wind_walk_mps_rts",
            "vertical_accel_noise_density_mps2_rthz",
        ):
            _check_nonnegative(name, getattr(self, name))
        if self.turbulence_length_scale_m is not None:
            _check_positive("turbulence_length_scale_m", self.turbulence_length_scale_m)
        for name in ("init_min_fixes", "reinit_after_gated"):
            _check_count(name, getattr(self, name))
        if not isinstance(self.duplicate_by_value, bool):
            raise ValueError(
                f"EkfConfig.duplicate_by_value = {self.duplicate_by_value!r}: expected a bool"
            )
        if not isinstance(self.use_reported_eph, bool):
            raise ValueError(
                f"EkfConfig.use_reported_eph = {self.use_reported_eph!r}: expected a bool"
            )
        p = self.gate_probability
        if not (isinstance(p, float) and 0.0 < p < 1.0):
            raise ValueError(f"EkfConfig.gate_probability = {p!r}: expected a float in (0, 1)")
        a = self.velocity_gain_per_s + self.drag_per_s
        beta = 1.0 / self.turbulence_time_constant_s
        if abs(a - beta) < 1e-3 * a:
            raise ValueError(
                f"EkfConfig.turbulence_time_constant_s = {self.turbulence_time_constant_s!r}: "
                f"expected 1/tau to differ from Kp + k_drag = {a!r} 1/s (closed-form transition)"
            )
        object.__setattr__(self, "_gate_thresholds", _gate_thresholds(p))

    def scheduled_variant(self, turbulence_time_constant_s: float) -> EkfConfig:
        """This config with a fixed turbulence correlation time (from
        ``turbulence_time_constant_at``) and no length scale: what
        ``dataclasses.replace(self, turbulence_time_constant_s=tau, turbulence_length_scale_m=None)``
        gives, without re-running ``__post_init__``'s checks (13 us; the EKF makes one per
        airspeed bucket, ~200 per flight). They cannot fail for such a tau: it is positive and
        finite, 1/tau <= (Kp + k_drag) / 2 keeps the transition's check, and the gate's
        probability (hence ``_gate_thresholds``) is this config's. Equal (``==``, ``hash``) to
        replace's result (tests/estimation/test_metrics_and_boundaries.py)."""
        tau = float(turbulence_time_constant_s)
        if not (math.isfinite(tau) and tau >= 2.0 / self.response_rate_per_s):
            raise ValueError(
                f"turbulence_time_constant_s = {turbulence_time_constant_s!r}: expected a finite "
                f"time >= 2 / (Kp + k_drag) = {2.0 / self.response_rate_per_s!r} s"
            )
        variant = object.__new__(EkfConfig)
        d = variant.__dict__
        d.update(self.__dict__)
        d["turbulence_time_constant_s"] = tau
        d["turbulence_length_scale_m"] = None
        return variant

    def turbulence_time_constant_at(self, airspeed_mps: float) -> float:
        """Dryden correlation time L / V at an airspeed [s]; 1/tau kept <= (Kp + k_drag) / 2."""
        if self.turbulence_length_scale_m is None:
            return self.turbulence_time_constant_s
        v = max(airspeed_mps, self.turbulence_min_airspeed_mps)
        return max(self.turbulence_length_scale_m / v, 2.0 / self.response_rate_per_s)

    # cached_property (the instance's __dict__, not a field: ==, hash and replace are as before):
    # the EKF reads these a few thousand times per flight

    @functools.cached_property
    def response_rate_per_s(self) -> float:
        """a = Kp + k_drag: the rate at which the ground velocity converges [1/s]."""
        return self.velocity_gain_per_s + self.drag_per_s

    @functools.cached_property
    def drift_gain(self) -> float:
        """g = k_drag / (Kp + k_drag): drift d = g (w - v_cmd) per m/s of wind minus command
        (0 without drag: no drift)."""
        return self.drag_per_s / self.response_rate_per_s

    def gate_threshold(self, dof: int) -> float:
        """Chi-square quantile at gate_probability for a measurement of ``dof`` components."""
        if not 1 <= dof <= len(self._gate_thresholds):
            raise ValueError(f"dof = {dof!r}: expected 1..{len(self._gate_thresholds)}")
        return self._gate_thresholds[dof - 1]
