"""Secure trajectory and power planning (paper section 3): pure numerical core, no I/O."""

from groundstation.planning.planner import (
    DEFAULT_STARTS,
    FEASIBILITY_TOL,
    METHODS,
    START_KINDS,
    PlanResult,
    plan,
)
from groundstation.planning.problem import (
    PlanError,
    PlanProblem,
    TooShortError,
    problem_from_mission,
)

__all__ = [
    "DEFAULT_STARTS",
    "FEASIBILITY_TOL",
    "METHODS",
    "START_KINDS",
    "PlanError",
    "PlanProblem",
    "PlanResult",
    "TooShortError",
    "plan",
    "problem_from_mission",
]
