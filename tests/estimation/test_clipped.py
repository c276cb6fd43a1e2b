"""The clipped-loop prediction (clipped.clipped_flow) against an independent fine integration.

Reference: scipy's DOP853 at rtol 1e-12 on the continuous model, split at the clipping boundary
by an event (so the kink of the norm clip never sits inside a reference step), with the
covariance of the process noise integrated as the Lyapunov ODE dQ/dt = J Q + Q J^T + G Qc G^T
along the same trajectory and J by central differences of the rate.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from groundstation.estimation import EkfConfig, clipped, linear, process, state, vertical

CFG = EkfConfig(
    turbulence_sigma_mps=1.2, turbulence_time_constant_s=20.0, accel_noise_density_mps2_rthz=0.2
)


def _rate(x: np.ndarray, c: np.ndarray, cfg: EkfConfig) -> np.ndarray:
    """Continuous horizontal dynamics [p, v, d, t] written from the EkfConfig docstring."""
    k, a_max = cfg.drag_per_s, cfg.accel_max_mps2
    b = 1.0 / cfg.turbulence_time_constant_s
    v = x[2:4]
    a_cmd = clipped.accel_command_mps2(v, c, cfg)
    assert np.linalg.norm(a_cmd) <= a_max * (1 + 1e-12)
    # k (c + d / g - v) = -k (v - w_steady - t) with d = g (w - c): the drag on the airspeed
    dv = a_cmd + k * (c + x[4:6] / cfg.drift_gain - v)
    return np.concatenate([v, dv, -cfg.drift_gain * b * x[6:8], -b * x[6:8]])


def _reference(x0: np.ndarray, c: np.ndarray, dt_s: float, cfg: EkfConfig):
    gq = np.kron(linear.noise_density_axis(cfg), np.eye(2))

    def margin(_t, y):
        u = cfg.velocity_gain_per_s * (c - y[2:4])
        return np.linalg.norm(u) - cfg.accel_max_mps2

    margin.terminal = True

    def rhs(_t, y):
        x, q = y[:8], y[8:].reshape(8, 8)
        eps = 1e-7
        jac = np.stack(
            [
                (_rate(x + eps * e, c, cfg) - _rate(x - eps * e, c, cfg)) / (2 * eps)
                for e in np.eye(8)
            ],
            axis=1,
        )
        return np.concatenate([_rate(x, c, cfg), (jac @ q + q @ jac.T + gq).ravel()])

    t, y = 0.0, np.concatenate([x0, np.zeros(64)])
    n_switches = 0
    while t < dt_s - 1e-12:
        sol = solve_ivp(rhs, (t, dt_s), y, method="DOP853", rtol=1e-12, atol=1e-13, events=margin)
        t, y = sol.t[-1], sol.y[:, -1]
        if sol.status == 1:  # stopped on the boundary: step over it, then continue
            n_switches += 1
            y = solve_ivp(rhs, (t, t + 1e-9), y, method="RK45", rtol=1e-12, atol=1e-13).y[:, -1]
            t += 1e-9
    return y[:8], y[8:].reshape(8, 8), n_switches


CASES = [
    ((0.0, 0.0), (12.0, -6.0)),  # clipped throughout a short interval
    ((8.0, 3.0), (-1.0, 2.0)),  # braking, clipped then released
    ((0.0, 0.0), (6.0, 0.0)),  # a step that leaves the clip within 0.1 s
    ((5.0, 5.0), (-3.0, 6.0)),  # a turn: the clipped direction rotates, then released
]


@pytest.mark.parametrize("v0, c", CASES)
@pytest.mark.parametrize("dt_s", [0.1, 0.35, 1.0])
def test_clipped_flow_matches_a_fine_reference_integration(v0, c, dt_s):
    rng = np.random.default_rng(7)
    x0 = rng.normal(0.0, 0.3, 8)
    x0[2:4] = v0
    c = np.asarray(c, float)
    x_ref, q_ref, _ = _reference(x0, c, dt_s, CFG)
    x, _, q = clipped.clipped_flow(x0, c, dt_s, CFG)
    # RK4 at CLIP_STEP_S = 100 ms with the boundary located: measured <= 1.0e-6 m, 4.6e-6 m/s
    # (the former 10 ms RK4 that stepped over the kink: 1.5e-5 m/s); bound 1e-5, i.e. 1e-5 of
    # the GPS position sigma and 1e-4 of its velocity sigma
    np.testing.assert_allclose(x[0:2], x_ref[0:2], atol=1e-5)
    np.testing.assert_allclose(x[2:4], x_ref[2:4], atol=1e-5)
    np.testing.assert_allclose(x[4:8], x_ref[4:8], atol=1e-9)
    # Q: corrected trapezoid, fourth order; measured <= 4.2e-5 of the largest entry at 100 ms
    # (the former plain trapezoid at 10 ms: up to 9e-4)
    assert np.abs(q - q_ref).max() <= 1e-4 * np.abs(q_ref).max()


def test_reference_really_crosses_the_boundary():
    """The crossing cases are what they claim: the reference stops on the boundary once."""
    x0 = np.zeros(8)
    _, _, n = _reference(x0, np.array([6.0, 0.0]), 0.35, CFG)
    assert n == 1
    _, _, n = _reference(x0, np.array([12.0, -6.0]), 0.1, CFG)
    assert n == 0


def test_clipped_flow_is_much_better_than_ignoring_the_clip():
    """Teeth: the unclipped closed form is far off in these cases (the test above could fail)."""
    x0 = np.zeros(8)
    c = np.array([12.0, -6.0])
    x_ref, _, _ = _reference(x0, c, 0.35, CFG)
    f_lin = linear.transition_matrix(0.35, CFG)[:8, :8]
    x_lin = f_lin @ x0 + linear.input_matrix(0.35, CFG)[:8] @ c
    assert np.abs(x_lin[2:4] - x_ref[2:4]).max() > 0.5


def _vertical_reference(p0: float, v0: float, c: float, dt_s: float, cfg: EkfConfig):
    """DOP853 of p' = v, v' = clip(Kp_z (c - v)) - k v with the Lyapunov ODE for Q, split at
    the clip boundary by an event."""
    kz, k, a_max = cfg.vertical_velocity_gain_per_s, cfg.drag_per_s, cfg.vertical_accel_max_mps2
    q_a = cfg.vertical_accel_noise_density_mps2_rthz**2

    def rhs(_t, y):
        v = y[1]
        u = kz * (c - v)
        clipped = abs(u) > a_max
        jac = np.array([[0.0, 1.0], [0.0, -k if clipped else -kz - k]])
        q = y[2:].reshape(2, 2)
        dq = jac @ q + q @ jac.T + np.diag([0.0, q_a])
        return np.concatenate([[v, np.clip(u, -a_max, a_max) - k * v], dq.ravel()])

    def margin(_t, y):
        return abs(kz * (c - y[1])) - a_max

    margin.terminal = True
    t, y, n_sw = 0.0, np.array([p0, v0, 0.0, 0.0, 0.0, 0.0]), 0
    while t < dt_s - 1e-12:
        sol = solve_ivp(rhs, (t, dt_s), y, method="DOP853", rtol=1e-12, atol=1e-13, events=margin)
        t, y = sol.t[-1], sol.y[:, -1]
        if sol.status == 1:
            n_sw += 1
            y = solve_ivp(rhs, (t, t + 1e-9), y, method="RK45", rtol=1e-12, atol=1e-13).y[:, -1]
            t += 1e-9
    return y[:2], y[2:].reshape(2, 2), n_sw


@pytest.mark.parametrize(
    "v0, c, n_switch",
    [
        (-4.9, 0.0, 1),  # the end of the climb: clipped deceleration, then the linear loop
        (0.5, -3.0, 1),  # a climb command from near hover
        (0.2, 0.0, 0),  # linear throughout
    ],
)
@pytest.mark.parametrize("dt_s", [0.1, 0.5, 2.0])
def test_vertical_flow_matches_a_fine_reference_integration(v0, c, n_switch, dt_s):
    x_ref, q_ref, n = _vertical_reference(-100.0, v0, c, dt_s, CFG)
    x, phi, q = vertical.vertical_flow(-100.0, v0, c, dt_s, CFG)
    if dt_s >= 2.0:
        assert n == n_switch  # the cases cross the boundary as claimed
    np.testing.assert_allclose(x, x_ref, atol=1e-9)  # exact pieces: only rounding
    np.testing.assert_allclose(q, q_ref, rtol=1e-7, atol=1e-12)
    # Phi against central differences of the flow
    eps = 1e-6
    fd = np.stack(
        [
            (
                vertical.vertical_flow(-100.0 + eps * e[0], v0 + eps * e[1], c, dt_s, CFG)[0]
                - vertical.vertical_flow(-100.0 - eps * e[0], v0 - eps * e[1], c, dt_s, CFG)[0]
            )
            / (2 * eps)
            for e in np.eye(2)
        ],
        axis=1,
    )
    np.testing.assert_allclose(phi, fd, atol=1e-7)


def test_propagate_uses_the_vertical_command_only_when_given():
    x = np.zeros(state.N_STATE)
    x[8], x[9] = -100.0, -4.9
    ncv = process.propagate(x, np.zeros(2), 1.0, CFG)[0]
    assert ncv[9] == pytest.approx(-4.9) and ncv[8] == pytest.approx(-104.9)
    x1, f1, q1 = process.propagate(x, np.zeros(2), 1.0, CFG, v_cmd_d_mps=0.0)
    v_ref = vertical.vertical_flow(-100.0, -4.9, 0.0, 1.0, CFG)
    np.testing.assert_allclose(x1[8:10], v_ref[0])
    np.testing.assert_allclose(f1[8:10, 8:10], v_ref[1])
    np.testing.assert_allclose(q1[8:10, 8:10], v_ref[2])
    assert abs(x1[9]) < 0.5  # the loop has stopped the climb within 1 s
    np.testing.assert_allclose(x1[:8], ncv[:8])  # horizontal untouched
