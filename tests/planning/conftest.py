import pytest

from groundstation.planning import PlanProblem

PAPER = dict(
    start_m=(500.0, 0.0),
    end_m=(100.0, 400.0),
    bs_m=(100.0, 300.0),
    bob_m=(200.0, 0.0),
    eve_m=(400.0, 300.0),
    altitude_m=100.0,
    slot_s=0.5,
    vmax_mps=30.0,
    gamma0_per_w=1e8,
    bs_power_w=10.0,
)


def paper_problem(duration_s: float = 60.0, avg_power_w: float = 5.0, **kw) -> PlanProblem:
    return PlanProblem(**{**PAPER, "duration_s": duration_s, "avg_power_w": avg_power_w, **kw})


@pytest.fixture
def paper60() -> PlanProblem:
    return paper_problem(60.0, 5.0)
