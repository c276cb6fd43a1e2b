"""OSQP swallows Ctrl-C during a solve (its own SIGINT handler); the MPC must say so, so the
flight loop can pass the interrupt on (tests/test_fly_failures.py flies the whole path)."""

import osqp

from groundstation.control.mpc import SolveStatus, map_osqp_status


def test_osqp_sigint_maps_to_interrupted_and_is_not_used():
    status = map_osqp_status(osqp.SolverStatus.OSQP_SIGINT.value)
    assert status is SolveStatus.INTERRUPTED
    assert not status.usable
