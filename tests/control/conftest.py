"""Shared helpers for the control tests."""

import numpy as np


def random_feasible_instance(rng, controller, *, pos_scale_m=20.0, vel_scale_mps=3.0):
    """x_hat with v_prev strictly inside the imposed speed polygon, and a random ref window."""
    cons = controller.constraints
    n = controller.config.horizon
    v = rng.normal(size=2)
    v *= rng.uniform(0.0, 0.95) * cons.vmax_imposed_mps / np.linalg.norm(v)
    x_hat = np.concatenate([rng.normal(size=2) * 5.0, v])
    ref = rng.normal(size=(n + 1, 4)) * np.array([pos_scale_m, pos_scale_m] + [vel_scale_mps] * 2)
    return x_hat, ref
